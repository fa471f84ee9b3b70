//! CF/ROMS netCDF import (feature `netcdf`): the embedded default set equals a fresh
//! import of the real file, and every malformed input is a clear error.

use std::path::{Path, PathBuf};

use driftfleet_formats::roms::{self, Components, RomsRequest};
use driftfleet_ocean::embedded;

fn norkyst_file() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/roms/norkyst800_subset_16Nov2015.nc")
}

#[test]
fn embedded_default_set_equals_a_fresh_import() {
    let req = RomsRequest::paper_default(norkyst_file());
    let snaps = roms::import(&req).unwrap();
    let fresh = roms::pack(&req, &snaps, embedded::CREDIT).unwrap();
    assert_eq!(
        fresh.encode(),
        embedded::NORKYST_DEFAULT_BYTES,
        "embedded bytes differ from a fresh import"
    );
    for (k, s) in snaps.iter().enumerate() {
        assert_eq!(s.field, embedded::norkyst(k).unwrap(), "field {k}");
    }
}

#[test]
fn times_are_labelled_in_utc() {
    assert_eq!(roms::utc_label(1_447_632_000.0), "2015-11-16T00:00Z");
    assert_eq!(roms::utc_label(0.0), "1970-01-01T00:00Z");
    assert_eq!(roms::utc_label(951_782_400.0 + 3600.0), "2000-02-29T01:00Z");
}

#[test]
fn staggered_masks_combine_and_values_unpack_exactly() {
    let mut req = RomsRequest::paper_default(norkyst_file());
    req.time_indices = vec![0];
    let s = roms::import(&req).unwrap().remove(0);
    // data/roms/README.md: u missing at (row 3, col 153), (3, 154); v at (3, 154), (4, 154).
    assert_eq!((s.u_invalid, s.v_invalid, s.land), (2, 2, 3));
    assert!(!s.field.is_water(153, 3) && !s.field.is_water(154, 4) && s.field.is_water(152, 3));
    // Against the file's own int16 values, read here straight from netCDF: every water
    // cell is packed ÷ 1000 in f64, not packed × the float32 scale factor 0.001.
    let file = netcdf::open(norkyst_file()).unwrap();
    let mut float32_differs = 0;
    for (name, field) in [("u", s.field.u_mps()), ("v", s.field.v_mps())] {
        let var = file.variable(name).unwrap();
        let raw: Vec<i16> = var.get_values::<i16, _>((0, 0, 100..200, 0..155)).unwrap();
        assert_eq!(raw.len(), field.len());
        for (k, &p) in raw.iter().enumerate() {
            if s.field.water()[k] {
                assert_eq!(field[k], p as f64 / 1000.0, "{name} at {k}");
                float32_differs += usize::from(field[k] != (p as f32 * 0.001f32) as f64);
            } else {
                assert_eq!(field[k], 0.0, "{name} at land cell {k}");
            }
        }
    }
    assert!(
        float32_differs > 10_000,
        "float32 unpacking would differ ({float32_differs} values)"
    );
    let (_, _, d) = s.packed.as_ref().unwrap();
    assert_eq!(*d, 1000.0);
}

fn write_file(path: &Path, build: impl FnOnce(&mut netcdf::FileMut)) {
    let mut f = netcdf::create(path).unwrap();
    build(&mut f);
}

fn small(path: &Path, u_fill_at: &[usize], v_fill_at: &[usize]) {
    write_file(path, |f| {
        f.add_dimension("time", 2).unwrap();
        f.add_dimension("Y", 3).unwrap();
        f.add_dimension("X", 4).unwrap();
        for (name, fills, base) in [("u", u_fill_at, 100i16), ("v", v_fill_at, -50i16)] {
            let mut var = f.add_variable::<i16>(name, &["time", "Y", "X"]).unwrap();
            var.set_fill_value(-32767i16).unwrap();
            var.put_attribute("scale_factor", 0.001f32).unwrap();
            var.put_attribute("add_offset", 0.0f32).unwrap();
            let mut data: Vec<i16> = (0..24).map(|k| base + k as i16).collect();
            for &k in fills {
                data[k] = -32767;
                data[12 + k] = -32767;
            }
            var.put_values(&data, ..).unwrap();
        }
    });
}

fn request(path: &Path) -> RomsRequest {
    RomsRequest {
        path: path.into(),
        u_var: "u".into(),
        v_var: "v".into(),
        time_indices: vec![1],
        depth_index: 0,
        rows: 0..3,
        cols: 0..4,
        cell_size_m: 5.0,
        components: Components::Grid,
    }
}

#[test]
fn fill_values_and_mismatched_masks_become_land() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("small.nc");
    small(&p, &[1, 5], &[5, 6]);
    let s = roms::import(&request(&p)).unwrap().remove(0);
    assert_eq!((s.u_invalid, s.v_invalid, s.land), (2, 2, 3));
    let w = s.field.water();
    assert!(!w[1] && !w[5] && !w[6] && w[0]);
    // time index 1 of u holds 100 + 12 + k.
    assert_eq!(s.field.u_mps()[7], 0.119);
    assert_eq!(s.field.v_mps()[7], (-50 + 12 + 7) as f64 / 1000.0);
}

#[test]
fn float_variables_import_with_their_fill() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("float.nc");
    write_file(&p, |f| {
        f.add_dimension("Y", 2).unwrap();
        f.add_dimension("X", 2).unwrap();
        for name in ["u", "v"] {
            let mut var = f.add_variable::<f32>(name, &["Y", "X"]).unwrap();
            var.set_fill_value(1e20f32).unwrap();
            var.put_values(&[0.25f32, 1e20, -0.5, 0.125], ..).unwrap();
        }
    });
    let mut req = request(&p);
    req.time_indices = vec![0];
    req.rows = 0..2;
    req.cols = 0..2;
    let s = roms::import(&req).unwrap().remove(0);
    assert_eq!(s.field.water(), &[true, false, true, true]);
    assert_eq!(s.field.u_mps()[2], -0.5);
    assert!(s.packed.is_none());
}

#[test]
fn bad_requests_and_files_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("small.nc");
    small(&p, &[], &[]);
    let check = |req: RomsRequest, needle: &str| {
        let e = roms::import(&req).unwrap_err().to_string();
        assert!(e.contains(needle), "expected {needle:?} in {e}");
        assert!(
            e.contains(req.path.file_name().unwrap().to_str().unwrap()),
            "error should name the file: {e}"
        );
    };
    let mut r = request(&p);
    r.cols = 2..6;
    check(r, "off the grid");
    let mut r = request(&p);
    r.time_indices = vec![5];
    check(r, "time index 5 is off the time axis (0..2)");
    let mut r = request(&p);
    r.v_var = "vo".into();
    check(r, "no variable `vo`; the file has u, v");
    let text = dir.path().join("notes.nc");
    std::fs::write(&text, "this is not netCDF").unwrap();
    check(request(&text), "not a readable netCDF file");
    check(request(&dir.path().join("absent.nc")), "no such file");
}

/// Longitudes of four cell centres of the NorKyst file by PROJ (pyproj 3.7.2,
/// `+proj=stere +lat_0=90 +lon_0=70 +lat_ts=60 +a=6.371e+06 +e=0`, inverse of the file's X
/// and Y): (window row, window col, lon) in the paper's window Y[100:200], X[0:155].
const PROJ_LON_DEG: [(usize, usize, f64); 4] = [
    (0, 0, 3.8269598160880953),
    (0, 154, 4.74225979655123),
    (99, 0, 2.5283188404160275),
    (50, 77, 3.6144058357644986),
];

#[test]
fn polar_stereographic_components_turn_to_east_and_north_by_the_cells_own_angle() {
    let mut req = RomsRequest::paper_default(norkyst_file());
    req.time_indices = vec![0];
    let grid = roms::import(&req).unwrap().remove(0);
    req.components = Components::Frame {
        x_axis_from_east_deg: 0.0,
    };
    let geo = roms::import(&req).unwrap().remove(0);
    assert!(geo.packed.is_none(), "turned components have no exact packed form");
    assert_eq!(geo.field.water(), grid.field.water());
    let cols = grid.field.grid().cols;
    for (row, col, lon) in PROJ_LON_DEG {
        let k = row * cols + col;
        assert!(grid.field.water()[k], "cell ({row}, {col}) is water");
        // data/roms/README: the grid's x axis is θ = 70° − lon anticlockwise from east.
        let (s, c) = (70.0 - lon).to_radians().sin_cos();
        let (u, v) = (grid.field.u_mps()[k], grid.field.v_mps()[k]);
        let (east, north) = (geo.field.u_mps()[k], geo.field.v_mps()[k]);
        assert!((east - (u * c - v * s)).abs() < 1e-12, "east at ({row}, {col})");
        assert!((north - (u * s + v * c)).abs() < 1e-12, "north at ({row}, {col})");
    }
    // Turning keeps every speed.
    for k in 0..grid.field.grid().len() {
        let speed = |f: &driftfleet_ocean::FlowField| f.u_mps()[k].hypot(f.v_mps()[k]);
        assert!((speed(&grid.field) - speed(&geo.field)).abs() < 1e-12);
    }
    // A frame turned to the grid's angle at the window's centre leaves only the
    // convergence of the meridians across the window (lon 2.5–4.7° E): at most 1.3°.
    req.components = Components::Frame {
        x_axis_from_east_deg: 70.0 - PROJ_LON_DEG[3].2,
    };
    let near = roms::import(&req).unwrap().remove(0);
    let mut worst_deg: f64 = 0.0;
    for k in (0..grid.field.grid().len()).filter(|&k| grid.field.water()[k]) {
        let angle = |f: &driftfleet_ocean::FlowField| f.v_mps()[k].atan2(f.u_mps()[k]);
        let (a, b) = (angle(&grid.field), angle(&near.field));
        if grid.field.u_mps()[k].hypot(grid.field.v_mps()[k]) > 0.05 {
            let d = (b - a).to_degrees();
            worst_deg = worst_deg.max(((d + 180.0).rem_euclid(360.0) - 180.0).abs());
        }
    }
    eprintln!("a frame turned to the window centre's grid angle leaves turns of up to {worst_deg:.2}°");
    assert!(
        worst_deg > 0.5 && worst_deg < 1.3,
        "turn across the window {worst_deg}°"
    );
    let e = roms::pack(&req, &[near], "credit").unwrap_err().to_string();
    assert!(e.contains("pack grid components"), "{e}");
}

/// A small (Y 2, X 2) field with u = 0.1, v = 0 everywhere, u and v named `standard_name`,
/// and a ROMS `angle` of a, 2a along each row when given.
fn oriented(path: &Path, standard_name: &str, angle_rad: Option<f64>) {
    write_file(path, |f| {
        f.add_dimension("Y", 2).unwrap();
        f.add_dimension("X", 2).unwrap();
        for (name, value) in [("u", 0.1f64), ("v", 0.0)] {
            let mut var = f.add_variable::<f64>(name, &["Y", "X"]).unwrap();
            var.put_attribute("standard_name", standard_name).unwrap();
            var.put_values(&[value; 4], ..).unwrap();
        }
        if let Some(a) = angle_rad {
            let mut var = f.add_variable::<f64>("angle", &["Y", "X"]).unwrap();
            var.put_attribute("units", "radians").unwrap();
            var.put_values(&[a, 2.0 * a, a, 2.0 * a], ..).unwrap();
        }
    });
}

fn frame_request(path: &Path, x_axis_from_east_deg: f64) -> RomsRequest {
    let mut req = request(path);
    req.time_indices = vec![0];
    req.rows = 0..2;
    req.cols = 0..2;
    req.components = Components::Frame { x_axis_from_east_deg };
    req
}

#[test]
fn a_roms_angle_variable_or_an_eastward_name_orients_the_components() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("angle.nc");
    oriented(&p, "x_sea_water_velocity", Some(30f64.to_radians()));
    let s = roms::import(&frame_request(&p, 0.0)).unwrap().remove(0);
    let (u, v) = (s.field.u_mps(), s.field.v_mps());
    assert!((u[0] - 0.1 * 30f64.to_radians().cos()).abs() < 1e-15);
    assert!((v[0] - 0.1 * 30f64.to_radians().sin()).abs() < 1e-15);
    assert!((v[1] - 0.1 * 60f64.to_radians().sin()).abs() < 1e-15);
    // A frame turned as far as the grid leaves the first cell's components as they are.
    let same = roms::import(&frame_request(&p, 30.0)).unwrap().remove(0);
    assert!((same.field.u_mps()[0] - 0.1).abs() < 1e-15 && same.field.v_mps()[0].abs() < 1e-15);

    let p = dir.path().join("east.nc");
    oriented(&p, "eastward_sea_water_velocity", None);
    let s = roms::import(&frame_request(&p, 90.0)).unwrap().remove(0);
    // East is −y in a frame whose x axis points north.
    assert!(s.field.u_mps()[0].abs() < 1e-15 && (s.field.v_mps()[0] + 0.1).abs() < 1e-15);

    let p = dir.path().join("unknown.nc");
    oriented(&p, "x_sea_water_velocity", None);
    let e = roms::import(&frame_request(&p, 0.0)).unwrap_err().to_string();
    assert!(
        e.contains("cannot tell which way `u` points") && e.contains("unknown.nc"),
        "{e}"
    );
    // Without a frame the grid's components are used as stored.
    let mut r = frame_request(&p, 0.0);
    r.components = Components::Grid;
    assert_eq!(roms::import(&r).unwrap()[0].field.u_mps()[0], 0.1);
}
