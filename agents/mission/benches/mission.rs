//! Whole-mission cost on NorKyst field 0 (adaptive ASV + 5 drifters, 2 h ASV time, fast
//! GP): the per-update stage times and the whole mission with F_n = 15 and F_n = 1.
//!
//! Run: `cargo bench -p driftfleet-mission --bench mission`

use std::time::Instant;

use driftfleet_mission::{MissionConfig, Strategy, run_mission};
use driftfleet_ocean::embedded;

fn main() {
    let truth = embedded::norkyst(0).expect("embedded");
    println!(
        "mission benchmark: norkyst:0, adaptive-drifters, 5 drifters, B_n = 90, fast GP, {} threads",
        rayon_threads()
    );
    for f_n in [15usize, 1] {
        let mut cfg = MissionConfig::paper(Strategy::AdaptiveDrifters, 5.0);
        cfg.f_n = f_n;
        let clock = Instant::now();
        let stopwatch = || clock.elapsed().as_secs_f64();
        let r = run_mission(&truth, &cfg, &stopwatch, &mut |_| {}).expect("mission");
        let wall = clock.elapsed().as_secs_f64();
        let n = r.updates.len() as f64;
        let sum = |f: &dyn Fn(&driftfleet_mission::UpdateMetrics) -> f64| r.updates.iter().map(f).sum::<f64>();
        let asv_updates: Vec<_> = r.updates.iter().filter(|u| u.decision != "none").collect();
        let per_update = |f: &dyn Fn(&driftfleet_mission::UpdateMetrics) -> f64| {
            asv_updates.iter().map(|u| f(u)).sum::<f64>() / asv_updates.len().max(1) as f64 * 1e3
        };
        println!(
            "F_n = {f_n:>2}: whole mission {wall:.2} s wall, {} updates ({} while the ASV sails), {} samples, final RMSE {:.3} m/s",
            r.updates.len(),
            asv_updates.len(),
            r.updates.last().map_or(0, |u| u.samples),
            r.updates.last().map_or(f64::NAN, |u| u.rmse_mps)
        );
        println!(
            "         per ASV update (mean): assimilate {:.1} ms, reward + VI {:.1} ms, proposals {:.1} ms, decision {:.1} ms; all updates' assimilation {:.2} s of {n} updates",
            per_update(&|u| u.wall.assimilate_s),
            per_update(&|u| u.wall.reward_s),
            per_update(&|u| u.wall.proposals_s),
            per_update(&|u| u.wall.decision_s),
            sum(&|u| u.wall.assimilate_s),
        );
    }
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
