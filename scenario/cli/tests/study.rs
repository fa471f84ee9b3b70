//! Studies: shards merged equal the whole study; an interrupted study resumes to the same
//! tables without a half-written run; the report is rebuilt from the folder alone.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

mod common;

use common::figure;

const EXE: &str = env!("CARGO_BIN_EXE_driftfleet");

/// A small study on a short base mission: 2 fields × 2 strategies × F_n 15 = 4 runs.
fn study_args(base: &Path, jobs: &str) -> Vec<String> {
    study_args_on(base, jobs, "0-1")
}

fn study_args_on(base: &Path, jobs: &str, fields: &str) -> Vec<String> {
    [
        "study",
        "paper",
        "--fields",
        fields,
        "--strategies",
        "lawnmower,adaptive-drifters-b30",
        "--fn",
        "15",
        "--jobs",
        jobs,
        "--scenario",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([base.display().to_string()])
    .collect()
}

fn base(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("base.toml");
    std::fs::write(
        &p,
        "[fleet]\nasv_time = \"12min\"\ndrifter_life = \"10min\"\ndrifters = 2\n",
    )
    .unwrap();
    p
}

fn study(dir: &Path, extra: &[&str], out: &Path) {
    study_on(dir, "0-1", extra, out)
}

fn study_on(dir: &Path, fields: &str, extra: &[&str], out: &Path) {
    let o = Command::new(EXE)
        .args(study_args_on(&base(dir), "2", fields))
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A study of another kind than the paper's (`comms`, `fleet`): `driftfleet study ARGS
/// --jobs 2 --scenario BASE --out OUT`, which must succeed; its summary.csv.
fn study_of(args: &[&str], dir: &Path, out: &Path) -> String {
    let o = Command::new(EXE)
        .arg("study")
        .args(args)
        .args(["--jobs", "2", "--scenario"])
        .arg(base(dir))
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    tables(out).1
}

/// The run ids of a study's summary.csv, in its order.
fn run_ids(summary: &str) -> Vec<&str> {
    summary.lines().skip(1).map(|l| l.split(',').next().unwrap()).collect()
}

fn tables(out: &Path) -> (String, String) {
    (
        std::fs::read_to_string(out.join("metrics.csv")).unwrap(),
        std::fs::read_to_string(out.join("summary.csv")).unwrap(),
    )
}

#[test]
fn shards_merged_equal_the_whole_study_and_the_report_rebuilds_from_files() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    study(dir.path(), &[], &whole);
    let (metrics, summary) = tables(&whole);
    assert_eq!(summary.lines().count(), 5, "{summary}");
    assert!(
        summary.contains("f01-adaptive-drifters-b30-fn15,norkyst:1,adaptive-drifters-b30,15,30,"),
        "{summary}"
    );
    assert!(metrics.lines().count() > 8, "{metrics}");
    for f in ["fig5_rmse_fn15.png", "fig6_rmse_120min_fn15.png", "report.md"] {
        assert!(whole.join(f).is_file(), "{f}");
    }
    let report = std::fs::read_to_string(whole.join("report.md")).unwrap();
    assert!(
        report.contains("| lawnmower |") && report.contains("| adaptive-drifters-b30 |"),
        "{report}"
    );

    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    study(dir.path(), &["--shard", "1/2"], &a);
    study(dir.path(), &["--shard", "2/2"], &b);
    assert_eq!(std::fs::read_dir(a.join("runs")).unwrap().count(), 2);
    let merged = dir.path().join("merged");
    let o = Command::new(EXE)
        .args(["study", "merge", "--out"])
        .arg(&merged)
        .arg(&a)
        .arg(&b)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(tables(&merged), (metrics.clone(), summary.clone()));

    // The report from the files alone, after the tables and figures are gone.
    for f in ["metrics.csv", "summary.csv", "fig5_rmse_fn15.png", "report.md"] {
        std::fs::remove_file(whole.join(f)).unwrap();
    }
    let o = Command::new(EXE).arg("report").arg(&whole).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(tables(&whole), (metrics, summary));
    assert!(whole.join("fig5_rmse_fn15.png").is_file());

    // A run's label comes from its summary, not its folder's name.
    let runs = whole.join("runs");
    std::fs::rename(
        runs.join("f01-adaptive-drifters-b30-fn15"),
        runs.join("f01-renamed-by-hand"),
    )
    .unwrap();
    let o = Command::new(EXE).arg("report").arg(&whole).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (_, renamed) = tables(&whole);
    assert!(
        renamed.contains("f01-renamed-by-hand,norkyst:1,adaptive-drifters-b30,15,30,"),
        "{renamed}"
    );
    // A key renamed in one run stops the report with the file and the key, never a zero in
    // the tables.
    let path = runs.join("f00-lawnmower-fn15/summary.json");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replace("\"rmse_at_30_min_mps\"", "\"rmse_30\"")).unwrap();
    let o = Command::new(EXE).arg("report").arg(&whole).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("f00-lawnmower-fn15/summary.json") && err.contains("rmse_30"),
        "{err}"
    );
}

/// Runs whose folder has been renamed into place: a `.partial` folder may already hold
/// its summary.json in the instant before the rename, and is not finished.
fn finished_runs(out: &Path) -> usize {
    std::fs::read_dir(out.join("runs"))
        .map(|d| {
            d.filter_map(Result::ok)
                .filter(|e| !e.file_name().to_string_lossy().ends_with(".partial"))
                .filter(|e| e.path().join("summary.json").is_file())
                .count()
        })
        .unwrap_or(0)
}

#[test]
fn an_interrupted_study_resumes_without_a_half_written_run() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    study(dir.path(), &[], &whole);
    let out = dir.path().join("interrupted");
    let mut child = Command::new(EXE)
        .args(study_args(&base(dir.path()), "1"))
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Kill it once the first run is in and the second under way.
    let started = Instant::now();
    loop {
        let done = finished_runs(&out);
        assert!(
            child.try_wait().unwrap().is_none(),
            "the study ended before it could be interrupted"
        );
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "no run finished in 5 minutes"
        );
        if done >= 1 {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    // What it was writing when killed is there but not part of the study; pretend the
    // kill came mid-file for good measure.
    let partial = out.join("runs").join("f00-lawnmower-fn15.partial");
    std::fs::create_dir_all(&partial).unwrap();
    std::fs::write(partial.join("metrics.csv"), "t_s,rmse_mps\n1.0,").unwrap();
    let done_before = finished_runs(&out);
    assert!(done_before < 4, "the study finished before it could be interrupted");

    let o = Command::new(EXE)
        .args(study_args(&base(dir.path()), "2"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains(&format!("{} this time", 4 - done_before)), "{said}");
    assert_eq!(tables(&out), tables(&whole));
    let left: Vec<String> = std::fs::read_dir(out.join("runs"))
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".partial"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn the_zenoh_driver_gives_the_same_study() {
    let dir = tempfile::tempdir().unwrap();
    let (memory, zenoh) = (dir.path().join("memory"), dir.path().join("zenoh"));
    study_on(dir.path(), "1", &[], &memory);
    study_on(dir.path(), "1", &["--driver", "zenoh"], &zenoh);
    assert_eq!(tables(&zenoh), tables(&memory));
    assert_eq!(tables(&memory).1.lines().count(), 3);
}

/// A comms study: a drifter strategy at the ideal link and at 60 % independent loss with
/// and without store and forward, the ASV alone once; its tables, comms.csv, figure and
/// thresholds.
#[test]
fn a_comms_study_sweeps_links_and_counts_what_store_and_forward_saves() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("comms");
    let summary = study_of(
        &[
            "comms",
            "--fields",
            "0",
            "--loss",
            "0.6",
            "--burst",
            "none",
            "--latency",
            "none",
            "--range",
            "none",
            "--strategies",
            "drifters-at-start,adaptive",
        ],
        dir.path(),
        &out,
    );
    let ids = run_ids(&summary);
    assert_eq!(
        ids,
        [
            "f00-adaptive-fn15-ideal",
            "f00-drifters-at-start-fn15-ideal",
            "f00-drifters-at-start-fn15-loss-0.600-nosaf",
            "f00-drifters-at-start-fn15-loss-0.600-saf",
        ]
    );
    let header: Vec<&str> = summary.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let row = |id: &str| -> Vec<String> {
        let line = summary.lines().find(|l| l.starts_with(&format!("{id},"))).unwrap();
        line.split(',').map(String::from).collect()
    };
    let lost = |id: &str| {
        let r = row(id);
        let made: u64 = r[col("drifter_samples_made")].parse().unwrap();
        let got: u64 = r[col("drifter_samples_received")].parse().unwrap();
        (made, made - got)
    };
    let (made, lost_saf) = lost("f00-drifters-at-start-fn15-loss-0.600-saf");
    let (made_nosaf, lost_nosaf) = lost("f00-drifters-at-start-fn15-loss-0.600-nosaf");
    assert!(made > 50 && made_nosaf > 50, "{summary}");
    assert_eq!(lost_saf, 0, "store and forward delivers every sample: {summary}");
    // Without it each sample is sent once: about 60 % never arrive.
    let share = lost_nosaf as f64 / made_nosaf as f64;
    assert!((0.5..0.7).contains(&share), "lost {lost_nosaf} of {made_nosaf}");
    assert_eq!(row("f00-drifters-at-start-fn15-loss-0.600-nosaf")[col("link")], "loss");
    let comms = std::fs::read_to_string(out.join("comms.csv")).unwrap();
    assert!(
        comms.contains("15,drifters-at-start,loss,0.6,false,drifter samples lost,1,"),
        "{comms}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("| drifters-at-start | loss | no |"), "{report}");
    assert!(
        report.contains("![independent loss probability](comms_loss_fn15.png)"),
        "{report}"
    );
    let (w, h, colours) = figure(&out.join("comms_loss_fn15.png"));
    // Missions this short reach no 30 min: the final RMSE and samples lost, side by side.
    assert!((w, h) == (1240, 620) && colours > 20, "{w}×{h}, {colours} colours");
}

#[test]
fn a_fleet_study_runs_each_configuration_once_and_says_what_a_vehicle_buys() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fleet");
    let summary = study_of(
        &[
            "fleet",
            "--fields",
            "0",
            "--asvs",
            "1,2",
            "--drifters",
            "4",
            "--vehicle-links",
            "bursts10",
            "--planning",
            "fleet,on-board",
        ],
        dir.path(),
        &out,
    );
    // One ASV runs once (no link between vehicles, one planner); two run each way.
    let ids = run_ids(&summary);
    assert_eq!(
        ids,
        [
            "f00-asvs1-d004-ideal-fleet-fn15",
            "f00-asvs2-d004-bursts10-fleet-fn15",
            "f00-asvs2-d004-bursts10-on-board-fn15",
        ]
    );
    // Two ASVs carry two drifters each, and the on-board run has two planners.
    let two = out.join("runs/f00-asvs2-d004-bursts10-on-board-fn15");
    let drifters = std::fs::read_to_string(two.join("drifters.csv")).unwrap();
    assert_eq!(drifters.lines().count(), 1 + 4, "{drifters}");
    assert!(two.join("planners.csv").is_file());
    let fleet = std::fs::read_to_string(out.join("fleet.csv")).unwrap();
    assert!(
        fleet.starts_with("asvs,drifters,vehicle_link,planning,runs,mean,low_95,high_95\n"),
        "{fleet}"
    );
    assert!(fleet.contains("\n1,4,none,fleet,1,"), "{fleet}");
    assert!(fleet.contains("\n2,4,bursts10,on-board,1,"), "{fleet}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("| 4 | bursts10 | on board |"), "{report}");
    assert!(report.contains("1 → 2: "), "{report}");
    let (w, _, colours) = figure(&out.join("fleet_rmse_drifters.png"));
    assert!(w == 620 && colours > 20, "{w}, {colours} colours");
}
