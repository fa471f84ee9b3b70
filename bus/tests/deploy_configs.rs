//! The deployment's Zenoh router configurations (deploy/zenoh/) open as routers, and the
//! topology they describe works: the ASV's router connects to the shore's, and a client of
//! one reaches a client of the other (puts and liveliness), with the files' endpoints
//! replaced by free loopback ports as `driftfleet router --config F --listen … --connect …`
//! does.

use std::path::PathBuf;
use std::time::Duration;

use driftfleet_bus::{Format, Node, NodeConfig, Presence, TlsFiles};

fn config(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy/zenoh")
        .join(name)
}

fn free_endpoint() -> String {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    format!("tcp/127.0.0.1:{port}")
}

fn router(file: &str, listen: &str, connect: &[String]) -> NodeConfig {
    NodeConfig {
        listen: vec![listen.to_string()],
        connect: connect.to_vec(),
        file: Some(config(file)),
        ..NodeConfig::router(listen)
    }
}

/// Each session as it is opened: as given, or over mutual TLS as an identity.
type Secure<'a> = &'a dyn Fn(NodeConfig, &str) -> NodeConfig;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_asv_router_reaches_the_shore_router_and_their_clients_each_other() {
    over_the_deployment(&|c, _| c).await;
}

/// The same deployment over mutual TLS: the files' endpoints become tls/… with --certs,
/// and every session presents a certificate of the fleet's CA (deploy/certs/make-certs.sh).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn over_mutual_tls_the_deployment_reaches_across_both_routers() {
    let dir = tempfile::tempdir().unwrap();
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/certs/make-certs.sh");
    let names = ["router-shore", "router-asv", "agent-planner", "agent-asv-0"];
    let made = std::process::Command::new("bash")
        .arg(script)
        .arg(dir.path())
        .args(names)
        .output()
        .unwrap();
    assert!(made.status.success(), "{}", String::from_utf8_lossy(&made.stderr));
    let certs = dir.path().to_path_buf();
    over_the_deployment(&move |c, id| c.with_tls(TlsFiles::in_folder(&certs, id).unwrap())).await;
}

async fn over_the_deployment(secure: Secure<'_>) {
    let (shore_ep, asv_ep) = (free_endpoint(), free_endpoint());
    let _shore = Node::open(&secure(router("shore-router.json5", &shore_ep, &[]), "router-shore"))
        .await
        .unwrap();
    let _asv = Node::open(&secure(
        router("asv-router.json5", &asv_ep, std::slice::from_ref(&shore_ep)),
        "router-asv",
    ))
    .await
    .unwrap();
    let planner = Node::open(&secure(NodeConfig::client(&shore_ep), "agent-planner"))
        .await
        .unwrap();
    let asv = Node::open(&secure(NodeConfig::client(&asv_ep), "agent-asv-0"))
        .await
        .unwrap();
    let mut inbox = planner.subscribe("survey/planner/inbox/**", usize::MAX).await.unwrap();
    let mut who = planner.presence("survey/*/alive").await.unwrap();
    asv.announce("survey/asv/alive").await.unwrap();
    let p = tokio::time::timeout(Duration::from_secs(15), who.recv())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(
        p,
        Presence {
            key: "survey/asv/alive".into(),
            alive: true
        }
    );
    // The subscription crosses both routers; retry the put until it has.
    let got = tokio::time::timeout(Duration::from_secs(15), async {
        loop {
            asv.put("survey/planner/inbox/asv", vec![7], Format::Postcard)
                .await
                .unwrap();
            if let Ok(Some(Ok(m))) = tokio::time::timeout(Duration::from_millis(200), inbox.recv()).await {
                return m;
            }
        }
    })
    .await
    .expect("a put from the ASV's side reached the shore's");
    assert_eq!(got.payload, vec![7]);
}

#[test]
fn a_missing_or_broken_config_file_is_a_clear_error() {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.json5");
    std::fs::write(&bad, "{ mode: \"router\", listen: { endpoints: [ }").unwrap();
    for path in [bad, dir.path().join("absent.json5")] {
        let cfg = NodeConfig {
            file: Some(path.clone()),
            ..NodeConfig::router(&free_endpoint())
        };
        let e = rt.block_on(Node::open(&cfg)).err().expect("refused").to_string();
        assert!(
            e.contains("zenoh configuration") && e.contains(path.file_name().unwrap().to_str().unwrap()),
            "{e}"
        );
    }
}
