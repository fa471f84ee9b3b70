//! The `driftfleet` binary end to end: what a user types and what they get.

mod common;

use std::path::Path;
use std::process::Output;

use common::{driftfleet, figure};

use driftfleet_formats::trajectory_csv;
use driftfleet_test_support::{max_trajectory_difference_m, opendrift_file};

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A user error: exit code 1 (not a panic's 101 or an abort's signal) and a message
/// containing `needle`.
fn fails_with(out: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(1),
        "expected a clean failure, got {:?}: {err}",
        out.status
    );
    assert!(!err.contains("panicked"), "{err}");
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
    // A map with a colour scale, arrows and text: many colours, the field's aspect.
    let (w, h, colours) = figure(&dir.path().join("figs/jet.png"));
    assert_eq!(
        (w, h),
        (1150, 691),
        "155 × 100 cells: a 900 × 581 map plus bar and margins"
    );
    assert!(colours > 100, "{colours} colours");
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
    assert!(figure(&dir.path().join("t.png")).2 > 100);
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
    fails_with(&driftfleet(&["advect", "--dt=0"], dir.path()), "--dt 0 s: expected");
    fails_with(&driftfleet(&["field", "info", "x.nc"], dir.path()), "field import");
    // The tiled mode's flags are gone and say what replaced them.
    fails_with(
        &driftfleet(&["mission", "--halo-l", "4"], dir.path()),
        "the tiled mode is gone",
    );
    fails_with(
        &driftfleet(&["assimilate", "--samples", "s.csv", "--tile-l", "5"], dir.path()),
        "--tile-l: the tiled mode is gone, replaced by the spectral mode",
    );
    fails_with(&driftfleet(&["mission", "--kernel", "rbf"], dir.path()), "matern32");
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
    assert!(figure(&dir.path().join("p.png")).2 > 100, "mean and variance maps");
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
    let run = dir.path().join("run");
    use driftfleet_formats::run as files;
    let summary = files::read_summary(&run.join(files::SUMMARY)).unwrap();
    assert_eq!(summary.strategy, "adaptive-drifters");
    let deployed = summary.drifters_deployed;
    assert!((1..=5).contains(&deployed), "{deployed} drifters deployed");
    assert!(
        text.contains("adaptive-drifters: ") && text.contains(&format!(", {deployed} drifters deployed")),
        "{text}"
    );
    // The mission ends when its last drifter does (about 45 min): no RMSE at 60 min.
    assert!(
        summary.rmse_at_30_min_mps.is_some() && summary.rmse_at_60_min_mps.is_none(),
        "{summary:?}"
    );
    let rows = files::read_metrics(&run.join(files::METRICS)).unwrap();
    assert!(rows.len() > 3);
    let last = rows.last().unwrap().rmse_mps;
    assert!(
        (last - summary.final_rmse_mps).abs() < 1e-6,
        "the last row is the final state"
    );
    // Each deploy decision left a decision-state figure (a detour cut short by the end of
    // the ASV's time keeps its drifter); the final state and the RMSE curve too.
    let deploys = rows.iter().filter(|r| r.decision == "deploy").count();
    assert!(deploys as u64 >= deployed, "{deploys} deploy decisions");
    assert!(!run.join(format!("decision_{deploys:02}.png")).exists());
    for n in 0..deploys {
        assert!(figure(&run.join(format!("decision_{n:02}.png"))).2 > 100);
    }
    for f in ["final.png", "rmse.png"] {
        assert!(figure(&run.join(f)).2 > 50, "{f}");
    }
    // A mission over before 30 minutes reports no RMSE for them.
    let text = ok(&driftfleet(
        &[
            "mission",
            "--strategy",
            "adaptive",
            "--asv-time",
            "5min",
            "--out",
            "brief",
        ],
        dir.path(),
    ));
    assert!(text.contains("no RMSE at 30 min (the mission ended before)"), "{text}");
    let brief = std::fs::read_to_string(dir.path().join("brief/summary.json")).unwrap();
    assert!(brief.contains("\"rmse_at_30_min_mps\": null"), "{brief}");
    fails_with(
        &driftfleet(&["mission", "--strategy", "zigzag"], dir.path()),
        "--strategy \"zigzag\"",
    );
    fails_with(
        &driftfleet(&["mission", "--fn", "0", "--out", "x"], dir.path()),
        "--fn 0: expected 1 to 15500",
    );
    // A fleet's settings are named by the key or flag that set them, a vehicle's with its
    // index.
    fails_with(
        &driftfleet(&["mission", "--asvs", "0", "--out", "x"], dir.path()),
        "--asvs 0: expected 1 to 64 vehicles",
    );
    std::fs::write(
        dir.path().join("two.toml"),
        "[fleet]\nasvs = 2\n\n[[fleet.asv]]\n\n[[fleet.asv]]\nstart_cell = [155, 3]\n",
    )
    .unwrap();
    fails_with(
        &driftfleet(&["mission", "--scenario", "two.toml", "--out", "x"], dir.path()),
        "`fleet.asv[1].start_cell` = [155, 3]: expected a cell of the 155 × 100 grid",
    );
    std::fs::write(
        dir.path().join("three.toml"),
        "[fleet]\n[[fleet.asv]]\n[[fleet.asv]]\n[[fleet.asv]]\n",
    )
    .unwrap();
    fails_with(
        &driftfleet(&["mission", "--scenario", "three.toml", "--out", "x"], dir.path()),
        "at most fleet.asvs = 1",
    );
    std::fs::write(dir.path().join("oops.toml"), "[[fleet.asv]]\nspeed = 2.0\n").unwrap();
    fails_with(
        &driftfleet(&["mission", "--scenario", "oops.toml", "--out", "x"], dir.path()),
        "speed",
    );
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

#[test]
fn sizes_and_counts_beyond_what_can_be_run_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A field CSV whose largest index would make an impossible grid (or wrap it).
    std::fs::write(
        d.join("huge.csv"),
        "i,j,x_m,y_m,u_mps,v_mps\n0,0,2.5,2.5,0,0\n1,1,7.5,7.5,0,0\n18446744073709551615,1,2.5,7.5,0,0\n",
    )
    .unwrap();
    fails_with(
        &driftfleet(&["field", "info", "huge.csv"], d),
        "huge.csv, line 4: cell (i=18446744073709551615, j=1) makes the grid",
    );
    std::fs::write(
        d.join("tall.csv"),
        "i,j,x_m,y_m,u_mps,v_mps\n0,0,2.5,2.5,0,0\n1,40000000,7.5,200000002.5,0,0\n",
    )
    .unwrap();
    fails_with(&driftfleet(&["field", "info", "tall.csv"], d), "at most 16777216 cells");
    fails_with(
        &driftfleet(&["field", "info", "uniform:cols=100000000,rows=100000000"], d),
        "at most 16777216 cells",
    );
    // Path lengths, drifter counts and durations the mission cannot use.
    fails_with(
        &driftfleet(&["mission", "--bn", "100000000000000", "--out", "m"], d),
        "--bn 100000000000000: expected 1 to 15500",
    );
    fails_with(
        &driftfleet(&["mission", "--fn", "1000000000000", "--out", "m"], d),
        "--fn 1000000000000: expected 1 to 15500",
    );
    fails_with(
        &driftfleet(&["mission", "--drifters", "1000000", "--out", "m"], d),
        "--drifters 1000000: expected 0 to 720",
    );
    fails_with(
        &driftfleet(&["mission", "--drifter-life", "100000000h", "--out", "m"], d),
        "--drifter-life 360000000000 s: expected a duration from 0 to 7 days",
    );
    fails_with(
        &driftfleet(&["mission", "--asv-time", "30d", "--out", "m"], d),
        "--asv-time 2592000 s: expected a duration from 0 to 7 days",
    );
    fails_with(
        &driftfleet(&["mission", "--noise-floor=-1", "--out", "m"], d),
        "--noise-floor -1: expected a positive finite number",
    );
    // Trajectories too long to step or to store.
    fails_with(
        &driftfleet(&["advect", "--duration", "100000h", "--dt", "0.001"], d),
        "--duration 360000000 s",
    );
    fails_with(
        &driftfleet(&["advect", "--duration", "2000h", "--dt", "1"], d),
        "trajectory points; at most 1e8",
    );
    assert!(
        !d.join("m").join("metrics.csv").exists(),
        "nothing written for a refused mission"
    );
}

#[test]
fn a_gp_failure_names_the_samples_file_and_row() {
    let dir = tempfile::tempdir().unwrap();
    // Four samples a tenth of a millimetre apart, with a vanishing noise variance.
    std::fs::write(
        dir.path().join("close.csv"),
        "x_m,y_m,u_mps,v_mps\n300,200,0.1,0\n100,100,0.2,0.1\n100.0001,100,0.2,0.1\n100.0002,100,0.2,0.1\n100.0003,100,0.2,0.1\n",
    )
    .unwrap();
    let out = driftfleet(
        &[
            "assimilate",
            "--samples",
            "close.csv",
            "--exact",
            "--noise-var",
            "1e-30",
        ],
        dir.path(),
    );
    fails_with(&out, "close.csv, line ");
    fails_with(&out, "is too close to earlier samples for the noise variance 1e-30");
    let err = String::from_utf8_lossy(&out.stderr);
    // The failing sample is one of the close ones (file lines 4–6), named by its line.
    let line: usize = err
        .split("line ")
        .nth(1)
        .unwrap()
        .split(':')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((4..=6).contains(&line), "{err}");
    assert!(err.contains(&format!("sample row {}", line - 2)), "{err}");
    fails_with(
        &driftfleet(
            &[
                "assimilate",
                "--samples",
                "close.csv",
                "--fit-max-samples",
                "100000000000",
            ],
            dir.path(),
        ),
        "--fit-max-samples 100000000000: expected 1 to 5000",
    );
}

/// A folder with a scenario whose drifter 7 is real (its track from `--track`), and the
/// test data folder the tracks are in.
fn real_drifter_scenario() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("s.toml"),
        "seed = 5\n[frame]\norigin_lat_deg = 60.4\norigin_lon_deg = 5.3\n[fleet]\nasv_time = \"10min\"\nexternal_drifters = [7]\n[strategy]\nname = \"lawnmower\"\n",
    )
    .unwrap();
    (dir, Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data"))
}

fn mission_with_track(dir: &tempfile::TempDir, track: &str, out: &str) -> std::process::Output {
    driftfleet(
        &["mission", "--scenario", "s.toml", "--track", track, "--out", out],
        dir.path(),
    )
}

/// OpenDrift's output as a real drifter's track: trajectory 1 of a CF trajectory netCDF
/// (tests/data/opendrift-track.nc, written by make_opendrift_track.py in OpenDrift's
/// layout) gives the same samples as the same fixes in a track CSV.
#[cfg(feature = "netcdf")]
#[test]
fn an_opendrift_trajectory_file_feeds_a_real_drifter_like_its_csv() {
    let (dir, data) = real_drifter_scenario();
    let nc = format!("7={}#1@30", data.join("opendrift-track.nc").display());
    let csv = format!("7={}@30", data.join("opendrift-track.csv").display());
    let run = |track: &str, out: &str| mission_with_track(&dir, track, out);
    ok(&run(&nc, "nc"));
    ok(&run(&csv, "csv"));
    let drifter_rows = |out: &str| -> Vec<String> {
        std::fs::read_to_string(dir.path().join(out).join("samples.csv"))
            .unwrap()
            .lines()
            .filter(|l| l.split(',').nth(1) == Some("drifter7"))
            .map(String::from)
            .collect()
    };
    let (from_nc, from_csv) = (drifter_rows("nc"), drifter_rows("csv"));
    assert!(from_nc.len() > 10, "the track gave {} samples", from_nc.len());
    assert_eq!(from_nc, from_csv);
    let both = format!("7={}", data.join("opendrift-track.nc").display());
    fails_with(&run(&both, "x"), "holds 2 trajectories; choose one as FILE#K");
}

/// Built without the netcdf feature, a netCDF track is refused, saying so.
#[cfg(not(feature = "netcdf"))]
#[test]
fn a_netcdf_track_is_refused_by_a_build_without_netcdf() {
    let (dir, data) = real_drifter_scenario();
    let nc = format!("7={}#1@30", data.join("opendrift-track.nc").display());
    let run = |track: &str, out: &str| mission_with_track(&dir, track, out);
    fails_with(&run(&nc, "nc"), "built without netCDF support");
}

/// A netCDF file's first bytes: classic (`CDF`) or netCDF-4 (HDF5).
#[cfg(feature = "netcdf")]
fn is_netcdf(path: &Path) -> bool {
    let bytes = std::fs::read(path).unwrap_or_default();
    bytes.starts_with(b"CDF") || bytes.starts_with(b"\x89HDF")
}

#[cfg(feature = "netcdf")]
#[test]
fn the_estimate_is_written_as_netcdf_by_assimilate_and_by_a_mission() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("s.csv"),
        "x_m,y_m,u_mps,v_mps\n100,100,0.2,0.1\n400,250,-0.1,0.3\n",
    )
    .unwrap();
    let text = ok(&driftfleet(
        &["assimilate", "--samples", "s.csv", "--out", "est/p.nc"],
        dir.path(),
    ));
    assert!(text.contains("wrote est/p.nc"), "{text}");
    assert!(is_netcdf(&dir.path().join("est/p.nc")));
    let text = ok(&driftfleet(
        &[
            "mission",
            "--strategy",
            "lawnmower",
            "--asv-time",
            "5min",
            "--out",
            "run",
            "--estimate-nc",
            "run/final.nc",
        ],
        dir.path(),
    ));
    assert!(text.contains("wrote run/final.nc"), "{text}");
    assert!(is_netcdf(&dir.path().join("run/final.nc")));
}

#[cfg(not(feature = "netcdf"))]
#[test]
fn the_estimate_as_netcdf_is_refused_by_a_build_without_netcdf() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.csv"), "x_m,y_m,u_mps,v_mps\n100,100,0.2,0.1\n").unwrap();
    let out = driftfleet(&["assimilate", "--samples", "s.csv", "--out", "p.nc"], dir.path());
    fails_with(&out, "p.nc: this driftfleet was built without netCDF support");
    let out = driftfleet(
        &[
            "mission",
            "--asv-time",
            "5min",
            "--out",
            "run",
            "--estimate-nc",
            "run/final.nc",
        ],
        dir.path(),
    );
    fails_with(&out, "run/final.nc: this driftfleet was built without netCDF support");
    // Said before the mission, not after its work.
    assert!(!dir.path().join("run").exists());
}
