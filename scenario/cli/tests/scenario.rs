//! Scenario files: what `scenario show` and `scenario check` say, and every class of bad
//! input named by file, line and key with what was expected.

mod common;

use std::path::Path;
use std::process::Output;

use common::driftfleet;

fn stderr(out: &Output) -> String {
    assert!(
        !out.status.success(),
        "expected a failure: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn repo() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn show_prints_every_key_and_what_it_prints_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let out = driftfleet(&["scenario", "show", "--fn", "5", "--links", "lossy"], dir.path());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    for key in [
        "seed = 1",
        "field = \"norkyst:0\"",
        "f_n = 5",
        "b_n = 90",
        "links = \"lossy\"",
        "asv_time = \"2h\"",
        "[estimate]",
        "[clock]",
    ] {
        assert!(text.contains(key), "no `{key}` in\n{text}");
    }
    std::fs::write(dir.path().join("shown.toml"), &text).unwrap();
    let check = driftfleet(&["scenario", "check", "shown.toml"], dir.path());
    let said = String::from_utf8_lossy(&check.stdout);
    assert!(check.status.success(), "{}", String::from_utf8_lossy(&check.stderr));
    assert!(said.contains("F_n = 5") && said.contains("links lossy"), "{said}");
    // And the file run back through show gives the same text.
    let again = driftfleet(&["scenario", "show", "--scenario", "shown.toml"], dir.path());
    assert_eq!(String::from_utf8(again.stdout).unwrap(), text);
}

#[test]
fn the_example_scenarios_check() {
    for file in [
        "paper-default.toml",
        "comms-loss.toml",
        "multi-process.toml",
        "fleet.toml",
    ] {
        let path = repo().join("scenario").join(file);
        let out = driftfleet(&["scenario", "check", path.to_str().unwrap()], &repo());
        assert!(out.status.success(), "{file}: {}", String::from_utf8_lossy(&out.stderr));
    }
    // The paper default is the built-in default, key for key.
    let shown = driftfleet(
        &["scenario", "show", "--scenario", "scenario/paper-default.toml"],
        &repo(),
    );
    let default = driftfleet(&["scenario", "show"], &repo());
    assert_eq!(shown.stdout, default.stdout);
}

#[test]
fn bad_scenarios_are_named_by_file_line_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, &str, &[&str])] = &[
        // An unknown key.
        (
            "[fleet]\nasv_sped_mps = 1.0\n",
            "bad.toml:2",
            &["unknown field `asv_sped_mps`", "expected one of", "asv_speed_mps"],
        ),
        // An unknown section.
        (
            "seed = 2\n[fleeet]\ndrifters = 3\n",
            "bad.toml:2",
            &["unknown field `fleeet`"],
        ),
        // A wrong type.
        (
            "[strategy]\nname = \"adaptive\"\nf_n = \"ten\"\n",
            "bad.toml:3",
            &["`f_n`", "invalid type", "expected usize"],
        ),
        ("seed = -1\n", "bad.toml:1", &["`seed`"]),
        // Not TOML at all.
        ("[fleet\ndrifters = 3\n", "bad.toml:1", &[]),
        // Impossible values.
        (
            "[strategy]\nname = \"zigzag\"\n",
            "bad.toml:2",
            &["`strategy.name`", "\"zigzag\"", "expected one of lawnmower, adaptive"],
        ),
        (
            "[fleet]\nasv_time = \"two hours\"\n",
            "bad.toml:2",
            &["`fleet.asv_time`", "expected a duration"],
        ),
        (
            "[comms]\nlinks = \"loss=2\"\n",
            "bad.toml:2",
            &["`comms.links`", "expected"],
        ),
        // The tiled mode's keys are gone, and say what replaced them.
        (
            "[estimate]\nmode = \"tiled\"\n",
            "bad.toml:2",
            &["`estimate.mode`", "\"spectral\" (which replaced the tiled mode"],
        ),
        (
            "[estimate]\ntile_l = 5.0\n",
            "bad.toml:2",
            &["`estimate.tile_l`", "the tiled mode is gone", "estimate.omega_l"],
        ),
        (
            "[estimate]\nkernel = \"rbf\"\n",
            "bad.toml:2",
            &["`estimate.kernel`", "\"se\", \"matern32\" or \"matern52\""],
        ),
        (
            "[estimate]\nsample_window = \"often\"\n",
            "bad.toml:2",
            &["`estimate.sample_window`", "\"auto\" or a duration"],
        ),
        (
            "[clock]\nmode = \"fast\"\n",
            "bad.toml:2",
            &["`clock.mode`", "\"lockstep\" or \"realtime\""],
        ),
        ("\n[strategy]\nf_n = 0\n", "bad.toml:3", &["`strategy.f_n`", "expected"]),
        (
            "[fleet]\ndrifters = 100000\n",
            "bad.toml:2",
            &["`fleet.drifters`", "expected"],
        ),
        (
            "[estimate]\nkernel_variance = -1.0\n",
            "bad.toml:2",
            &["`estimate.kernel_variance`", "expected"],
        ),
    ];
    for (text, place, words) in cases {
        std::fs::write(dir.path().join("bad.toml"), text).unwrap();
        let e = stderr(&driftfleet(&["scenario", "check", "bad.toml"], dir.path()));
        assert!(e.contains(place), "{text:?}: no {place} in {e}");
        for w in *words {
            assert!(e.contains(w), "{text:?}: no {w:?} in {e}");
        }
        // The commands that run missions refuse it the same way, before doing anything.
        let e = stderr(&driftfleet(
            &["mission", "--scenario", "bad.toml", "--out", "x"],
            dir.path(),
        ));
        assert!(e.contains(place), "mission with {text:?}: {e}");
        assert!(!dir.path().join("x").exists());
    }
    let e = stderr(&driftfleet(&["scenario", "check", "missing.toml"], dir.path()));
    assert!(e.contains("missing.toml"), "{e}");
}

#[test]
fn a_scenario_may_import_its_field_from_netcdf() {
    let dir = tempfile::tempdir().unwrap();
    let nc = repo().join("data/roms/norkyst800_subset_16Nov2015.nc");
    std::fs::write(
        dir.path().join("roms.toml"),
        format!(
            "[import]\nfile = {:?}\ntime = 3\nrows = \"100:200\"\ncols = \"0:155\"\ncell_size_m = 5.0\n\n[fleet]\ndrifter_life = \"1h\"\nslip_factor = -0.02\nfix_period = \"10s\"\n\n[strategy]\nn_f = 7\n",
            nc.display().to_string()
        ),
    )
    .unwrap();
    let out = driftfleet(&["scenario", "check", "roms.toml"], dir.path());
    if cfg!(feature = "netcdf") {
        let said = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(said.contains("norkyst800_subset_16Nov2015.nc (time 3"), "{said}");
    } else {
        let e = stderr(&out);
        assert!(e.contains("without netCDF support") && e.contains("norkyst800"), "{e}");
    }
    // The drifter model and n_f keys reach the mission.
    let shown = driftfleet(&["scenario", "show", "--scenario", "roms.toml"], dir.path());
    let text = String::from_utf8_lossy(&shown.stdout);
    assert!(
        text.contains("slip_factor = -0.02") && text.contains("n_f = 7") && text.contains("fix_period = \"10s\""),
        "{text}"
    );
}

/// With a `[frame]`, an imported field's components are turned from NorKyst's grid axes
/// (θ = 70° − lon from east) to the frame's: the ASV's first sample has the same speed,
/// turned by about 66° at the window's west edge.
#[cfg(feature = "netcdf")]
#[test]
fn an_imported_field_is_turned_to_the_scenarios_frame() {
    let dir = tempfile::tempdir().unwrap();
    let nc = repo().join("data/roms/norkyst800_subset_16Nov2015.nc");
    let import = format!(
        "[import]\nfile = {:?}\n[fleet]\nasv_time = \"1min\"\n[strategy]\nname = \"lawnmower\"\n",
        nc.display().to_string()
    );
    std::fs::write(dir.path().join("grid.toml"), &import).unwrap();
    std::fs::write(
        dir.path().join("east.toml"),
        format!("{import}[frame]\norigin_lat_deg = 59.62\norigin_lon_deg = 3.83\nrotation_deg = 0.0\n"),
    )
    .unwrap();
    let first_sample = |name: &str| -> (f64, f64) {
        let out = driftfleet(
            &["mission", "--scenario", &format!("{name}.toml"), "--out", name],
            dir.path(),
        );
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = std::fs::read_to_string(dir.path().join(name).join("samples.csv")).unwrap();
        let row: Vec<f64> = text
            .lines()
            .nth(1)
            .unwrap()
            .split(',')
            .skip(4)
            .take(2)
            .map(|x| x.parse().unwrap())
            .collect();
        (row[0], row[1])
    };
    let (grid, east) = (first_sample("grid"), first_sample("east"));
    assert!((grid.0.hypot(grid.1) - east.0.hypot(east.1)).abs() < 1e-9);
    let turn = (east.1.atan2(east.0) - grid.1.atan2(grid.0))
        .to_degrees()
        .rem_euclid(360.0);
    assert!((turn - 66.2).abs() < 0.5, "turned {turn}°");
}
