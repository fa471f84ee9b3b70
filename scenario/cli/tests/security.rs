//! A fleet only its members can speak on (docs/security.md), on 127.0.0.1: `launch
//! --processes --certs DIR` runs every process over mutual TLS as the client of a router
//! that enforces the access control `driftfleet deploy acl` makes from the fleet.
//!
//! * Lockstep: a client without a certificate, and one with a certificate of another CA,
//!   cannot open a session; a client with real drifter 3's certificate that puts fixes on
//!   drifter 1's key, forged frames on the planner's inbox and a 64 MB fix on its own key
//!   is denied by the router (nobody in the run hears of any of it), while what it may
//!   say (fixes on its own key) still arrives; the run's results equal the in-memory
//!   run's, bit for bit.
//! * Realtime: the example Python peer, over TLS, replays a track with a spoofed 500 m
//!   jump in it: the jump is refused as `implausible` and the drifter's samples are those
//!   of the same track in memory; a device flooding 1,000 fixes a second is rate-limited
//!   without making the run late.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use driftfleet_bus::{Format, Node, NodeConfig, TlsFiles};
use driftfleet_formats::run::BusReport;
use driftfleet_test_support::{
    Exe, Killed, assert_python_has_zenoh, deterministic_outputs, drifter_samples, drifter_scenario, drifter_track,
    drifters, first_differing_output, make_certs, read_to_end_async, wait_for_exit,
};
use driftfleet_wire::KeySpace;

const EXE: Exe = Exe(env!("CARGO_BIN_EXE_driftfleet"));

const LOCKSTEP: &str = r#"
seed = 7
field = "norkyst:5"
[frame]
origin_lat_deg = 60.4
origin_lon_deg = 5.3
rotation_deg = 0.0
[fleet]
asv_time = "90min"
drifters = 4
drifter_life = "60min"
external_drifters = [1, 3]
[strategy]
name = "drifters-at-start"
[clock]
run = "secure"
"#;

/// The scenario `toml` as `dir/NAME.toml`, and its fleet's certificates in `dir/certs`.
fn scenario_with_certs(dir: &Path, name: &str, toml: &str) -> (PathBuf, PathBuf) {
    let scenario = dir.join(format!("{name}.toml"));
    std::fs::write(&scenario, toml).unwrap();
    let certs = dir.join("certs");
    EXE.fleet_certs(&["--scenario", &scenario.display().to_string()], &certs);
    (scenario, certs)
}

/// The router's endpoint, from launch's first line.
fn endpoint_of(log: &[String]) -> String {
    let line = log.iter().find(|l| l.starts_with("launched")).unwrap();
    line.split(" on ")
        .nth(1)
        .unwrap()
        .split(' ')
        .next()
        .unwrap()
        .to_string()
}

fn bus(dir: &Path, role: &str) -> BusReport {
    let path = dir.join(format!("bus-{role}.json"));
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

fn refused(b: &BusReport) -> Vec<(String, String)> {
    b.refused.iter().map(|r| (r.sender.clone(), r.kind.clone())).collect()
}

fn tokio() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap()
}

/// A client of `endpoint` that gives up at once when it cannot open a session.
fn once(endpoint: &str) -> NodeConfig {
    NodeConfig {
        wait_for_router: false,
        ..NodeConfig::client(endpoint)
    }
}

#[test]
fn with_tls_and_access_control_strangers_cannot_connect_and_a_member_device_says_only_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let (scenario, certs) = scenario_with_certs(dir.path(), "secure", LOCKSTEP);
    // A stranger's certificate with a member's name, from a CA of its own.
    let stranger = dir.path().join("stranger");
    make_certs(&stranger, ["drifter-3"]);

    let memory = dir.path().join("memory");
    EXE.ok(
        "mission",
        [
            "mission".as_ref(),
            "--scenario".as_ref(),
            scenario.as_os_str(),
            "--out".as_ref(),
            memory.as_os_str(),
        ],
    );

    let out = dir.path().join("secure");
    let scenario_arg = scenario.display().to_string();
    let certs_arg = certs.display().to_string();
    let mut launch = EXE.launch(&["--scenario", &scenario_arg, "--certs", &certs_arg], &out);
    launch.wait_for_line("launched");
    let endpoint = endpoint_of(&launch.log);
    assert!(endpoint.starts_with("tls/127.0.0.1:"), "{endpoint}");
    let plain = endpoint.replacen("tls/", "tcp/", 1);

    let done = Arc::new(AtomicBool::new(false));
    let intruder = {
        let (done, endpoint, certs, stranger) = (done.clone(), endpoint.clone(), certs.clone(), stranger.clone());
        std::thread::spawn(move || {
            tokio().block_on(async move {
                // No certificate: plain TCP to the TLS port, refused.
                let e = Node::open(&once(&plain)).await.err().expect("a session without TLS");
                // A certificate the fleet's CA did not sign, refused in the handshake.
                let strange = once(&endpoint).with_tls(TlsFiles::in_folder(&stranger, "drifter-3").unwrap());
                let e2 = Node::open(&strange)
                    .await
                    .err()
                    .expect("a session with a stranger's certificate");
                // Real drifter 3's own certificate: a member, held to its rules.
                let member = once(&endpoint).with_tls(TlsFiles::in_folder(&certs, "drifter-3").unwrap());
                let node = Node::open(&member).await.expect("drifter 3's device opens a session");
                let keys = KeySpace::new("secure").unwrap();
                // It may neither listen to the run nor pose as an agent.
                let mut spy = node
                    .subscribe(&format!("{}/**", keys.prefix()), usize::MAX)
                    .await
                    .unwrap();
                node.announce(&keys.alive(driftfleet_wire::AgentId::Planner(0)))
                    .await
                    .unwrap();
                let fix = br#"{"time": 1797328800, "lat": 60.401, "lon": 5.301}"#.to_vec();
                node.put(&keys.fix(3), vec![b' '; 64 << 20], Format::Json)
                    .await
                    .unwrap();
                let mut rounds = 0u64;
                while !done.load(Ordering::Relaxed) {
                    node.put(&keys.fix(1), fix.clone(), Format::Json).await.unwrap();
                    node.put(
                        &format!("{}/planner/inbox/env", keys.prefix()),
                        b"forged".to_vec(),
                        Format::Postcard,
                    )
                    .await
                    .unwrap();
                    node.put(&keys.fix(3), fix.clone(), Format::Json).await.unwrap();
                    rounds += 1;
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
                let own = [keys.fix(1), keys.fix(3), format!("{}/planner/inbox/env", keys.prefix())];
                let mut heard = Vec::new();
                while let Ok(m) = spy.try_recv() {
                    let key = m.map_or_else(|big| big.key, |m| m.key);
                    if !own.contains(&key) {
                        heard.push(key);
                    }
                }
                node.close().await;
                assert!(heard.is_empty(), "drifter 3's device heard the run: {heard:?}");
                (e.to_string(), e2.to_string(), rounds)
            })
        })
    };
    let (status, log) = launch.finish(Duration::from_secs(300));
    done.store(true, Ordering::Relaxed);
    let (no_tls, strange, rounds) = intruder.join().unwrap();
    assert!(status.success(), "{log:#?}");
    assert!(no_tls.contains("could not open a zenoh session"), "{no_tls}");
    assert!(strange.contains("could not open a zenoh session"), "{strange}");
    assert!(rounds > 3, "the intruder put {rounds} rounds");

    let differs = first_differing_output(&deterministic_outputs(&memory), &deterministic_outputs(&out));
    assert!(differs.is_none(), "{differs:?} differs from the in-memory run");
    // The router denied the puts on keys not drifter 3's: nobody refused anything.
    for role in ["planner", "drifter-1", "env", "asv-0", "clock"] {
        assert_eq!(refused(&bus(&out, role)), [], "{role}");
    }
    // What it may say arrived (and is refused by the run as a fix outside realtime), the
    // 64 MB fix did not (the router's size filter).
    let d3 = bus(&out, "drifter-3");
    let kinds: Vec<&str> = d3.refused.iter().map(|r| r.kind.as_str()).collect();
    assert!(kinds.contains(&"not-realtime"), "{:?}", d3.refused);
    assert!(
        kinds.iter().all(|k| ["not-realtime", "rate-limited"].contains(k)),
        "{:?}",
        d3.refused
    );
    // Every frame of the run stayed under the cap the rules hold them to.
    let rules: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(out.join("router-rules.json5"))
            .unwrap()
            .split_once('\n')
            .unwrap()
            .1,
    )
    .unwrap();
    let cap = rules["low_pass_filter"][0]["size_limit"].as_u64().unwrap();
    for role in ["planner", "env", "asv-0", "drifter-0", "clock"] {
        let largest = bus(&out, role).largest_put_bytes;
        assert!(largest > 0 && largest < cap, "{role}: {largest} of {cap}");
    }
}

/// The largest mean lateness of any agent's realtime steps (mission seconds).
fn lateness_s(dir: &Path) -> f64 {
    ["env", "planner", "asv-0", "drifter-3", "drifter-7"]
        .iter()
        .map(|r| {
            bus(dir, r)
                .lateness_mean_s
                .unwrap_or_else(|| panic!("{r} ran no realtime step"))
        })
        .fold(0.0, f64::max)
}

/// A realtime launch over TLS with drifter 7's track replayed by the Python peer and, with
/// `flood`, drifter 3's device putting 1,000 fixes a second on its own key throughout.
fn realtime_run(scenario: &Path, certs: &Path, track: &Path, out: &Path, flood: bool) {
    let (scenario_arg, certs_arg) = (scenario.display().to_string(), certs.display().to_string());
    let mut launch = EXE.launch(&["--scenario", &scenario_arg, "--certs", &certs_arg], out);
    launch.wait_for_line("launched");
    let endpoint = endpoint_of(&launch.log);
    let peer_script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/drifter-peer/drifter_peer.py");
    let mut peer = Killed(
        Command::new("python3")
            .arg("-u")
            .arg(peer_script)
            .args([
                "--connect",
                &endpoint,
                "--run",
                "default",
                "--id",
                "7",
                "--certs",
                &certs_arg,
                "--replay",
            ])
            .arg(track)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let peer_out = (
        read_to_end_async(peer.0.stdout.take().unwrap()),
        read_to_end_async(peer.0.stderr.take().unwrap()),
    );
    let done = Arc::new(AtomicBool::new(false));
    let flooder = flood.then(|| {
        let (done, endpoint, certs) = (done.clone(), endpoint.clone(), certs.to_path_buf());
        std::thread::spawn(move || {
            tokio().block_on(async move {
                let member = NodeConfig::client(&endpoint).with_tls(TlsFiles::in_folder(&certs, "drifter-3").unwrap());
                let node = Node::open(&member).await.unwrap();
                let keys = KeySpace::new("default").unwrap();
                let mut tick = tokio::time::interval(Duration::from_millis(1));
                let mut sent = 0u64;
                while !done.load(Ordering::Relaxed) {
                    tick.tick().await;
                    let now = std::time::SystemTime::now()
                        .duration_since(std::time::UNIX_EPOCH)
                        .unwrap()
                        .as_secs_f64();
                    let fix = format!(r#"{{"time": {now}, "lat": 60.401, "lon": 5.301}}"#);
                    node.put(&keys.fix(3), fix.into_bytes(), Format::Json).await.unwrap();
                    sent += 1;
                }
                node.close().await;
                sent
            })
        })
    });
    let (status, log) = launch.finish(Duration::from_secs(300));
    done.store(true, Ordering::Relaxed);
    let sent = flooder.map(|f| f.join().unwrap());
    let peer_status = wait_for_exit(&mut peer.0, Duration::from_secs(60), "the Python peer");
    let peer_log = peer_out.0.join().unwrap() + &peer_out.1.join().unwrap();
    assert!(status.success(), "{log:#?}");
    assert!(peer_status.success(), "{peer_log}");
    if let Some(sent) = sent {
        let limited: u64 = bus(out, "drifter-3")
            .refused
            .iter()
            .filter(|r| r.kind == "rate-limited")
            .map(|r| r.count)
            .sum();
        assert!(
            sent > 10_000 && limited > sent / 2,
            "{limited} of {sent} flooded fixes rate-limited"
        );
    }
}

#[test]
fn over_tls_a_spoofed_jump_is_refused_and_a_flooding_device_is_rate_limited_without_making_the_run_late() {
    assert_python_has_zenoh();
    let dir = tempfile::tempdir().unwrap();
    let (scenario, certs) = scenario_with_certs(dir.path(), "realtime", &drifter_scenario(&[3, 7]));
    // One fix, the 31st, spoofed 500 m off: the gate refuses it, live and in memory alike.
    let (track, memory) = EXE.mission_with_track(&scenario, 7, &drifter_track(Some((30, 500.0))), dir.path());
    let reference = drifter_samples(&memory, "drifter7");
    assert_eq!(
        reference.len(),
        29,
        "59 good fixes with GPS error make 29 disjoint samples"
    );
    let spoof_refused = |dir: &Path| {
        let row = drifters(dir).into_iter().find(|r| r.drifter == 7).unwrap();
        row.fixes_rejected
    };
    assert_eq!(spoof_refused(&memory), [("implausible".to_string(), 1)]);

    let (quiet, flooded) = (dir.path().join("quiet"), dir.path().join("flooded"));
    realtime_run(&scenario, &certs, &track, &quiet, false);
    realtime_run(&scenario, &certs, &track, &flooded, true);
    for out in [&quiet, &flooded] {
        assert_eq!(drifter_samples(out, "drifter7"), reference, "{}", out.display());
        assert_eq!(
            spoof_refused(out),
            [("implausible".to_string(), 1)],
            "{}",
            out.display()
        );
    }
    // The flood costs the run no lateness: within 10 % of the quiet run's, or 50 ms of
    // mission time (2.5 ms of wall time at 20×, a scheduler's tick on a busy machine).
    let (q, f) = (lateness_s(&quiet), lateness_s(&flooded));
    eprintln!("mean lateness of the slowest agent: {q:.4} s quiet, {f:.4} s flooded");
    assert!(f <= (1.1 * q).max(q + 0.05), "flooded {f} s against quiet {q} s");
}

/// `driftfleet ARGS…` that must fail; its stderr.
fn fails(args: &[&str]) -> String {
    let out = EXE.command().args(args).output().unwrap();
    assert!(!out.status.success(), "{args:?} succeeded");
    String::from_utf8(out.stderr).unwrap()
}

#[test]
fn certificates_and_rules_given_wrong_are_errors_that_say_what_to_give() {
    let dir = tempfile::tempdir().unwrap();
    let certs = dir.path().join("certs");
    let c = certs.display().to_string();
    // A folder without the identity's files names the file and the script that makes it.
    let e = fails(&["status", "--connect", "tcp/127.0.0.1:9", "--certs", &c]);
    assert!(
        e.contains("ca.pem") && e.contains("make-certs.sh") && e.contains("crew"),
        "{e}"
    );
    make_certs(&certs, ["crew", "agent-planner"]);
    let e = fails(&[
        "status",
        "--connect",
        "tcp/127.0.0.1:9",
        "--certs",
        &c,
        "--identity",
        "drifter-9",
    ]);
    assert!(e.contains("drifter-9.pem"), "{e}");
    // Rules name certificates: a router without them is refused, and so is an identity
    // without a folder, and a mesh peer (it would carry messages past the router's rules).
    let e = fails(&["router", "--acl", "rules.json5"]);
    assert!(e.contains("--acl") && e.contains("--certs"), "{e}");
    let e = fails(&["status", "--identity", "crew"]);
    assert!(e.contains("--identity crew") && e.contains("--certs"), "{e}");
    let e = fails(&["agent", "planner", "--peer", "--certs", &c]);
    assert!(e.contains("--peer") && e.contains("client"), "{e}");
    // A plain endpoint with certificates, a TLS one without.
    let e = fails(&["router", "--listen", "tls/127.0.0.1:9"]);
    assert!(e.contains("tls/127.0.0.1:9") && e.contains("certificates"), "{e}");
    // A rules file that is not one names itself.
    let bad = dir.path().join("rules.json5");
    std::fs::write(&bad, "{ access_control: [ }").unwrap();
    let b = bad.display().to_string();
    let e = fails(&[
        "router",
        "--listen",
        "tcp/127.0.0.1:9",
        "--certs",
        &c,
        "--identity",
        "crew",
        "--acl",
        &b,
    ]);
    assert!(e.contains("rules.json5"), "{e}");
    // `deploy acl` writes what a router reads: deny by default, one policy per identity.
    let rules = dir.path().join("ok.json5");
    EXE.ok(
        "deploy acl",
        ["deploy".as_ref(), "acl".as_ref(), "--out".as_ref(), rules.as_os_str()],
    );
    let text = std::fs::read_to_string(&rules).unwrap();
    let v: serde_json::Value = serde_json::from_str(text.split_once('\n').unwrap().1).unwrap();
    assert_eq!(v["access_control"]["default_permission"], "deny");
    let ids = EXE.ok("deploy identities", ["deploy", "identities"]);
    let n = String::from_utf8(ids.stdout).unwrap().lines().count();
    assert_eq!(v["access_control"]["policies"].as_array().unwrap().len(), n);
}
