//! Process faults across processes: the planner's process killed mid-run under `launch
//! --processes --restart-planner` (a supervisor starting it again, as systemd would). The
//! new planner takes the run up from what the ASV and the drifters hold; the results say
//! how long it was gone; nothing the drifters made is lost.

use std::time::Duration;

use driftfleet_system_tests::{Launch, deterministic_outputs, driftfleet_ok, read_drifters_csv};

const SCENARIO: &[&str] = &[
    "--field",
    "norkyst:0",
    "--asv-time",
    "30min",
    "--drifter-life",
    "40min",
    "--drifters",
    "3",
    "--strategy",
    "drifters-at-start",
    "--links",
    "latency=0.5,jitter=1,loss=0.2",
    "--seed",
    "4",
    "--restart-planner",
];

#[test]
fn a_killed_planner_process_is_started_again_and_takes_the_run_up() {
    killed_planner_takes_the_run_up(&[]);
}

/// The same under the realtime clock (at 60×): the new process, which has no epoch, joins
/// the run under way when the clock sees its token back.
#[test]
fn a_killed_realtime_planner_process_is_started_again_and_takes_the_run_up() {
    killed_planner_takes_the_run_up(&["--clock", "realtime", "--speed", "60"]);
}

fn killed_planner_takes_the_run_up(clock: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("faulted");
    let args: Vec<&str> = SCENARIO.iter().chain(clock).copied().collect();
    let mut launch = Launch::start(&args, &out);
    // Kill the planner a moment after the last drifter is in the water: it has a state to
    // lose by then (samples, its updates, plans, deployments).
    launch.wait_for_line("drifter/2: in the water");
    std::thread::sleep(Duration::from_millis(1000));
    launch.kill("planner");
    let (status, log) = launch.finish(Duration::from_secs(600));
    assert!(status.success(), "launch failed: {status}; {log:#?}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let comms = &summary["comms"];
    assert_eq!(comms["lost_agents"], serde_json::json!([]), "{summary}");
    let outages = comms["outages"].as_array().unwrap();
    assert_eq!(outages.len(), 1, "{summary}");
    let o = &outages[0];
    assert_eq!(o["agent"], "planner");
    let (lost_s, back_s) = (
        o["lost_s"].as_f64().unwrap(),
        o["back_s"].as_f64().expect("it came back"),
    );
    // Under lockstep a planner started again within HOLD_CONFIRM (1 s) holds the run's
    // place (the step waits for it: gone 0 s of mission time); a slower one is lost
    // meanwhile and the run goes on without it.
    assert!(
        back_s >= lost_s && (o["gone_s"].as_f64().unwrap() - (back_s - lost_s)).abs() < 1e-9,
        "{o}"
    );
    // Estimates stop while it is away and start again after (metrics.csv keeps t_s to
    // 0.1 s).
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let times: Vec<f64> = metrics
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    assert!(
        !times.iter().any(|&t| t > lost_s + 0.1 && t < back_s - 0.1),
        "{times:?} {o}"
    );
    assert!(
        times.iter().any(|&t| t < lost_s),
        "no update before the kill: {times:?}"
    );
    assert!(times.iter().filter(|&&t| t >= back_s - 0.1).count() >= 3, "{times:?}");
    // Every sample each drifter made reached the planner that finished the run.
    let drifters = read_drifters_csv(&out.join("drifters.csv"));
    assert_eq!(drifters.len(), 3);
    for d in &drifters {
        assert!(!d.lost && d.made > 100, "{d:?}");
        assert_eq!((d.received, d.unsent), (d.made, 0), "{d:?}");
    }
}

/// The router's process killed mid-run under `launch --processes --restart-router`: it is
/// started again on the same port, every agent's session reconnects, what was put while it
/// was away is put again when the tokens come back and when a stalled step is ordered
/// again (and taken once), and the lockstep run finishes with exactly the results it has
/// without the fault.
#[test]
fn a_killed_router_is_started_again_and_the_lockstep_run_ends_as_without_the_fault() {
    let scenario = [
        "--field",
        "norkyst:0",
        "--asv-time",
        "30min",
        "--drifter-life",
        "20min",
        "--drifters",
        "3",
        "--strategy",
        "drifters-at-start",
        "--seed",
        "4",
    ];
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let args = ["mission"].iter().chain(&scenario).map(|a| a.as_ref());
    driftfleet_ok("mission", args.chain(["--out".as_ref(), whole.as_os_str()]));
    let out = dir.path().join("faulted");
    let with_restart: Vec<&str> = scenario.iter().copied().chain(["--restart-router"]).collect();
    let mut launch = Launch::start(&with_restart, &out);
    launch.wait_for_line("drifter/1: in the water");
    launch.kill("router");
    let (status, log) = launch.finish(Duration::from_secs(600));
    assert!(status.success(), "launch failed: {status}; {log:#?}");
    let (a, b) = (deterministic_outputs(&whole), deterministic_outputs(&out));
    for (k, file) in ["metrics.csv", "samples.csv", "drifters.csv", "links.csv"]
        .iter()
        .enumerate()
    {
        assert!(a[k] == b[k], "{file} differs from the run without the fault");
    }
}

/// The same under the realtime clock (at 60×): the run completes, nobody is lost, and
/// every sample each drifter made reaches the planner.
#[test]
fn a_killed_router_is_started_again_and_the_realtime_run_completes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("faulted");
    let args: Vec<&str> = SCENARIO
        .iter()
        .filter(|a| **a != "--restart-planner")
        .copied()
        .chain(["--restart-router", "--clock", "realtime", "--speed", "60"])
        .collect();
    let mut launch = Launch::start(&args, &out);
    launch.wait_for_line("drifter/2: in the water");
    launch.kill("router");
    let (status, log) = launch.finish(Duration::from_secs(600));
    assert!(status.success(), "launch failed: {status}; {log:#?}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["comms"]["lost_agents"], serde_json::json!([]), "{summary}");
    for d in read_drifters_csv(&out.join("drifters.csv")) {
        assert!(!d.lost && d.made > 50, "{d:?}");
        assert_eq!((d.received, d.unsent), (d.made, 0), "{d:?}");
    }
}
