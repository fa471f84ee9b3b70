//! Process faults across processes under `launch --processes` with every `--restart-…`
//! flag (a supervisor starting what dies again, as systemd would): an outside killer
//! SIGKILLs the planner, the ASV, a drifter and the router five times each under
//! lockstep, and the router twice and the others once under realtime, at moments it
//! chooses. Every agent keeps a journal of what it took; a process started
//! again reads it back and takes the run up where the old one stood, and the links send
//! again what each peer says it lacks. Under lockstep the run's deterministic outputs are
//! those of the in-memory run, bit for bit; under realtime the run completes and nothing
//! a drifter made is lost.

use std::time::Duration;

use driftfleet_runtime::journal;
use driftfleet_test_support::{Exe, Launch, deterministic_outputs, drifters, first_differing_output, summary};
use driftfleet_wire::AgentId;

const EXE: Exe = Exe(env!("CARGO_BIN_EXE_driftfleet"));

const SCENARIO: &[&str] = &[
    "--field",
    "norkyst:5",
    "--asv-time",
    "45min",
    "--drifter-life",
    "40min",
    "--drifters",
    "4",
    "--strategy",
    "drifters-at-start",
    "--links",
    "lossy",
    "--seed",
    "7",
];

/// The lockstep run's ASV time (the realtime one keeps 45 min: at 60× it lasts 45 s).
const LOCKSTEP_ASV_TIME: &str = "120min";

const RESTARTS: &[&str] = &[
    "--restart-router",
    "--restart-planner",
    "--restart-asv",
    "--restart-drifters",
];

/// The realtime killer's plan: who, after how long since the previous kill.
const KILLS: &[(&str, u64)] = &[
    ("planner", 300),
    ("asv/0", 800),
    ("drifter/1", 800),
    ("router", 800),
    ("router", 1500),
];

/// The lockstep killer's plan: each process five times, in turn.
fn five_of_each() -> Vec<(&'static str, u64)> {
    (0..5)
        .flat_map(|_| [("planner", 300), ("asv/0", 400), ("drifter/1", 400), ("router", 500)])
        .collect()
}

/// Kills by `plan` while the run goes on; returns who was killed (a kill after the run
/// ended is skipped).
fn kill_by_plan(launch: &Launch, plan: &[(&str, u64)]) -> Vec<String> {
    let mut killed = Vec::new();
    for (role, after_ms) in plan {
        std::thread::sleep(Duration::from_millis(*after_ms));
        if launch.try_kill(role).is_some() {
            killed.push(role.to_string());
        }
    }
    killed
}

#[test]
fn lockstep_outputs_equal_the_in_memory_run_under_five_kills_of_every_process() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    // Long enough in wall time for twenty kills with the processes' restarts between.
    let scenario: Vec<&str> = SCENARIO
        .iter()
        .map(|&a| if a == "45min" { LOCKSTEP_ASV_TIME } else { a })
        .collect();
    let args = ["mission"].iter().chain(&scenario).map(|a| a.as_ref());
    EXE.ok("mission", args.chain(["--out".as_ref(), whole.as_os_str()]));
    let out = dir.path().join("faulted");
    // Checkpoints far more often than by default, so that most restarts load one.
    let every = ["--checkpoint-every", "256"];
    let args: Vec<&str> = scenario.iter().chain(RESTARTS).chain(&every).copied().collect();
    let mut launch = EXE.launch(&args, &out);
    launch.wait_for_line("drifter/3: in the water");
    let plan = five_of_each();
    let killed = kill_by_plan(&launch, &plan);
    let (status, log) = launch.finish(Duration::from_secs(600));
    assert!(status.success(), "launch failed: {status}; {log:#?}");
    assert_eq!(killed.len(), plan.len(), "the run ended before every kill: {killed:?}");
    let (a, b) = (deterministic_outputs(&whole), deterministic_outputs(&out));
    let differs = first_differing_output(&a, &b);
    assert!(
        differs.is_none(),
        "{differs:?} differs from the run without the faults ({killed:?})"
    );
    let comms = summary(&out).comms;
    assert!(comms.lost_agents.is_empty() && comms.outages.is_empty(), "{comms:?}");
    // Every journal stayed within the checkpoint interval (and so did what each restart
    // replayed: a restart after the first checkpoint has only the journal after the
    // latest to read, so the outputs above being equal shows the checkpoints load).
    let state = out.join("state");
    for agent in [AgentId::Planner(0), AgentId::Asv(0), AgentId::Drifter(1), AgentId::Env] {
        let role = agent.key();
        assert!(
            journal::checkpoint_path_of(&state, agent).exists(),
            "{role} took no checkpoint"
        );
        let records = journal::records_in(&journal::path_of(&state, agent)).unwrap();
        assert!(records <= 2 * 256, "{role}'s journal holds {records} records");
    }
}

#[test]
fn planners_on_board_killed_and_started_again_leave_a_fleets_outputs_unchanged() {
    // Two ASVs, each with its planner on board sharing over a lossy vehicle link: either
    // planner killed mid-run takes the run up from its journal (its increments, what its
    // peer acknowledged and what it was sent), so the outputs are the in-memory run's.
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let scenario: Vec<&str> = SCENARIO
        .iter()
        .copied()
        .map(|a| if a == "45min" { "60min" } else { a })
        .chain(["--asvs", "2", "--planning", "on-board", "--vehicle-links", "lossy"])
        .collect();
    let args = ["mission"].iter().chain(&scenario).map(|a| a.as_ref());
    EXE.ok("mission", args.chain(["--out".as_ref(), whole.as_os_str()]));
    let out = dir.path().join("faulted");
    let args: Vec<&str> = scenario
        .iter()
        .copied()
        .chain(["--restart-planner", "--checkpoint-every", "256"])
        .collect();
    let mut launch = EXE.launch(&args, &out);
    launch.wait_for_line("drifter/7: in the water");
    let plan = [
        ("planner/1", 300),
        ("planner", 500),
        ("planner/1", 500),
        ("planner", 500),
    ];
    let killed = kill_by_plan(&launch, &plan);
    let (status, log) = launch.finish(Duration::from_secs(600));
    assert!(status.success(), "launch failed: {status}; {log:#?}");
    assert_eq!(killed.len(), plan.len(), "the run ended before every kill: {killed:?}");
    let (a, b) = (deterministic_outputs(&whole), deterministic_outputs(&out));
    let differs = first_differing_output(&a, &b);
    assert!(
        differs.is_none(),
        "{differs:?} differs from the run without the faults ({killed:?})"
    );
    let planners = |d: &std::path::Path| std::fs::read_to_string(d.join("planners.csv")).unwrap();
    assert_eq!(planners(&whole), planners(&out), "each planner's model over time");
}

#[test]
fn a_realtime_run_completes_and_loses_nothing_under_kills_of_every_process() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("faulted");
    // Links that lose a fifth of the messages but whose store and forward gets every
    // sample through before the survey ends (the "lossy" preset does not, fault or none).
    let args: Vec<&str> = SCENARIO
        .iter()
        .copied()
        .map(|a| {
            if a == "lossy" {
                "latency=0.5,jitter=1,loss=0.2"
            } else {
                a
            }
        })
        .chain(RESTARTS.iter().copied())
        .chain(["--clock", "realtime", "--speed", "60"])
        .collect();
    let mut launch = EXE.launch(&args, &out);
    launch.wait_for_line("drifter/3: in the water");
    let killed = kill_by_plan(&launch, KILLS);
    let (status, log) = launch.finish(Duration::from_secs(600));
    assert!(status.success(), "launch failed: {status}; {log:#?}");
    assert_eq!(killed.len(), KILLS.len(), "the run ended before every kill: {killed:?}");
    let comms = summary(&out).comms;
    assert!(comms.lost_agents.is_empty(), "{comms:?}");
    for d in drifters(&out) {
        assert!(!d.lost && d.made > 50, "{d:?}");
        assert_eq!((d.received, d.unsent), (d.made, 0), "{d:?}");
    }
}
