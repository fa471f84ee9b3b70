//! Whole missions, shortened to keep the tests quick: determinism, budgets, every
//! strategy, the sensors' noise, and metrics rows that measure their own instant.

use driftfleet_estimate::{Mode, PriorMean, Sample};
use driftfleet_mission::{MissionConfig, MissionResult, SampleSource, Strategy, run_mission};
use driftfleet_ocean::{DrifterPhysics, FlowField, Point, catalog, embedded};
use driftfleet_plan::proposals::safety_buffer;
use faer::Mat;
use faer::linalg::solvers::Solve;

fn short(strategy: Strategy, seed: u64) -> MissionConfig {
    let mut cfg = MissionConfig::paper(strategy, 5.0);
    cfg.asv_time_s = 30.0 * 60.0;
    cfg.drifter_life_s = 30.0 * 60.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    cfg.seed = seed;
    cfg
}

fn run(cfg: &MissionConfig) -> MissionResult {
    let truth = embedded::norkyst(0).unwrap();
    run_mission(&truth, cfg, Box::new(|| 0.0), &mut |_| {}).unwrap()
}

fn fingerprint(r: &MissionResult) -> Vec<String> {
    r.updates
        .iter()
        .map(|u| {
            format!(
                "{} {} {} {} {} {}",
                u.t_s, u.rmse.vector_mps, u.samples, u.rows, u.drifters_deployed, u.decision
            )
        })
        .chain(r.asv_paths[0].iter().map(|p| format!("{} {}", p.x_m, p.y_m)))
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
    assert!(r.updates.iter().all(|u| u.rmse.vector_mps.is_finite()));
}

#[test]
fn the_asv_only_strategies_carry_no_drifters_and_the_lawnmower_improves() {
    // An hour of lanes: the estimate improves once the lanes spread over the region (the
    // first lane along the bottom edge gives an unrepresentative sample mean).
    let mut cfg = short(Strategy::Lawnmower { lane_spacing_cells: 10 }, 1);
    cfg.asv_time_s = 3600.0;
    let r = run(&cfg);
    assert_eq!(r.drifters.len(), 0);
    let (first, last) = (r.updates.first().unwrap(), r.updates.last().unwrap());
    let at_20_min = r.rmse_at(1200.0).unwrap();
    assert!(
        last.rmse.vector_mps < first.rmse.vector_mps && last.rmse.vector_mps < at_20_min,
        "lawnmower RMSE {} at the start, {at_20_min} at 20 min, {} at the end",
        first.rmse.vector_mps,
        last.rmse.vector_mps
    );
    let r = run(&short(Strategy::Adaptive, 1));
    assert_eq!(r.drifters.len(), 0);
    assert!(r.updates.iter().all(|u| u.decision == "adapt" || u.decision == "none"));
}

/// The GP posterior mean from scratch with a plain dense solve, every sample its own row
/// with its own noise variance and the kernel written out from its formula: nothing shared
/// with the engine.
fn dense_mean(field: &FlowField, samples: &[Sample], cfg: &MissionConfig) -> (Vec<f64>, Vec<f64>) {
    let (s2, l) = (cfg.gp.kernel.variance, cfg.gp.kernel.length_scale_m);
    let k = |a: Point, b: Point| s2 * (-((a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2)) / (2.0 * l * l)).exp();
    let n = samples.len();
    let a = Mat::from_fn(n, n, |r, c| {
        k(samples[r].p, samples[c].p) + if r == c { samples[r].noise_var } else { 0.0 }
    });
    let prior = match cfg.gp.prior_mean {
        PriorMean::Zero => [0.0, 0.0],
        PriorMean::SampleMean => [
            samples.iter().map(|s| s.u_mps).sum::<f64>() / n as f64,
            samples.iter().map(|s| s.v_mps).sum::<f64>() / n as f64,
        ],
    };
    let y = Mat::from_fn(n, 2, |r, c| {
        if c == 0 {
            samples[r].u_mps - prior[0]
        } else {
            samples[r].v_mps - prior[1]
        }
    });
    let alpha = a.partial_piv_lu().solve(&y);
    let g = field.grid();
    let (mut mu, mut mv) = (vec![f64::NAN; g.len()], vec![f64::NAN; g.len()]);
    for c in (0..g.len()).filter(|&c| field.water()[c]) {
        let (i, j) = g.cell(c);
        let p = g.cell_centre(i, j);
        let (mut u, mut v) = (prior[0], prior[1]);
        for (r, s) in samples.iter().enumerate() {
            let w = k(s.p, p);
            u += w * alpha[(r, 0)];
            v += w * alpha[(r, 1)];
        }
        (mu[c], mv[c]) = (u, v);
    }
    (mu, mv)
}

#[test]
fn every_metrics_row_measures_the_posterior_of_its_own_time() {
    // A small region keeps the dense reference cheap; the exact GP makes batching
    // irrelevant, so the row's posterior is a function of the samples delivered by t_s.
    let truth = catalog::build("norkyst:k=4,cols=60,rows=40").unwrap();
    let mut cfg = MissionConfig::paper(Strategy::AdaptiveDrifters, 5.0);
    cfg.gp.mode = Mode::Exact;
    cfg.asv_time_s = 15.0 * 60.0;
    cfg.drifter_life_s = 14.0 * 60.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    cfg.drifters = 2;
    let r = run_mission(&truth, &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
    assert!(r.updates.len() >= 6, "{} updates", r.updates.len());
    assert!(r.drifters.iter().any(|d| d.fixes.len() > 10), "a drifter sampled");
    let water: Vec<usize> = (0..truth.grid().len()).filter(|&k| truth.water()[k]).collect();
    for row in &r.updates {
        let by_then: Vec<Sample> = r
            .delivered
            .iter()
            .filter(|d| d.t_s <= row.t_s)
            .map(|d| d.sample)
            .collect();
        let (mu, mv) = dense_mean(&truth, &by_then, &cfg);
        let se: f64 = water
            .iter()
            .map(|&k| (mu[k] - truth.u_mps()[k]).powi(2) + (mv[k] - truth.v_mps()[k]).powi(2))
            .sum();
        let reference = (se / water.len() as f64).sqrt();
        assert!(
            (row.rmse.vector_mps - reference).abs() < 1e-6,
            "t = {} s: row RMSE {} against {} from the samples delivered by then",
            row.t_s,
            row.rmse.vector_mps,
            reference
        );
        assert_eq!(row.samples, by_then.len(), "samples delivered by t = {}", row.t_s);
    }
    // The deployments counted at a row are those released by its time.
    for row in &r.updates {
        let released = r.drifters.iter().filter(|d| d.released_s <= row.t_s).count();
        assert_eq!(row.drifters_deployed, released, "t = {}", row.t_s);
    }
}

#[test]
fn rmse_at_a_time_exists_only_where_the_mission_reached() {
    let mut cfg = short(Strategy::Adaptive, 1);
    cfg.asv_time_s = 2.0 * 60.0;
    let r = run(&cfg);
    assert!(r.end_s < 30.0 * 60.0);
    assert_eq!(r.rmse_at(30.0 * 60.0), None, "the mission ended at {} s", r.end_s);
    let last = r.updates.last().unwrap();
    assert_eq!(r.rmse_at(r.end_s), Some(last.rmse.vector_mps));
    let first = r.updates.first().unwrap();
    assert_eq!(r.rmse_at(first.t_s - 1.0), None, "nothing before the first update");
}

#[test]
fn random_deployments_go_to_buffered_water_cells() {
    let mut cfg = short(Strategy::RandomDrifters, 3);
    cfg.asv_time_s = 40.0 * 60.0;
    let truth = embedded::norkyst(0).unwrap();
    let r = run(&cfg);
    assert!(
        (2..=cfg.drifters).contains(&r.drifters.len()),
        "{} deployed",
        r.drifters.len()
    );
    let g = truth.grid();
    let buffer = safety_buffer(g, truth.water(), cfg.proposals.margin_cells);
    for d in &r.drifters {
        let (_, p) = d.fixes[0];
        let (i, j) = g.cell_of(p).unwrap();
        assert!(buffer[g.index(i, j)], "released at cell ({i}, {j}), outside the buffer");
        assert_eq!(p, g.cell_centre(i, j), "released at the ASV's cell centre");
        assert!(
            r.updates.iter().any(|u| u.decision == "deploy" && u.t_s < d.released_s),
            "a deploy decision precedes the release at {} s",
            d.released_s
        );
    }
    // Another seed draws other cells.
    let other = run(&MissionConfig { seed: 4, ..cfg.clone() });
    let cells = |r: &MissionResult| r.drifters.iter().map(|d| d.fixes[0].1.x_m).collect::<Vec<_>>();
    assert_ne!(cells(&r), cells(&other));
}

#[test]
fn drifters_at_the_start_are_all_dropped_along_the_start_line() {
    let cfg = short(Strategy::DriftersAtStart, 1);
    let truth = embedded::norkyst(0).unwrap();
    let r = run(&cfg);
    assert_eq!(r.drifters.len(), cfg.drifters);
    let first_update = r.updates[0].t_s;
    let g = truth.grid();
    let line = driftfleet_plan::routes::start_manoeuvre(g, truth.water()).unwrap();
    let mut at = Vec::new();
    for d in &r.drifters {
        assert!(d.released_s <= first_update, "released at {} s", d.released_s);
        let (i, j) = g.cell_of(d.fixes[0].1).unwrap();
        let k = line.iter().position(|&c| c == (i, j)).expect("on the start line");
        at.push(k);
    }
    // Even spacing: the k-th drop after the k-th chunk of len / N cells.
    let every = line.len() / cfg.drifters;
    assert_eq!(at, (1..=cfg.drifters).map(|k| k * every - 1).collect::<Vec<_>>());
    assert_eq!(r.updates[0].drifters_deployed, cfg.drifters);
}

#[test]
fn asv_samples_carry_the_configured_sensor_noise() {
    let truth = embedded::norkyst(0).unwrap();
    let g = *truth.grid();
    let errors = |sd: f64| {
        let mut cfg = short(Strategy::Adaptive, 2);
        cfg.asv_noise_mps = sd;
        let r = run(&cfg);
        r.delivered
            .iter()
            .filter(|d| d.source == SampleSource::Asv(0))
            .flat_map(|d| {
                let (i, j) = g.cell_of(d.sample.p).unwrap();
                let k = g.index(i, j);
                [d.sample.u_mps - truth.u_mps()[k], d.sample.v_mps - truth.v_mps()[k]]
            })
            .collect::<Vec<f64>>()
    };
    assert!(errors(0.0).iter().all(|&e| e == 0.0), "no noise: the true field");
    let e = errors(0.05);
    let n = e.len() as f64;
    let mean = e.iter().sum::<f64>() / n;
    let sd = (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    // n ≈ 370: the sample sd is within 10 % (about 2.7 standard errors) and the mean
    // within 4 standard errors.
    assert!(n > 300.0, "{n} values");
    assert!((sd / 0.05 - 1.0).abs() < 0.1, "sd {sd}");
    assert!(mean.abs() < 4.0 * 0.05 / n.sqrt(), "mean {mean}");
}

#[test]
fn gps_noise_enters_drifter_flow_samples_as_the_fix_difference() {
    // Uniform flow and no diffusion: a drifter's Δp/Δt is exactly the flow, so every
    // deviation comes from GPS noise, with variance 2σ²/Δt² per component.
    let truth = catalog::build("uniform:u=0.2,v=0").unwrap();
    let mut cfg = MissionConfig::paper(Strategy::DriftersAtStart, 5.0);
    // Long enough to drop all five along the start line (the ASV drops none after T).
    cfg.asv_time_s = 15.0 * 60.0;
    cfg.drifter_life_s = 15.0 * 60.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    cfg.physics = DrifterPhysics::NONE;
    let drifter_errors = |sd_m: f64| {
        let mut cfg = cfg.clone();
        cfg.gps_noise_m = sd_m;
        let r = run_mission(&truth, &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
        r.delivered
            .iter()
            .filter(|d| matches!(d.source, SampleSource::Drifter(_)))
            .flat_map(|d| [d.sample.u_mps - 0.2, d.sample.v_mps])
            .collect::<Vec<f64>>()
    };
    assert!(drifter_errors(0.0).iter().all(|e| e.abs() < 1e-12));
    let e = drifter_errors(0.5);
    let n = e.len() as f64;
    assert!(n > 1500.0, "{n} values");
    let var = e.iter().map(|x| x * x).sum::<f64>() / n;
    let expected = 2.0 * 0.5f64.powi(2) / 25.0;
    // Neighbouring samples share a fix, so the effective n is about half: allow 15 %.
    assert!(
        (var / expected - 1.0).abs() < 0.15,
        "variance {var}, expected {expected}"
    );
}

#[test]
fn a_real_drifters_fixes_make_samples_worth_assimilating_with_the_auto_window() {
    // 2.5 m GPS fixes (a real drifter's), assumed as such: a 5 s window's samples carry
    // 2σ²/Δt² = 0.5 (m/s)², twenty times σ²; the auto window's are below σ², and long
    // enough to be observations of the mean along their paths.
    let truth = embedded::norkyst(0).unwrap();
    let mut cfg = short(Strategy::DriftersAtStart, 1);
    cfg.gps_noise_m = 2.5;
    cfg.noise.gps_sd_m = 2.5;
    let median = |cfg: &MissionConfig| {
        let r = run_mission(&truth, cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
        let drifter: Vec<Sample> = r
            .delivered
            .iter()
            .filter(|d| matches!(d.source, SampleSource::Drifter(_)))
            .map(|d| d.sample)
            .collect();
        let mut noise: Vec<f64> = drifter.iter().map(|s| s.noise_var).collect();
        noise.sort_by(f64::total_cmp);
        let paths = drifter
            .iter()
            .filter(|s| s.path_length_m() >= cfg.gp.path_min_m())
            .count();
        (
            noise[noise.len() / 2],
            paths as f64 / drifter.len() as f64,
            drifter.len(),
        )
    };
    assert!(cfg.sample_window_s.is_none(), "auto by default");
    let (auto, paths, n) = median(&cfg);
    println!(
        "auto window: {n} drifter samples, median σn² {auto:.2e}, {:.0} % paths",
        100.0 * paths
    );
    assert!(auto < cfg.gp.kernel.variance, "{auto}");
    assert!(paths > 0.5, "{paths}");
    cfg.sample_window_s = Some(5.0);
    let (five, _, n5) = median(&cfg);
    println!("5 s window: {n5} drifter samples, median σn² {five:.2e}");
    assert!(five > 10.0 * cfg.gp.kernel.variance, "{five}");
}

#[test]
fn impossible_settings_are_named_with_what_was_expected() {
    let truth = embedded::norkyst(0).unwrap();
    let base = MissionConfig::paper(Strategy::AdaptiveDrifters, 5.0);
    let cases: Vec<(MissionConfig, &str)> = vec![
        (
            MissionConfig { f_n: 0, ..base.clone() },
            "`f_n` = 0: expected 1 to 15500",
        ),
        (
            MissionConfig {
                b_n: 100_000_000_000_000,
                ..base.clone()
            },
            "`b_n` = 100000000000000",
        ),
        (
            MissionConfig {
                drifter_life_s: f64::INFINITY,
                ..base.clone()
            },
            "`drifter_life_s` = inf",
        ),
        (
            MissionConfig {
                fix_period_s: f64::INFINITY,
                ..base.clone()
            },
            "`fix_period_s` = inf",
        ),
        (
            MissionConfig {
                drifters: 1_000_000,
                ..base.clone()
            },
            "`drifters` = 1000000: expected 0 to 720",
        ),
        (
            MissionConfig {
                fix_period_s: 1e-3,
                ..base.clone()
            },
            "fixes per drifter",
        ),
    ];
    for (cfg, needle) in cases {
        let e = run_mission(&truth, &cfg, Box::new(|| 0.0), &mut |_| {})
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "expected {needle:?} in {e}");
    }
}

#[test]
fn a_predicted_track_under_the_true_field_stops_where_the_true_body_does() {
    // Uniform flow toward a coast, no slip and no diffusion: a drifter's true body and its
    // prediction under the true field are the same motion, so with one stop rule they end
    // at the same point, the last one afloat before the land.
    let open = catalog::build("uniform:u=0.4,v=0").unwrap();
    let g = *open.grid();
    // A coast four cells east of the start line (the diagonal from the start corner), so
    // that the ASV's way stays open and every drifter, carried east, strands.
    let slope = (g.cols - 1) as f64 / (g.rows - 1) as f64;
    let land: Vec<bool> = (0..g.len())
        .map(|k| (k % g.cols) as f64 > (k / g.cols) as f64 * slope + 4.0)
        .collect();
    let truth = open.with_land(&land).unwrap();
    let mut cfg = MissionConfig::paper(Strategy::DriftersAtStart, 5.0);
    cfg.asv_time_s = 15.0 * 60.0;
    cfg.drifter_life_s = 60.0 * 60.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    cfg.physics = DrifterPhysics::NONE;
    let r = run_mission(&truth, &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
    let full_life = (cfg.drifter_life_s / cfg.fix_period_s) as usize + 1;
    let mut stranded = 0;
    for d in &r.drifters {
        let body: Vec<Point> = d.fixes.iter().map(|f| f.1).collect();
        let predicted = driftfleet_mission::predicted_track(&truth, body[0], cfg.drifter_life_s, cfg.fix_period_s);
        assert_eq!(body, predicted, "drifter {}", d.drifter);
        assert!(
            body.iter().all(|&p| !truth.is_land_at(p)),
            "drifter {} on land",
            d.drifter
        );
        stranded += usize::from(body.len() < full_life);
    }
    assert!(!r.drifters.is_empty());
    assert_eq!(
        stranded,
        r.drifters.len(),
        "every drifter reaches the coast within its life"
    );
}
