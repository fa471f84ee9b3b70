//! Whole missions on the default field 0, shortened to keep the tests quick.

use driftfleet_mission::{MissionConfig, MissionResult, Strategy, run_mission};
use driftfleet_ocean::embedded;

fn short(strategy: Strategy, seed: u64) -> MissionConfig {
    let mut cfg = MissionConfig::paper(strategy, 5.0);
    cfg.asv_time_s = 20.0 * 60.0;
    cfg.drifter_life_s = 30.0 * 60.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    cfg.seed = seed;
    cfg
}

fn run(cfg: &MissionConfig) -> MissionResult {
    let truth = embedded::norkyst(0).unwrap();
    run_mission(&truth, cfg, &|| 0.0, &mut |_| {}).unwrap()
}

fn fingerprint(r: &MissionResult) -> Vec<String> {
    r.updates
        .iter()
        .map(|u| {
            format!(
                "{} {} {} {} {} {}",
                u.t_s, u.rmse_mps, u.samples, u.rows, u.drifters_deployed, u.decision
            )
        })
        .chain(r.asv_path.iter().map(|p| format!("{} {}", p.x_m, p.y_m)))
        .chain(
            r.drifters
                .iter()
                .flat_map(|d| d.fixes.iter().map(|f| format!("{} {} {}", f.0, f.1.x_m, f.1.y_m))),
        )
        .collect()
}

#[test]
fn the_same_seed_gives_the_same_mission_and_another_seed_another() {
    let a = run(&short(Strategy::AdaptiveDrifters, 7));
    let b = run(&short(Strategy::AdaptiveDrifters, 7));
    assert_eq!(fingerprint(&a), fingerprint(&b));
    let c = run(&short(Strategy::AdaptiveDrifters, 8));
    assert_ne!(fingerprint(&a), fingerprint(&c));
}

#[test]
fn the_drifter_strategy_deploys_and_keeps_to_its_budgets() {
    let cfg = short(Strategy::AdaptiveDrifters, 1);
    let r = run(&cfg);
    let last = r.updates.last().unwrap();
    assert!(
        last.drifters_deployed >= 1 && last.drifters_deployed <= cfg.drifters,
        "{}",
        last.drifters_deployed
    );
    // The ASV stops at its time; the run ends when the last drifter stops sampling.
    assert!(last.asv_distance_m <= cfg.asv_time_s * cfg.asv_speed_mps + 1e-6);
    let last_fix = r
        .drifters
        .iter()
        .filter_map(|d| d.fixes.last())
        .map(|f| f.0)
        .fold(0.0, f64::max);
    assert!(
        (r.end_s - last_fix.max(cfg.asv_time_s)).abs() < 1e-6,
        "end {} last fix {last_fix}",
        r.end_s
    );
    for d in &r.drifters {
        assert!(d.fixes.last().unwrap().0 - d.released_s <= cfg.drifter_life_s + 1e-6);
    }
    // Samples only grow; every update has finite metrics.
    assert!(
        r.updates
            .windows(2)
            .all(|w| w[0].samples <= w[1].samples && w[0].t_s <= w[1].t_s)
    );
    assert!(r.updates.iter().all(|u| u.rmse_mps.is_finite()));
}

#[test]
fn the_asv_only_strategies_carry_no_drifters_and_the_lawnmower_improves() {
    let r = run(&short(Strategy::Lawnmower { lane_spacing_cells: 10 }, 1));
    assert_eq!(r.drifters.len(), 0);
    let (first, last) = (r.updates.first().unwrap(), r.updates.last().unwrap());
    assert!(
        last.rmse_mps < first.rmse_mps,
        "lawnmower RMSE {} → {}",
        first.rmse_mps,
        last.rmse_mps
    );
    let r = run(&short(Strategy::Adaptive, 1));
    assert_eq!(r.drifters.len(), 0);
    assert!(r.updates.iter().all(|u| u.decision == "adapt" || u.decision == "none"));
}
