//! Whole-mission cost on NorKyst field 0 (adaptive ASV + 5 drifters, 2 h ASV time, the
//! default spectral GP): the whole mission with F_n = 15 and F_n = 1, and each stage's mean cost per call
//! (over the updates where that stage ran).
//!
//! Run: `cargo bench -p driftfleet-mission --bench mission`
//! With `-- --against-exact` it also runs the same mission with the exact GP (about a
//! minute) and prints how far the spectral mission's RMSE curve is from the exact one, and
//! how far the spectral GP's curve is on the exact mission's own samples.

use std::time::Instant;

use driftfleet_estimate::{Gp, Mode};
use driftfleet_mission::{MissionConfig, MissionResult, Strategy, UpdateMetrics, rmse, run_mission};
use driftfleet_ocean::embedded;

fn mission(f_n: usize, mode: Option<Mode>) -> (MissionResult, f64) {
    let truth = embedded::norkyst(0).expect("embedded");
    let mut cfg = MissionConfig::paper(Strategy::AdaptiveDrifters, 5.0);
    cfg.f_n = f_n;
    if let Some(mode) = mode {
        cfg.gp.mode = mode;
    }
    let clock = Instant::now();
    let stopwatch: driftfleet_mission::Stopwatch = Box::new(move || clock.elapsed().as_secs_f64());
    let r = run_mission(&truth, &cfg, stopwatch, &mut |_| {}).expect("mission");
    (r, clock.elapsed().as_secs_f64())
}

/// Mean (ms) and count of a stage's time over the updates where it ran.
fn per_call(r: &MissionResult, stage: impl Fn(&UpdateMetrics) -> Option<f64>) -> (f64, usize) {
    let ran: Vec<f64> = r.updates.iter().filter_map(stage).collect();
    (ran.iter().sum::<f64>() / ran.len().max(1) as f64 * 1e3, ran.len())
}

/// The fast curve against the exact one at the fast mission's update times (the exact
/// curve held constant between its own updates, as `rmse_at` reads it): relative
/// differences' median and maximum.
fn curve_difference(fast: &MissionResult, exact: &MissionResult) -> (f64, f64) {
    let mut d: Vec<f64> = fast
        .updates
        .iter()
        .filter_map(|u| {
            let e = exact.rmse_at(u.t_s)?;
            Some((u.rmse.vector_mps - e).abs() / e)
        })
        .collect();
    d.sort_by(f64::total_cmp);
    (d[d.len() / 2], d[d.len() - 1])
}

/// The exact mission's own sample stream fed to the spectral GP batch by batch at the
/// mission's update times: the GP's share of a curve difference, without the planner's
/// (two missions part ways at their first differing decision).
fn replay_difference(exact: &MissionResult) -> (f64, f64) {
    let truth = embedded::norkyst(0).expect("embedded");
    let cfg = MissionConfig::paper(Strategy::AdaptiveDrifters, 5.0);
    let mut gp = Gp::new(*truth.grid(), truth.water().to_vec(), cfg.gp).expect("gp");
    let mut next = 0;
    let mut d: Vec<f64> = exact
        .updates
        .iter()
        .map(|u| {
            let batch: Vec<_> = exact.delivered[next..]
                .iter()
                .take_while(|s| s.t_s <= u.t_s)
                .map(|s| s.sample)
                .collect();
            next += batch.len();
            gp.add(&batch).expect("add");
            let spectral = rmse(&truth, &gp.posterior()).vector_mps;
            (spectral - u.rmse.vector_mps).abs() / u.rmse.vector_mps
        })
        .collect();
    d.sort_by(f64::total_cmp);
    (d[d.len() / 2], d[d.len() - 1])
}

fn main() {
    println!(
        "mission benchmark: norkyst:0, adaptive-drifters, 5 drifters, B_n = 90, spectral GP, {} threads",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    let against_exact = std::env::args().any(|a| a == "--against-exact");
    for f_n in [15usize, 1] {
        let (r, wall) = mission(f_n, None);
        println!(
            "F_n = {f_n:>2}: whole mission {wall:.2} s wall, {} updates, {} samples, final RMSE {:.3} m/s",
            r.updates.len(),
            r.updates.last().map_or(0, |u| u.samples),
            r.updates.last().map_or(f64::NAN, |u| u.rmse.vector_mps)
        );
        let (a, na) = per_call(&r, |u| Some(u.wall.assimilate_s));
        let (v, nv) = per_call(&r, |u| u.wall.reward_s);
        let (p, np) = per_call(&r, |u| u.wall.proposals_s);
        let (d, nd) = per_call(&r, |u| u.wall.decision_s);
        println!(
            "         per call (mean): assimilate {a:.1} ms ({na} calls), reward + VI {v:.1} ms ({nv}), proposals {p:.1} ms ({np}), decision {d:.1} ms ({nd})"
        );
        if against_exact && f_n == 15 {
            let (e, ewall) = mission(f_n, Some(Mode::Exact));
            let (median, max) = curve_difference(&r, &e);
            println!(
                "         exact GP: {ewall:.1} s wall, final RMSE {:.3} m/s; two missions, spectral vs exact RMSE curve: median {:.1} %, max {:.1} % relative difference",
                e.updates.last().map_or(f64::NAN, |u| u.rmse.vector_mps),
                median * 100.0,
                max * 100.0
            );
            let (median, max) = replay_difference(&e);
            println!(
                "         the exact mission's samples replayed into the spectral GP at its update times: median {:.2} %, max {:.2} % relative difference",
                median * 100.0,
                max * 100.0
            );
        }
    }
}
