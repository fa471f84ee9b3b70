//! The deployment's Zenoh router configurations (deploy/zenoh/) open as routers, and the
//! topology they describe works: the ASV's router connects to the shore's, and a client of
//! one reaches a client of the other (puts and liveliness), with the files' endpoints
//! replaced by free loopback ports as `driftfleet router --config F --listen … --connect …`
//! does.

use std::path::PathBuf;
use std::time::Duration;

use driftfleet_bus::{Format, Node, NodeConfig, Presence};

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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_asv_router_reaches_the_shore_router_and_their_clients_each_other() {
    let (shore_ep, asv_ep) = (free_endpoint(), free_endpoint());
    let _shore = Node::open(&router("shore-router.json5", &shore_ep, &[])).await.unwrap();
    let _asv = Node::open(&router("asv-router.json5", &asv_ep, std::slice::from_ref(&shore_ep)))
        .await
        .unwrap();
    let planner = Node::open(&NodeConfig::client(&shore_ep)).await.unwrap();
    let asv = Node::open(&NodeConfig::client(&asv_ep)).await.unwrap();
    let mut inbox = planner.subscribe("survey/planner/inbox/**").await.unwrap();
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
            if let Ok(Some(m)) = tokio::time::timeout(Duration::from_millis(200), inbox.recv()).await {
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
