//! A real drifter as a Zenoh peer: the example Python peer (deploy/drifter-peer) replays a
//! recorded track through a `driftfleet run --listen` router into a realtime run; the
//! planner's samples from it are those of the same track fed to the in-memory driver
//! (`mission --track`), bit for bit, and bad fixes put among its good ones are refused,
//! counted by class, and change nothing.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use driftfleet_test_support::{
    Exe, Killed, assert_python_has_zenoh, drifter_samples, drifter_scenario, drifter_track, drifters,
    read_to_end_async, wait_for_exit,
};

const EXE: Exe = Exe(env!("CARGO_BIN_EXE_driftfleet"));

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn peer_script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/drifter-peer/drifter_peer.py")
}

/// Puts bad fixes on the drifter's key once the run is up: three malformed, one with
/// an impossible latitude, one from the future.
fn put_bad_fixes(endpoint: &str, run: &str) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let node = driftfleet_bus::Node::open(&driftfleet_bus::NodeConfig::client(endpoint))
            .await
            .unwrap();
        let keys = driftfleet_wire::KeySpace::new(run).unwrap();
        let epoch = driftfleet_runtime::fetch_epoch(&node, &keys, Duration::from_secs(60))
            .await
            .unwrap();
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64();
        let bad = [
            "garbage".to_string(),
            r#"{"lat": 60.4, "lon": 5.3}"#.to_string(),
            r#"{"time": 0, "lat": "north", "lon": 5.3}"#.to_string(),
            format!(r#"{{"time": {now}, "lat": 95.0, "lon": 5.3}}"#),
            format!(r#"{{"time": {}, "lat": 60.401, "lon": 5.301}}"#, epoch.unix_s(1e6)),
        ];
        for b in bad {
            node.put(&keys.fix(7), b.into_bytes(), driftfleet_bus::Format::Json)
                .await
                .unwrap();
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
        node.close().await;
    });
}

#[test]
fn a_python_peer_replaying_a_track_is_assimilated_like_the_same_track_in_memory() {
    assert_python_has_zenoh();
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("real.toml");
    std::fs::write(&scenario, drifter_scenario(&[7])).unwrap();
    // The reference: the same track fed to drifter 7 by the in-memory driver.
    let (track, memory) = EXE.mission_with_track(&scenario, 7, &drifter_track(None), dir.path());

    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run_name = format!("real-{port}");
    let live = dir.path().join("live");
    let rec = dir.path().join("live.mcap");
    let mut run = Killed(
        EXE.command()
            .arg("run")
            .arg("--scenario")
            .arg(&scenario)
            .args(["--run", &run_name, "--listen", &endpoint])
            .arg("--record")
            .arg(&rec)
            .arg("--out")
            .arg(&live)
            .env("RUST_LOG", "zenoh=warn")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let run_stderr = read_to_end_async(run.0.stderr.take().unwrap());
    let mut peer = Killed(
        Command::new("python3")
            .arg("-u")
            .arg(peer_script())
            .args(["--connect", &endpoint, "--run", &run_name, "--id", "7", "--replay"])
            .arg(&track)
            .env("RUST_LOG", "zenoh=warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let peer_stdout = read_to_end_async(peer.0.stdout.take().unwrap());
    let peer_stderr = read_to_end_async(peer.0.stderr.take().unwrap());
    put_bad_fixes(&endpoint, &run_name);
    let status = wait_for_exit(&mut run.0, Duration::from_secs(240), "the realtime run");
    let peer_status = wait_for_exit(&mut peer.0, Duration::from_secs(60), "the Python peer");
    let stderr = run_stderr.join().unwrap();
    let peer_out = peer_stdout.join().unwrap() + &peer_stderr.join().unwrap();
    assert!(status.success(), "{stderr}");
    assert!(peer_status.success(), "{peer_out}");
    // What a failure below needs to be understood without running it again.
    let context = {
        let file = |name: &str| std::fs::read_to_string(live.join(name)).unwrap_or_else(|e| format!("({e})"));
        let mut sources: std::collections::BTreeMap<String, usize> = Default::default();
        for l in file("samples.csv").lines().skip(1) {
            *sources
                .entry(l.split(',').nth(1).unwrap_or("").to_string())
                .or_default() += 1;
        }
        format!(
            "\n--- the run's stderr:\n{stderr}\n--- the peer's output:\n{peer_out}\n--- drifters.csv:\n{}\n--- samples by source: {sources:?}\n--- links.csv:\n{}\n--- bus.json:\n{}",
            file("drifters.csv"),
            file("links.csv"),
            file("bus.json")
        )
    };

    let (ours, reference) = (drifter_samples(&live, "drifter7"), drifter_samples(&memory, "drifter7"));
    assert_eq!(reference.len(), 30, "60 fixes with GPS error make 30 disjoint samples");
    assert_eq!(
        ours, reference,
        "the live drifter's samples differ from the same track in memory{context}"
    );
    let row = drifters(&live).into_iter().find(|r| r.drifter == 7).unwrap();
    assert_eq!((row.made, row.received, row.unsent), (30, 30, 0), "{context}");
    assert_eq!(
        row.fixes_rejected,
        [
            ("coordinates".to_string(), 1),
            ("future".to_string(), 1),
            ("malformed".to_string(), 3)
        ],
        "{context}"
    );
    // Five refusals, one line in the log for the peer.
    assert_eq!(
        stderr.matches("refused a message from `drifter/7's device`").count(),
        1,
        "{stderr}"
    );
    assert!(stderr.contains("drifter/7's device is up"), "{stderr}");

    // The recording replays the drifter's fixes, good and bad, through the gate again.
    let again = dir.path().join("again");
    EXE.ok(
        "rerun",
        ["rerun".as_ref(), rec.as_os_str(), "--out".as_ref(), again.as_os_str()],
    );
    assert_eq!(drifter_samples(&again, "drifter7"), reference);
    let row = drifters(&again).into_iter().find(|r| r.drifter == 7).unwrap();
    assert_eq!(
        row.fixes_rejected,
        [
            ("coordinates".to_string(), 1),
            ("future".to_string(), 1),
            ("malformed".to_string(), 3)
        ],
        "{row:?}"
    );
}
