//! CF trajectory netCDF (OpenDrift's output layout) read as a drifter's track.

use std::path::Path;

use driftfleet_formats::trajectory_nc;
use driftfleet_wire::FixTime;

/// Fill of a masked step, as OpenDrift's netCDF4 writes it for float32.
const FILL: f32 = 9.969_21e36;

/// Two elements over five half-hourly outputs, as OpenDrift writes them: element 1 is
/// seeded at the second output and deactivated after the fourth.
fn opendrift_file(path: &Path, with_fill_attribute: bool) {
    let mut f = netcdf::create(path).unwrap();
    f.add_attribute("featureType", "trajectory").unwrap();
    f.add_dimension("trajectory", 2).unwrap();
    f.add_unlimited_dimension("time").unwrap();
    let mut id = f.add_variable::<i32>("trajectory", &["trajectory"]).unwrap();
    id.put_attribute("cf_role", "trajectory_id").unwrap();
    id.put_values(&[1, 2], ..).unwrap();
    let mut t = f.add_variable::<f64>("time", &["time"]).unwrap();
    t.put_attribute("units", "seconds since 2015-11-16 00:00:00").unwrap();
    t.put_values(&[0.0, 1800.0, 3600.0, 5400.0, 7200.0], ..).unwrap();
    for (name, base) in [("lon", 4.5f32), ("lat", 60.5f32)] {
        let mut v = f.add_variable::<f32>(name, &["trajectory", "time"]).unwrap();
        if with_fill_attribute {
            v.set_fill_value(FILL).unwrap();
        }
        let mut data: Vec<f32> = (0..10).map(|k| base + 0.001 * k as f32).collect();
        data[5] = FILL;
        data[9] = FILL;
        v.put_values(&data, ..).unwrap();
    }
}

#[test]
fn a_trajectory_reads_as_fixes_without_its_masked_steps() {
    let dir = tempfile::tempdir().unwrap();
    for with_fill_attribute in [true, false] {
        let p = dir.path().join(format!("opendrift-{with_fill_attribute}.nc"));
        opendrift_file(&p, with_fill_attribute);
        let fixes = trajectory_nc::read(&p, Some(1)).unwrap();
        let times: Vec<f64> = fixes
            .iter()
            .map(|f| match f.time {
                FixTime::UnixS(s) => s,
                FixTime::Rfc3339(_) => panic!("times are read as seconds"),
            })
            .collect();
        // 2015-11-16T00:00Z is 1 447 632 000 s after the epoch.
        assert_eq!(times, [1_447_633_800.0, 1_447_635_600.0, 1_447_637_400.0]);
        assert_eq!(fixes[0].lon, (4.5f32 + 0.001 * 6.0) as f64);
        assert_eq!(fixes[2].lat, (60.5f32 + 0.001 * 8.0) as f64);
        assert!(fixes.iter().all(|f| f.accuracy_m.is_none()));
        assert_eq!(trajectory_nc::read(&p, Some(0)).unwrap().len(), 5);
    }
}

#[test]
fn bad_trajectory_files_and_choices_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("drift.nc");
    opendrift_file(&p, true);
    let check = |path: &Path, k: Option<usize>, needle: &str| {
        let e = trajectory_nc::read(path, k).unwrap_err().to_string();
        assert!(e.contains(needle), "expected {needle:?} in {e}");
        assert!(e.contains(path.file_name().unwrap().to_str().unwrap()), "{e}");
    };
    check(&p, None, "holds 2 trajectories; choose one as FILE#K, K in 0..2");
    check(&p, Some(2), "trajectory 2 is not in the file: it holds 2");
    let q = dir.path().join("hours.nc");
    {
        let mut f = netcdf::create(&q).unwrap();
        f.add_dimension("time", 1).unwrap();
        let mut t = f.add_variable::<f64>("time", &["time"]).unwrap();
        t.put_attribute("units", "fortnights since launch").unwrap();
        t.put_values(&[0.0], ..).unwrap();
        f.add_variable::<f32>("lon", &["time"])
            .unwrap()
            .put_values(&[4.5f32], ..)
            .unwrap();
    }
    check(&q, None, "no variable `lat`");
    {
        let mut f = netcdf::append(&q).unwrap();
        f.add_variable::<f32>("lat", &["time"])
            .unwrap()
            .put_values(&[60.5f32], ..)
            .unwrap();
    }
    check(&q, None, "`time` has units \"fortnights since launch\"");
    check(&dir.path().join("absent.nc"), None, "no such file");
}
