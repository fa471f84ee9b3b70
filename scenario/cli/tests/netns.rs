//! Real network faults under the bus's own model, in the deployment's topology
//! (deploy/README.md): a shore station (its router from deploy/zenoh/shore-router.json5,
//! the planner ashore, the clock) and the water (a router from asv-router.json5 connected
//! to the shore's, the environment, the ASV, the drifters) in two Linux network namespaces
//! joined by a veth pair, under the realtime clock. Mid-run the link goes down for longer
//! than Zenoh's session lease (the routers' session drops; what crosses it is lost), comes
//! back (the ASV's router reconnects), and is then throttled to 64 kbit/s with `tbf` for a
//! minute, then 1 Mbit/s (and netem delay and loss where the kernel has netem). The drifters keep sampling through the
//! outage; the run completes; no sample is lost (each reached the planner or was still in
//! its drifter's store at the end);
//! the links' counters saw the outage as the planner's silence; the reliability layer's
//! resend after the outage is paced to the throttled link (the bytes it sent again are
//! printed) and no session times out under it.
//!
//! Needs root and iproute2 (`ip`, `tc`): it is `#[ignore]`d, so that a machine without them
//! reports it skipped; CI runs it as root with `--run-ignored only`, and there a machine
//! that cannot run it fails it.
//! The namespaces' addresses (10.199.x.0/24) exist only inside them.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use driftfleet_test_support::{Exe, Killed, drifters, summary, wait_for_exit};

const EXE: Exe = Exe(env!("CARGO_BIN_EXE_driftfleet"));

/// Realtime at 20×, the planner at a shore station (so the ASV talks to it by radio, with
/// retries): the hour's mission takes about three minutes of wall time.
const SCENARIO: &[&str] = &[
    "--shore",
    "10,10",
    "--field",
    "norkyst:0",
    "--asv-time",
    "60min",
    "--drifter-life",
    "40min",
    "--drifters",
    "3",
    "--strategy",
    "drifters-at-start",
    "--clock",
    "realtime",
    "--speed",
    "20",
    "--seed",
    "2",
];

/// Wall seconds the drifters' link is down: longer than Zenoh's 10 s lease and the
/// default `lost_after` (30 s), which the test sets longer: no agent is lost.
const OUTAGE_S: u64 = 60;
/// Wall seconds the link is then throttled to 64 kbit/s.
const THROTTLED_S: u64 = 60;
const SPEED: f64 = 20.0;

fn sh(args: &[&str]) -> Result<String, String> {
    let out = Command::new(args[0])
        .args(&args[1..])
        .output()
        .map_err(|e| format!("{}: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(format!(
            "{}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Two namespaces joined by a veth pair, removed on drop.
struct Namespaces {
    shore: String,
    water: String,
    veth_water: String,
    subnet: u8,
}

impl Namespaces {
    /// Namespaces an interrupted earlier run of this test left (its process gone, its
    /// drop never run), with whatever still runs in them: removed, so that they cannot
    /// hold this run's ports or routers.
    fn remove_stale() {
        let Ok(list) = sh(&["ip", "netns", "list"]) else { return };
        for name in list.lines().filter_map(|l| l.split_whitespace().next()) {
            let Some(id) = name
                .strip_prefix("dfshore")
                .or_else(|| name.strip_prefix("dfwater"))
                .and_then(|id| id.parse::<u32>().ok())
            else {
                continue;
            };
            if std::path::Path::new(&format!("/proc/{id}")).exists() {
                continue; // its test may still be running
            }
            eprintln!("netns test: removing {name}, left by an earlier run");
            if let Ok(pids) = sh(&["ip", "netns", "pids", name]) {
                for pid in pids.split_whitespace() {
                    let _ = sh(&["kill", "-9", pid]);
                }
            }
            let _ = sh(&["ip", "netns", "del", name]);
        }
    }

    fn new() -> Result<Namespaces, String> {
        Self::remove_stale();
        // The whole pid (interface names stay within 15 characters): whose it is can be told.
        let id = std::process::id();
        let n = Namespaces {
            shore: format!("dfshore{id}"),
            water: format!("dfwater{id}"),
            veth_water: format!("dfw{id}"),
            subnet: (id % 200 + 20) as u8,
        };
        let veth_shore = format!("dfs{id}");
        sh(&["ip", "netns", "add", &n.shore])?;
        sh(&["ip", "netns", "add", &n.water])?;
        sh(&[
            "ip",
            "link",
            "add",
            &veth_shore,
            "type",
            "veth",
            "peer",
            "name",
            &n.veth_water,
        ])?;
        sh(&["ip", "link", "set", &veth_shore, "netns", &n.shore])?;
        sh(&["ip", "link", "set", &n.veth_water, "netns", &n.water])?;
        for (ns, dev, host) in [(&n.shore, &veth_shore, 1), (&n.water, &n.veth_water, 2)] {
            let addr = format!("10.199.{}.{host}/24", n.subnet);
            sh(&["ip", "-n", ns, "addr", "add", &addr, "dev", dev])?;
            sh(&["ip", "-n", ns, "link", "set", dev, "up"])?;
            sh(&["ip", "-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(n)
    }

    /// The shore router's address on the veth.
    fn shore_endpoint(&self) -> String {
        format!("tcp/10.199.{}.1:7447", self.subnet)
    }

    /// Runs `tc`/`ip` on the drifters' end of the veth.
    /// A `tbf` rate limit with a 400 ms queue on the water's end of the link (`add` the
    /// first, `replace` after).
    fn throttle(&self, how: &str, rate: &str, burst: &str) {
        let veth = self.veth_water.clone();
        let args = [
            "tc", "qdisc", how, "dev", &veth, "root", "tbf", "rate", rate, "burst", burst, "latency", "400ms",
        ];
        self.water(&args).unwrap_or_else(|e| panic!("{}: {e}", args.join(" ")));
    }

    fn water(&self, args: &[&str]) -> Result<String, String> {
        let mut all = vec!["ip", "netns", "exec", &self.water];
        all.extend_from_slice(args);
        sh(&all)
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        let _ = sh(&["ip", "netns", "del", &self.water]);
        let _ = sh(&["ip", "netns", "del", &self.shore]);
    }
}

/// A driftfleet process in a namespace.
fn spawn_in(ns: &str, args: &[String], stdout: Stdio) -> Killed {
    Killed(
        Command::new("ip")
            .args(["netns", "exec", ns])
            .arg(EXE.path())
            .args(args)
            .stdin(Stdio::null())
            .stdout(stdout)
            .spawn()
            .expect("start a driftfleet process in a namespace"),
    )
}

/// Whether this machine can do it, and why not.
fn unable() -> Option<String> {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        return Some("not root (network namespaces need CAP_SYS_ADMIN)".into());
    }
    sh(&["ip", "-V"]).err().or_else(|| sh(&["tc", "-V"]).err())
}

#[test]
#[ignore = "needs root and iproute2; CI runs it with --run-ignored only"]
fn a_run_across_namespaces_survives_a_cut_link_and_a_throttled_one() {
    if let Some(why) = unable() {
        panic!("this machine cannot run the netns test: {why}");
    }
    let ns = Namespaces::new().unwrap_or_else(|e| panic!("setting up the namespaces: {e}"));
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("netns");
    let local = "tcp/127.0.0.1:7447".to_string();
    let args = |head: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = head.iter().map(|s| s.to_string()).collect();
        a.extend(["--connect", &local, "--run", "netns", "--lost-after", "120s"].map(String::from));
        a.extend(["--out".to_string(), out.display().to_string()]);
        a.extend(SCENARIO.iter().map(|s| s.to_string()));
        a
    };
    let config = |name: &str| {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../deploy/zenoh")
            .join(name)
            .display()
            .to_string()
    };
    // Each side's agents are clients of their own router; only the routers cross the link.
    let shore_router = [
        "router".to_string(),
        "--config".into(),
        config("shore-router.json5"),
        "--listen".into(),
        local.clone(),
        "--listen".into(),
        ns.shore_endpoint(),
    ];
    let water_router = [
        "router".to_string(),
        "--config".into(),
        config("asv-router.json5"),
        "--listen".into(),
        local.clone(),
        "--connect".into(),
        ns.shore_endpoint(),
    ];
    let _routers = [
        spawn_in(&ns.shore, &shore_router, Stdio::null()),
        spawn_in(&ns.water, &water_router, Stdio::null()),
    ];
    let mut env = spawn_in(&ns.water, &args(&["agent", "environment"]), Stdio::null());
    let mut others = vec![
        spawn_in(&ns.shore, &args(&["agent", "planner"]), Stdio::null()),
        spawn_in(&ns.shore, &args(&["agent", "clock"]), Stdio::null()),
        spawn_in(&ns.water, &args(&["agent", "asv"]), Stdio::null()),
    ];
    let (tx, rx) = mpsc::channel::<String>();
    for n in 0..3 {
        let mut p = spawn_in(
            &ns.water,
            &args(&["agent", "drifter", "--id", &n.to_string()]),
            Stdio::piped(),
        );
        let tx = tx.clone();
        let lines = BufReader::new(p.0.stdout.take().unwrap()).lines();
        std::thread::spawn(move || {
            for l in lines.map_while(Result::ok) {
                let _ = tx.send(l);
            }
        });
        others.push(p);
    }
    // Cut the link once two drifters are in the water, for longer than the lease.
    let started = Instant::now();
    let mut seen = Vec::new();
    while !seen.iter().any(|l: &String| l.starts_with("drifter/1: in the water")) {
        match rx.recv_timeout(Duration::from_secs(120)) {
            Ok(l) => seen.push(l),
            Err(_) => panic!("no drifter went into the water within 120 s: {seen:?}"),
        }
    }
    ns.water(&["ip", "link", "set", &ns.veth_water, "down"]).unwrap();
    let cut_at = Instant::now();
    std::thread::sleep(Duration::from_secs(OUTAGE_S));
    ns.water(&["ip", "link", "set", &ns.veth_water, "up"]).unwrap();
    // Then throttle it: 64 kbit/s (a poor radio link) with a 400 ms queue.
    ns.throttle("add", "64kbit", "16kb");
    let qdisc = ns.water(&["tc", "qdisc", "show", "dev", &ns.veth_water]).unwrap();
    assert!(qdisc.contains("tbf"), "{qdisc}");
    // A minute at 64 kbit/s, what the backlog after the outage is resent over; then
    // 1 Mbit/s, so that the planner's estimates for the metrics (250 kB each, which a
    // deployment would log where they are made) drain within the test's time.
    std::thread::sleep(Duration::from_secs(THROTTLED_S));
    ns.throttle("replace", "1mbit", "32kb");
    // netem's delay and loss where the kernel has it.
    match ns.water(&[
        "tc",
        "qdisc",
        "replace",
        "dev",
        &ns.veth_water,
        "root",
        "netem",
        "delay",
        "100ms",
        "20ms",
        "loss",
        "5%",
    ]) {
        Ok(_) => eprintln!("netem: 100 ± 20 ms delay and 5 % loss on the drifters' link"),
        Err(e) => eprintln!("netem cases skipped: this kernel has no netem qdisc ({e})"),
    }
    // The run ends by itself.
    let status = wait_for_exit(&mut env.0, Duration::from_secs(600), "the run");
    assert!(status.success(), "the environment failed: {status}");
    for p in others.iter_mut() {
        let s = wait_for_exit(&mut p.0, Duration::from_secs(60), "an agent");
        assert!(s.success(), "an agent failed: {s}");
    }
    let cut_wall_s = cut_at.duration_since(started).as_secs_f64();
    // Store and forward delivered what the drifters kept: every sample each made reached
    // the planner, none was lost with its drifter.
    let rows = drifters(&out);
    assert_eq!(rows.len(), 3, "{rows:?}");
    // No sample lost: each one a drifter made reached the planner or was still in the
    // drifter's store when the survey ended (what the outage delayed past its end).
    for d in &rows {
        assert!(!d.lost && d.made > 20, "{d:?}");
        assert_eq!(
            d.received + d.unsent,
            d.made,
            "{d:?} (the link was cut at {cut_wall_s:.0} s)"
        );
    }
    // The links' counters saw the outage: the medium (on the water's side) heard nothing
    // from the planner ashore for about the outage in mission time (at least half of it;
    // the reconnection makes it longer), where acknowledgements every fix period are the
    // usual.
    let links = std::fs::read_to_string(out.join("links.csv")).unwrap();
    let header: Vec<&str> = links.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "longest_silence_s").unwrap();
    let longest = links
        .lines()
        .skip(1)
        .filter(|l| l.starts_with("planner,drifter/"))
        .map(|l| l.split(',').nth(col).unwrap().parse::<f64>().unwrap())
        .fold(0.0, f64::max);
    let outage_mission_s = OUTAGE_S as f64 * SPEED;
    // What the drifters made while cut off arrived after the link came back, at the pace
    // of the throttled link (the reliability layer feeds it by its acknowledgements): the
    // longest gap between drifter samples reaching the planner is about the outage, and
    // samples do arrive after it.
    let samples = std::fs::read_to_string(out.join("samples.csv")).unwrap();
    let mut arrivals: Vec<f64> = samples
        .lines()
        .skip(1)
        .filter(|l| l.split(',').nth(1).is_some_and(|s| s.starts_with("drifter")))
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    arrivals.sort_by(f64::total_cmp);
    let (gap, gap_end) = arrivals
        .windows(2)
        .map(|w| (w[1] - w[0], w[1]))
        .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a });
    let backlog = arrivals.iter().filter(|&&t| t >= gap_end && t < gap_end + 25.0).count();
    assert!(gap > 0.5 * outage_mission_s, "longest gap in arrivals {gap} s");
    assert!(backlog > 0, "no sample arrived in the 25 s after the outage");
    eprintln!(
        "link down {OUTAGE_S} s wall ({outage_mission_s} s of mission time); the planner's longest silence to a drifter {longest} s; arrivals: a gap of {gap:.0} s, then {backlog} samples within 25 s; samples made/received {:?}",
        rows.iter().map(|d| (d.made, d.received)).collect::<Vec<_>>()
    );
    assert!(
        longest > 0.5 * outage_mission_s,
        "longest silence {longest} s, outage {outage_mission_s} s: {links}"
    );
    // What the reliability layer sent again, over every process.
    let (mut again, mut bytes, mut probes) = (0u64, 0u64, 0u64);
    for e in std::fs::read_dir(&out).unwrap().map_while(Result::ok) {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with("bus-") {
            let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(e.path()).unwrap()).unwrap();
            again += v["bytes_again"].as_u64().unwrap();
            bytes += v["bytes"].as_u64().unwrap();
            probes += v["probes"].as_u64().unwrap();
        }
    }
    eprintln!("the reliability layer sent {again} bytes again ({probes} probes) of {bytes} bytes put in all");
    let comms = summary(&out).comms;
    assert!(comms.lost_agents.is_empty(), "{comms:?}");
}
