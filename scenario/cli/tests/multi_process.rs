//! The multi-process run: `driftfleet launch --processes` (a router and one process per
//! agent), with one drifter's process killed mid-run.

use std::process::Stdio;
use std::time::Duration;

use driftfleet_test_support::{DrifterRow, Exe, deterministic_outputs, drifters, first_differing_output, summary};

const EXE: Exe = Exe(env!("CARGO_BIN_EXE_driftfleet"));

/// A short mission with latency, jitter and 20 % loss (no range limit, so that every
/// surviving drifter can deliver everything before the run ends).
const SCENARIO: &[&str] = &[
    "--field",
    "norkyst:0",
    "--asv-time",
    "30min",
    "--drifter-life",
    "40min",
    "--drifters",
    "3",
    "--links",
    "latency=0.5,jitter=1,loss=0.2",
    "--seed",
    "5",
];

fn mission(out: &std::path::Path) -> Vec<DrifterRow> {
    let status = EXE
        .command()
        .arg("mission")
        .args(SCENARIO)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    drifters(out)
}

#[test]
fn a_killed_drifter_process_is_reported_lost_and_the_run_finishes_without_it() {
    let dir = tempfile::tempdir().unwrap();
    let whole = mission(&dir.path().join("whole"));
    let out = dir.path().join("killed");
    // Not started again: lost once its token has been gone 3 s.
    let args: Vec<&str> = SCENARIO.iter().copied().chain(["--lost-after", "3s"]).collect();
    let mut launch = EXE.launch(&args, &out);
    // Kill drifter 0's process once drifter 1 is in the water: drifter 0 has been sampling
    // and sending for a while by then.
    launch.wait_for_line("drifter/1: in the water");
    let pids_before: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("processes.json")).unwrap()).unwrap();
    let killed = launch.kill("drifter/0") as libc::pid_t;
    let (status, log) = launch.finish(Duration::from_secs(600));
    assert!(status.success(), "launch failed: {status}; {log:#?}");
    // The killed process is gone, and launch left no other behind.
    assert_ne!(
        unsafe { libc::kill(killed, 0) },
        0,
        "drifter 0's process is still there"
    );
    for (role, pid) in pids_before.as_object().unwrap() {
        let pid = pid.as_i64().unwrap() as libc::pid_t;
        // Reaped children no longer exist (ESRCH).
        assert_ne!(unsafe { libc::kill(pid, 0) }, 0, "{role} ({pid}) is still running");
    }

    let drifters = drifters(&out);
    assert_eq!(drifters.len(), 3, "{drifters:?}");
    let lost = &drifters[0];
    assert!(lost.lost, "{lost:?}");
    // What it put on the air counts as made; what of that never arrived, as unsent.
    assert!(lost.made > 20, "{lost:?}");
    assert_eq!(lost.unsent, lost.made - lost.received, "{lost:?}");
    // Killed early in its life: it delivered far less than it did in the whole run.
    assert!(lost.received < whole[0].received / 2, "{lost:?} against {:?}", whole[0]);
    for d in &drifters[1..] {
        assert!(!d.lost, "{d:?}");
        assert!(d.made > 100, "{d:?}");
        assert_eq!((d.received, d.unsent), (d.made, 0), "{d:?}");
    }
    let comms = summary(&out).comms;
    assert_eq!(comms.lost_agents, ["drifter/0"], "{comms:?}");
}

#[test]
fn mission_run_and_launch_give_identical_results_with_ideal_and_lossy_links() {
    let dir = tempfile::tempdir().unwrap();
    for links in ["ideal", "latency=0.5,jitter=1.5,burst=0.05/0.2/0/1,range=400/150"] {
        let scenario = [
            "--field",
            "norkyst:0",
            "--asv-time",
            "30min",
            "--drifter-life",
            "15min",
            "--drifters",
            "3",
            "--links",
            links,
        ];
        let mut results = Vec::new();
        for (name, head) in [
            ("mission", &["mission"][..]),
            ("run", &["run"][..]),
            ("launch", &["launch", "--processes"][..]),
        ] {
            let out = dir.path().join(format!("{name}-{}", links.len()));
            let args = head.iter().chain(scenario.iter()).map(|a| a.as_ref());
            EXE.ok(
                &format!("{name} with {links}"),
                args.chain(["--out".as_ref(), out.as_os_str()]),
            );
            results.push((name, deterministic_outputs(&out)));
        }
        let (_, reference) = &results[0];
        assert!(reference[0].lines().count() > 5, "{links}: {}", reference[0]);
        if links != "ideal" {
            assert!(reference[3].contains("drifter/0,planner"), "{}", reference[3]);
        }
        for (name, r) in &results[1..] {
            let differs = first_differing_output(r, reference);
            assert!(
                differs.is_none(),
                "{name} with {links}: {differs:?} differs from mission's"
            );
        }
    }
}

#[test]
fn a_scenario_file_gives_identical_results_from_mission_run_and_launch() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("short.toml");
    std::fs::write(
        &scenario,
        "field = \"norkyst:5\"\nseed = 3\n[fleet]\nasv_time = \"25min\"\ndrifters = 2\ndrifter_life = \"15min\"\n\
         [comms]\nlinks = \"latency=0.5,jitter=1,loss=0.1\"\n[outputs]\ndir = \"unused\"\n",
    )
    .unwrap();
    let mut results = Vec::new();
    for (name, head) in [
        ("mission", &["mission"][..]),
        ("run", &["run"][..]),
        ("launch", &["launch", "--processes"][..]),
    ] {
        let out = dir.path().join(name);
        let tail = [
            "--scenario".as_ref(),
            scenario.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ];
        EXE.ok(name, head.iter().map(|a| a.as_ref()).chain(tail));
        let s = summary(&out);
        assert_eq!((s.field.as_str(), s.seed), ("norkyst:5", 3), "{name}");
        results.push(deterministic_outputs(&out));
    }
    assert!(results[0][0].lines().count() > 3, "{}", results[0][0]);
    assert!(results[1] == results[0], "run differs from mission");
    assert!(results[2] == results[0], "launch differs from mission");
}

#[test]
fn a_fleet_with_planners_on_board_gives_identical_results_from_mission_run_and_launch() {
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("fleet.toml");
    // Two ASVs, each with its own planner; ASV 1 carries one drifter of its own, and the
    // planners share over a link that loses in bursts.
    std::fs::write(
        &scenario,
        "field = \"norkyst:2\"\nseed = 4\n[fleet]\nasvs = 2\nasv_time = \"15min\"\ndrifters = 2\ndrifter_life = \"20min\"\n\
         [[fleet.asv]]\n[[fleet.asv]]\ndrifters = 1\n\
         [strategy]\nname = \"drifters-at-start\"\n\
         [comms]\nplanning = \"on-board\"\nvehicle_links = \"latency=0.5,jitter=1.5,burst=0.1/0.1/0/1\"\n",
    )
    .unwrap();
    let mut results = Vec::new();
    for (name, head) in [
        ("mission", &["mission"][..]),
        ("run", &["run"][..]),
        ("launch", &["launch", "--processes"][..]),
    ] {
        let out = dir.path().join(name);
        let tail = [
            "--scenario".as_ref(),
            scenario.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ];
        EXE.ok(name, head.iter().map(|a| a.as_ref()).chain(tail));
        let planners = std::fs::read_to_string(out.join("planners.csv")).unwrap();
        // summary.json says what each planner shared (the same from every driver).
        let sharing = summary(&out).comms.sharing;
        results.push((deterministic_outputs(&out), planners, sharing));
    }
    let (reference, planners, _) = &results[0];
    // Both planners and the fleet model are scored; ASV 1's samples are named by it.
    let models: std::collections::BTreeSet<&str> =
        planners.lines().skip(1).filter_map(|l| l.split(',').nth(1)).collect();
    assert_eq!(models, ["0", "1", "fleet"].into_iter().collect(), "{planners}");
    assert!(reference[1].contains(",asv1,"), "samples.csv names ASV 1's samples");
    assert_eq!(reference[2].lines().count(), 1 + 3, "three drifters: {}", reference[2]);
    assert!(reference[3].contains("planner/1,planner"), "{}", reference[3]);
    let sharing = summary(&dir.path().join("mission")).comms.sharing;
    assert_eq!(
        sharing.iter().map(|p| p.planner).collect::<Vec<_>>(),
        [0, 1],
        "{sharing:?}"
    );
    assert!(sharing.iter().all(|p| p.increments_added > 0), "{sharing:?}");
    // Not that the two models end equal: on this seed a long burst at the end keeps
    // planner 0's last increment from planner 1 past the survey's end (DRAIN_S), as
    // docs/fleet.md says it can; agents/mission/tests/fleet.rs shows convergence.
    assert!(results[1] == results[0], "run differs from mission");
    assert!(results[2] == results[0], "launch differs from mission");
}
