//! The `driftfleet` binary end to end: what a user types and what they get.

use std::path::Path;
use std::process::{Command, Output};

use driftfleet_formats::trajectory_csv;
use driftfleet_system_tests::{max_trajectory_difference_m, opendrift_file};

fn driftfleet(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_driftfleet"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run driftfleet")
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

fn fails_with(out: &Output, needle: &str) {
    assert!(!out.status.success(), "should have failed");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(needle), "expected {needle:?} in: {err}");
}

#[test]
fn advect_reproduces_opendrift_from_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let field = opendrift_file("flow_field.csv");
    let seeds = opendrift_file("seeds.csv");
    for (scheme, reference) in [("euler", "traj_euler_dt5.csv"), ("opendrift-rk4", "traj_rk4_dt5.csv")] {
        let out = dir.path().join(format!("{scheme}.csv"));
        let text = ok(&driftfleet(
            &[
                "advect",
                "--field",
                field.to_str().unwrap(),
                "--seeds",
                seeds.to_str().unwrap(),
                "--x-column",
                "x_m_opendrift",
                "--y-column",
                "y_m_opendrift",
                "--scheme",
                scheme,
                "--dt",
                "5",
                "--duration",
                "4h",
                "--out",
                out.to_str().unwrap(),
            ],
            dir.path(),
        ));
        assert!(text.contains("10 trajectories"), "{text}");
        let ours = trajectory_csv::read(&out).unwrap();
        let reference = trajectory_csv::read(&opendrift_file(reference)).unwrap();
        let d = max_trajectory_difference_m(&ours, &reference).unwrap();
        assert!(d < 1e-3, "{scheme}: {d} m");
    }
}

#[test]
fn field_commands_show_list_and_describe() {
    let dir = tempfile::tempdir().unwrap();
    let list = ok(&driftfleet(&["field", "list"], dir.path()));
    assert!(
        list.contains("norkyst:K") && list.contains("random:length") && list.contains("MET Norway"),
        "{list}"
    );
    let info = ok(&driftfleet(&["field", "info", "norkyst:0"], dir.path()));
    assert!(
        info.contains("155 columns × 100 rows, 5 m cells") && info.contains("3 land cells"),
        "{info}"
    );
    ok(&driftfleet(
        &["field", "show", "jet", "--out", "figs/jet.png"],
        dir.path(),
    ));
    let png = std::fs::read(dir.path().join("figs/jet.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    ok(&driftfleet(
        &["field", "export", "eddies:count=3", "--out", "e.csv"],
        dir.path(),
    ));
    let info = ok(&driftfleet(&["field", "info", "e.csv"], dir.path()));
    assert!(info.contains("155 columns"), "{info}");
    ok(&driftfleet(
        &[
            "advect",
            "--field",
            "e.csv",
            "--duration",
            "10min",
            "--diffusivity",
            "0.01",
            "--out",
            "t.csv",
            "--plot",
            "t.png",
        ],
        dir.path(),
    ));
    assert!(dir.path().join("t.png").exists());
}

#[test]
fn bad_input_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    fails_with(
        &driftfleet(&["field", "info", "norkyst:40"], dir.path()),
        "fields 0 to 24",
    );
    fails_with(
        &driftfleet(&["advect", "--duration", "four hours"], dir.path()),
        "--duration \"four hours\"",
    );
    fails_with(&driftfleet(&["advect", "--scheme", "rk45"], dir.path()), "rk45");
    fails_with(
        &driftfleet(&["advect", "--seeds", "nowhere.csv"], dir.path()),
        "nowhere.csv",
    );
    fails_with(&driftfleet(&["advect", "--dt=0"], dir.path()), "dt_s");
    fails_with(&driftfleet(&["field", "info", "x.nc"], dir.path()), "field import");
}

#[test]
fn assimilate_writes_one_row_per_water_cell_and_names_bad_rows() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("s.csv"),
        "x_m,y_m,u_mps,v_mps\n100,100,0.2,0.1\n102,101,0.21,0.1\n400,250,-0.1,0.3\n",
    )
    .unwrap();
    let text = ok(&driftfleet(
        &[
            "assimilate",
            "--samples",
            "s.csv",
            "--exact",
            "--out",
            "p.csv",
            "--plot",
            "p.png",
        ],
        dir.path(),
    ));
    assert!(text.contains("15497 water cells from 3 samples"), "{text}");
    let csv = std::fs::read_to_string(dir.path().join("p.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("i,j,x_m,y_m,u_mean,v_mean,variance"));
    assert_eq!(lines.count(), 15497);
    assert!(dir.path().join("p.png").exists());
    std::fs::write(
        dir.path().join("bad.csv"),
        "x_m,y_m,u_mps,v_mps\n100,100,0.2,0.1\n767,17,0.1,0\n1e4,3,0,0\n",
    )
    .unwrap();
    // (767, 17) is in the islet's land cell (153, 3).
    fails_with(
        &driftfleet(&["assimilate", "--samples", "bad.csv"], dir.path()),
        "bad.csv, line 3: sample row 1",
    );
    let text = ok(&driftfleet(
        &["assimilate", "--samples", "bad.csv", "--skip-bad", "--out", "q.csv"],
        dir.path(),
    ));
    assert!(text.contains("1 outside the grid, 1 on land"), "{text}");
}

#[test]
fn mission_writes_metrics_summary_and_figures() {
    let dir = tempfile::tempdir().unwrap();
    let text = ok(&driftfleet(
        &[
            "mission",
            "--strategy",
            "adaptive-drifters",
            "--asv-time",
            "25min",
            "--drifter-life",
            "20min",
            "--out",
            "run",
        ],
        dir.path(),
    ));
    assert!(
        text.contains("adaptive-drifters:") && text.contains("drifters deployed"),
        "{text}"
    );
    let run = dir.path().join("run");
    let metrics = std::fs::read_to_string(run.join("metrics.csv")).unwrap();
    assert!(metrics.starts_with("t_s,rmse_mps,"));
    assert!(metrics.lines().count() > 3);
    let summary = std::fs::read_to_string(run.join("summary.json")).unwrap();
    assert!(
        summary.contains("\"strategy\": \"adaptive-drifters\"") && summary.contains("final_rmse_mps"),
        "{summary}"
    );
    for f in ["final.png", "rmse.png"] {
        assert_eq!(&std::fs::read(run.join(f)).unwrap()[1..4], b"PNG", "{f}");
    }
    fails_with(
        &driftfleet(&["mission", "--strategy", "zigzag"], dir.path()),
        "--strategy \"zigzag\"",
    );
    fails_with(&driftfleet(&["mission", "--fn", "0", "--out", "x"], dir.path()), "f_n");
}

#[test]
fn assimilate_takes_a_scalar_column() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("s.csv"),
        "x_m,y_m,u_mps,v_mps,scalar\n100,100,0.2,0.1,8.5\n300,200,0.1,0.0,9.0\n",
    )
    .unwrap();
    ok(&driftfleet(
        &["assimilate", "--samples", "s.csv", "--exact", "--out", "p.csv"],
        dir.path(),
    ));
    let csv = std::fs::read_to_string(dir.path().join("p.csv")).unwrap();
    assert!(
        csv.starts_with("i,j,x_m,y_m,u_mean,v_mean,variance,scalar_mean\n"),
        "{}",
        &csv[..80]
    );
    std::fs::write(
        dir.path().join("t.csv"),
        "x_m,y_m,u_mps,v_mps,scalar\n100,100,0.2,0.1,8.5\n300,200,0.1,0.0,\n",
    )
    .unwrap();
    fails_with(
        &driftfleet(&["assimilate", "--samples", "t.csv"], dir.path()),
        "t.csv, line 3: sample row 1: no scalar value",
    );
}
