//! Does the exact variance drop plan better than its stand-in? The adaptive ASV alone (2 h,
//! the default GP) on every embedded field under the paper's planner, the variance-drop
//! stand-in (the default) and the exact drop from the GP's posterior covariance; per
//! planner the mean RMSE at 30 min, 1 h and 2 h over the fields, on how many fields it
//! beat the stand-in at 2 h, and the mean wall time of a mission.
//!
//! Run: `cargo bench -p driftfleet-mission --bench planners [-- --quick]` (`--quick`:
//! fields 0, 6, 12, 18, 24).

use std::time::Instant;

use driftfleet_mission::{LookAhead, MissionConfig, Strategy, run_mission};
use driftfleet_ocean::embedded;

/// One mission: RMSE at 30 min, 1 h and 2 h, and its wall time.
type Row = ([f64; 3], f64);

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let fields: Vec<usize> = if quick {
        vec![0, 6, 12, 18, 24]
    } else {
        (0..25).collect()
    };
    let planners = [LookAhead::Paper, LookAhead::VarianceDrop, LookAhead::ExactDrop];
    println!("planners: the adaptive ASV alone on {} fields", fields.len());
    // [planner][field] = (RMSE at 30 min, 1 h, 2 h), wall
    let mut rows: Vec<Vec<Row>> = vec![Vec::new(); planners.len()];
    for &k in &fields {
        let truth = embedded::norkyst(k).expect("embedded");
        for (pi, &planner) in planners.iter().enumerate() {
            let mut cfg = MissionConfig::paper(Strategy::Adaptive, truth.grid().cell_size_m);
            cfg.planner = planner;
            cfg.vi.gamma = planner.default_gamma();
            let t = Instant::now();
            let r = run_mission(&truth, &cfg, Box::new(|| 0.0), &mut |_| {}).expect("mission");
            let wall = t.elapsed().as_secs_f64();
            let at = |t_s: f64| r.rmse_at(t_s).unwrap_or(f64::NAN);
            let e = [at(1800.0), at(3600.0), at(7200.0)];
            println!(
                "field {k:>2} {:<14} RMSE {:.4} / {:.4} / {:.4} m/s at 30 min / 1 h / 2 h, {wall:.1} s",
                planner.name(),
                e[0],
                e[1],
                e[2]
            );
            rows[pi].push((e, wall));
        }
    }
    let n = fields.len() as f64;
    println!("\nmeans over {} fields", fields.len());
    for (pi, planner) in planners.iter().enumerate() {
        let mean = |f: &dyn Fn(&Row) -> f64| rows[pi].iter().map(f).sum::<f64>() / n;
        let better = rows[pi].iter().zip(&rows[1]).filter(|(a, b)| a.0[2] < b.0[2]).count();
        println!(
            "{:<14} RMSE {:.4} / {:.4} / {:.4} m/s at 30 min / 1 h / 2 h; below the stand-in at 2 h on {better} of {} fields; {:.1} s a mission",
            planner.name(),
            mean(&|r| r.0[0]),
            mean(&|r| r.0[1]),
            mean(&|r| r.0[2]),
            fields.len(),
            mean(&|r| r.1)
        );
    }
}
