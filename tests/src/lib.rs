//! Shared helpers of the system tests: where the reference data lives, and how to compare
//! a trajectory file with OpenDrift's.

use std::collections::BTreeMap;
use std::path::PathBuf;

use driftfleet_formats::trajectory_csv::TrajectoryRow;

/// `tests/data/opendrift/NAME` (OpenDrift 1.14.12 reference files, copied from shared/).
pub fn opendrift_file(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data/opendrift")
        .join(name)
}

/// The largest distance (m) between corresponding rows of two trajectory sets, after
/// checking that every particle has the same rows (times, inside flags) in both.
pub fn max_trajectory_difference_m(ours: &[TrajectoryRow], reference: &[TrajectoryRow]) -> Result<f64, String> {
    let group = |rows: &[TrajectoryRow]| {
        let mut m: BTreeMap<u64, Vec<TrajectoryRow>> = BTreeMap::new();
        for r in rows {
            m.entry(r.id).or_default().push(*r);
        }
        m
    };
    let (a, b) = (group(ours), group(reference));
    if a.keys().collect::<Vec<_>>() != b.keys().collect::<Vec<_>>() {
        return Err(format!(
            "ids differ: {:?} vs {:?}",
            a.keys().collect::<Vec<_>>(),
            b.keys().collect::<Vec<_>>()
        ));
    }
    let mut worst = 0.0f64;
    for (id, ra) in &a {
        let rb = &b[id];
        if ra.len() != rb.len() {
            return Err(format!(
                "particle {id}: {} rows here, {} in the reference",
                ra.len(),
                rb.len()
            ));
        }
        for (x, y) in ra.iter().zip(rb) {
            if (x.point.t_s - y.point.t_s).abs() > 1e-6 || x.point.inside != y.point.inside {
                return Err(format!(
                    "particle {id}: row at t={} ({}) vs t={} ({})",
                    x.point.t_s, x.point.inside, y.point.t_s, y.point.inside
                ));
            }
            worst = worst.max(x.point.p.distance_m(y.point.p));
        }
    }
    Ok(worst)
}
