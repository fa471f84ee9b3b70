//! `driftfleet mission …`

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use driftfleet_estimate::{Mode, NoiseModel, PriorMean, SquaredExponential};
use driftfleet_mission::{
    MissionConfig, MissionResult, Planner, SampleSource, Strategy, error_map_mps, predicted_track, run_mission,
};
use driftfleet_ocean::{FlowField, Point};
use indicatif::{ProgressBar, ProgressStyle};

use crate::flags::by_flag;
use crate::{ensure_parent, load_field};

const STRATEGIES: [&str; 5] = [
    "lawnmower",
    "adaptive",
    "adaptive-drifters",
    "random-drifters",
    "drifters-at-start",
];

#[derive(Args)]
pub struct MissionArgs {
    /// The ground-truth field: a spec (see `field list`) or a field CSV.
    #[arg(long, default_value = "norkyst:0")]
    field: String,
    /// lawnmower | adaptive | adaptive-drifters | random-drifters | drifters-at-start | all
    #[arg(long, default_value = "adaptive-drifters")]
    strategy: String,
    /// How paths look ahead between assimilations: variance-drop (lower R over the kernel's
    /// disc by the GP's variance drop from each planned sample) or paper (negate R at each
    /// cell entered).
    #[arg(long, default_value = "variance-drop")]
    planner: String,
    /// Value-iteration discount per straight move (γ; default: 0.99 for the variance-drop
    /// planner, the paper's 0.95 for the paper's).
    #[arg(long)]
    gamma: Option<f64>,
    /// ASV cells between assimilation updates (F_n).
    #[arg(long = "fn", default_value_t = 15)]
    f_n: usize,
    /// Decision-path length in steps (B_n).
    #[arg(long = "bn", default_value_t = 90)]
    b_n: usize,
    /// Drifters carried (N_d).
    #[arg(long, default_value_t = 5)]
    drifters: usize,
    /// ASV mission time, e.g. 2h, 30min.
    #[arg(long, default_value = "2h")]
    asv_time: String,
    /// Drifter life, e.g. 4h.
    #[arg(long, default_value = "4h")]
    drifter_life: String,
    /// Horizontal diffusivity of the true drifters (m²/s).
    #[arg(long, default_value_t = 0.01)]
    diffusivity: f64,
    /// Noise of the true ASV current sensor (m/s, sd per component).
    #[arg(long, default_value_t = 0.0)]
    asv_noise: f64,
    /// Noise of the true drifters' GPS fixes (m, sd per axis).
    #[arg(long, default_value_t = 0.0)]
    gps_noise: f64,
    /// The diffusivity the planner assumes for drifter samples' noise (m²/s; default: the
    /// true --diffusivity).
    #[arg(long)]
    assumed_diffusivity: Option<f64>,
    /// The GPS noise the planner assumes (m; default: the true --gps-noise).
    #[arg(long)]
    assumed_gps_noise: Option<f64>,
    /// The ASV sensor noise the planner assumes (m/s; default: the true --asv-noise).
    #[arg(long)]
    assumed_asv_noise: Option<f64>,
    /// σ_floor, added to every sample's noise (m/s).
    #[arg(long, default_value_t = 0.01)]
    noise_floor: f64,
    /// Drifter flow samples from fixes at least this far apart, e.g. 5s, 30s (default:
    /// one fix period, 5 s).
    #[arg(long, default_value = "5s")]
    sample_window: String,
    /// GP kernel variance σ² ((m/s)²).
    #[arg(long, default_value_t = driftfleet_estimate::SquaredExponential::DEFAULT_VARIANCE)]
    kernel_variance: f64,
    /// GP kernel length scale l in cells.
    #[arg(long, default_value_t = 4.0)]
    length_scale_cells: f64,
    /// GP prior mean: sample-mean (default) or zero.
    #[arg(long, default_value = "sample-mean")]
    prior_mean: String,
    /// Tiled GP: tile side in kernel length scales (default 5).
    #[arg(long, default_value_t = 5.0)]
    tile_l: f64,
    /// Tiled GP: halo around each tile in kernel length scales (default 6; the error of
    /// smaller halos is in docs/assimilation.md).
    #[arg(long, default_value_t = 6.0)]
    halo_l: f64,
    /// Exact GP (one factor over every sample) instead of the tiled default.
    #[arg(long)]
    exact: bool,
    /// The scenario's seed: every random choice derives from it.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output directory for metrics.csv, summary.json and figures.
    #[arg(long, default_value = "runs/mission")]
    out: PathBuf,
}

fn duration(name: &str, text: &str) -> anyhow::Result<f64> {
    Ok(humantime::parse_duration(text)
        .with_context(|| format!("--{name} {text:?}: expected a duration such as 2h or 30min"))?
        .as_secs_f64())
}

pub fn run(a: MissionArgs) -> anyhow::Result<()> {
    let truth = load_field(&a.field)?;
    let names: Vec<&str> = if a.strategy == "all" {
        STRATEGIES.to_vec()
    } else {
        vec![a.strategy.as_str()]
    };
    let mut series = Vec::new();
    for name in &names {
        let strategy = Strategy::parse(name)
            .with_context(|| format!("--strategy {name:?}: expected one of {} or all", STRATEGIES.join(", ")))?;
        let mut cfg = MissionConfig::paper(strategy, truth.grid().cell_size_m);
        cfg.planner = Planner::parse(&a.planner)
            .with_context(|| format!("--planner {:?}: expected variance-drop or paper", a.planner))?;
        cfg.vi.gamma = a.gamma.unwrap_or(cfg.planner.default_gamma());
        cfg.f_n = a.f_n;
        cfg.b_n = a.b_n;
        cfg.drifters = a.drifters;
        cfg.asv_time_s = duration("asv-time", &a.asv_time)?;
        cfg.drifter_life_s = duration("drifter-life", &a.drifter_life)?;
        cfg.proposals.horizon_s = cfg.drifter_life_s;
        cfg.physics.diffusivity_m2ps = a.diffusivity;
        cfg.asv_noise_mps = a.asv_noise;
        cfg.gps_noise_m = a.gps_noise;
        cfg.noise = NoiseModel {
            floor_mps: a.noise_floor,
            asv_sd_mps: a.assumed_asv_noise.unwrap_or(a.asv_noise),
            diffusivity_m2ps: a.assumed_diffusivity.unwrap_or(a.diffusivity),
            gps_sd_m: a.assumed_gps_noise.unwrap_or(a.gps_noise),
        };
        cfg.sample_window_s = duration("sample-window", &a.sample_window)?;
        cfg.seed = a.seed;
        cfg.gp.kernel = SquaredExponential {
            variance: a.kernel_variance,
            length_scale_m: a.length_scale_cells * truth.grid().cell_size_m,
        };
        cfg.gp.mode = if a.exact {
            Mode::Exact
        } else {
            Mode::Tiled {
                tile_l: a.tile_l,
                halo_l: a.halo_l,
            }
        };
        cfg.gp.prior_mean = PriorMean::parse(&a.prior_mean)
            .with_context(|| format!("--prior-mean {:?}: expected sample-mean or zero", a.prior_mean))?;
        let dir = if names.len() > 1 {
            a.out.join(name)
        } else {
            a.out.clone()
        };
        let result = run_one(&truth, &cfg, &dir, &a)?;
        series.push((
            name.to_string(),
            result
                .updates
                .iter()
                .map(|u| (u.t_s / 60.0, u.rmse.vector_mps))
                .collect::<Vec<_>>(),
        ));
    }
    let rmse = a.out.join("rmse.png");
    ensure_parent(&rmse)?;
    driftfleet_figures::rmse_png(
        &rmse,
        &format!(
            "{} — RMSE against time (F_n = {}, B_n = {}, seed {})",
            a.field, a.f_n, a.b_n, a.seed
        ),
        &series,
    )?;
    println!("wrote {}", rmse.display());
    Ok(())
}

fn run_one(truth: &FlowField, cfg: &MissionConfig, dir: &Path, a: &MissionArgs) -> anyhow::Result<MissionResult> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let pb = ProgressBar::new((cfg.asv_time_s / 60.0).round() as u64).with_style(
        ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {pos}/{len} min of ASV time [{elapsed_precise}]")
            .expect("static template"),
    );
    pb.set_message(cfg.strategy.name());
    let clock = Instant::now();
    let stopwatch: driftfleet_mission::Stopwatch = Box::new(move || clock.elapsed().as_secs_f64());
    let mut progress = |t: f64| pb.set_position(((t / 60.0).round() as u64).min(pb.length().unwrap_or(0)));
    let result = run_mission(truth, cfg, stopwatch, &mut progress).map_err(by_flag)?;
    let wall = clock.elapsed().as_secs_f64();
    pb.finish_and_clear();
    write_metrics(&dir.join("metrics.csv"), &result)?;
    write_samples(&dir.join("samples.csv"), &result)?;
    let last = result.updates.last().context("a mission has at least one update")?;
    // Only times the mission reached have an RMSE (null in the summary otherwise).
    let at = |minutes: f64| result.rmse_at(minutes * 60.0);
    let (true_lo, true_hi) = truth.speed_range_mps();
    let estimate = result.final_posterior.mean_field();
    let (est_lo, est_hi) = estimate.speed_range_mps();
    let summary = serde_json::json!({
        "field": a.field,
        "strategy": cfg.strategy.name(),
        "planner": cfg.planner.name(),
        "gamma": cfg.vi.gamma,
        "seed": cfg.seed,
        "f_n": cfg.f_n,
        "b_n": cfg.b_n,
        "drifters_carried": cfg.drifters,
        "gp": {
            "mode": match cfg.gp.mode { Mode::Exact => "exact".to_string(), Mode::Tiled { tile_l, halo_l } => format!("tiled: tiles of {tile_l} l, halos of {halo_l} l") },
            "kernel_variance_m2ps2": cfg.gp.kernel.variance,
            "length_scale_m": cfg.gp.kernel.length_scale_m,
            "prior_mean": cfg.gp.prior_mean.name(),
            "noise_floor_mps": cfg.noise.floor_mps,
            "assumed_asv_noise_mps": cfg.noise.asv_sd_mps,
            "assumed_diffusivity_m2ps": cfg.noise.diffusivity_m2ps,
            "assumed_gps_noise_m": cfg.noise.gps_sd_m,
            "sample_window_s": cfg.sample_window_s,
            "asv_sample_noise_var": cfg.noise.asv_var(),
        },
        "truth": {
            "diffusivity_m2ps": cfg.physics.diffusivity_m2ps,
            "asv_noise_mps": cfg.asv_noise_mps,
            "gps_noise_m": cfg.gps_noise_m,
        },
        "updates": result.updates.len(),
        "end_s": result.end_s,
        "final_rmse_mps": last.rmse.vector_mps,
        "rmse_at_15_min_mps": at(15.0),
        "rmse_at_30_min_mps": at(30.0),
        "rmse_at_60_min_mps": at(60.0),
        "rmse_at_120_min_mps": at(120.0),
        "drifter_prediction_error_m": prediction_errors(&result, &estimate, cfg),
        "true_speed_range_mps": [true_lo, true_hi],
        "estimated_speed_range_mps": [est_lo, est_hi],
        "samples": last.samples,
        "gp_rows": last.rows,
        "drifters_deployed": last.drifters_deployed,
        "asv_distance_m": last.asv_distance_m,
        "wall_time_s": wall,
    });
    std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("writing {}", dir.join("summary.json").display()))?;
    let g = *truth.grid();
    let cell_pt = |c: (usize, usize)| g.cell_centre(c.0, c.1);
    let tracks: Vec<Vec<Point>> = result
        .drifters
        .iter()
        .map(|d| d.fixes.iter().map(|f| f.1).collect())
        .collect();
    driftfleet_figures::final_state_png(
        &dir.join("final.png"),
        truth,
        &estimate,
        &result.final_reward,
        &error_map_mps(truth, &result.final_posterior),
        &result.asv_path,
        &tracks,
        cfg.strategy.name(),
    )?;
    if !result.drifters.is_empty() {
        let tracks: Vec<[Vec<Point>; 3]> = result
            .drifters
            .iter()
            .map(|d| {
                let start = d.fixes.first().map_or(Point::default(), |f| f.1);
                [
                    d.fixes.iter().map(|f| f.1).collect(),
                    d.predicted.clone(),
                    predicted_track(&estimate, start, cfg.drifter_life_s, cfg.fix_period_s),
                ]
            })
            .collect();
        driftfleet_figures::tracks_png(
            &dir.join("tracks.png"),
            truth,
            &tracks,
            &format!(
                "{}: drifters' true tracks (white), predicted at release (red) and under the final estimate (orange)",
                cfg.strategy.name()
            ),
        )?;
    }
    for (n, d) in result.decisions.iter().enumerate() {
        let props: Vec<(Point, f64, Vec<Point>)> = d
            .proposals
            .iter()
            .map(|p| {
                (
                    cell_pt(p.cell),
                    p.score,
                    p.trajectory_cells.iter().map(|&k| cell_pt(g.cell(k))).collect(),
                )
            })
            .collect();
        driftfleet_figures::decision_png(
            &dir.join(format!("decision_{n:02}.png")),
            &d.estimate,
            &d.reward,
            cell_pt(d.asv),
            &props,
            &d.deployed_tracks,
            &d.comparison_path.iter().map(|&c| cell_pt(c)).collect::<Vec<_>>(),
            &d.chosen_path.iter().map(|&c| cell_pt(c)).collect::<Vec<_>>(),
            &format!("t = {:.0} min", d.t_s / 60.0),
        )?;
    }
    let at_30 = match at(30.0) {
        Some(r) => format!("RMSE {r:.3} m/s at 30 min, "),
        None => "no RMSE at 30 min (the mission ended before), ".to_string(),
    };
    println!(
        "{}: {} updates, {} samples, {} drifters deployed, {at_30}{:.3} m/s at the end ({:.0} min); estimated speeds {est_lo:.2}–{est_hi:.2} m/s (truth {true_lo:.2}–{true_hi:.2}); {:.1} s wall; wrote {}",
        cfg.strategy.name(),
        result.updates.len(),
        last.samples,
        last.drifters_deployed,
        last.rmse.vector_mps,
        result.end_s / 60.0,
        wall,
        dir.display()
    );
    Ok(result)
}

/// How far each drifter was from its predicted track 30 min and 1 h after release, as
/// predicted at release and under the final estimate (m; null where a track had ended).
fn prediction_errors(r: &MissionResult, final_estimate: &FlowField, cfg: &MissionConfig) -> serde_json::Value {
    let dt = cfg.fix_period_s;
    let rows: Vec<serde_json::Value> = r
        .drifters
        .iter()
        .map(|d| {
            let start = d.fixes.first().map_or(Point::default(), |f| f.1);
            let later = predicted_track(final_estimate, start, cfg.drifter_life_s, dt);
            serde_json::json!({
                "released_s": d.released_s,
                "at_release_30_min": d.separation_m(&d.predicted, 1800.0, dt),
                "at_release_60_min": d.separation_m(&d.predicted, 3600.0, dt),
                "final_estimate_30_min": d.separation_m(&later, 1800.0, dt),
                "final_estimate_60_min": d.separation_m(&later, 3600.0, dt),
            })
        })
        .collect();
    serde_json::Value::Array(rows)
}

/// Every delivered sample, in the samples-CSV layout `assimilate` reads, with when and
/// from whom it came.
fn write_samples(path: &Path, r: &MissionResult) -> anyhow::Result<()> {
    let mut w =
        std::io::BufWriter::new(std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?);
    writeln!(w, "t_s,source,x_m,y_m,u_mps,v_mps,noise_var")?;
    for d in &r.delivered {
        let source = match d.source {
            SampleSource::Asv => "asv".to_string(),
            SampleSource::Drifter(n) => format!("drifter{n}"),
        };
        let s = d.sample;
        writeln!(
            w,
            "{:.3},{source},{},{},{},{},{:e}",
            d.t_s, s.p.x_m, s.p.y_m, s.u_mps, s.v_mps, s.noise_var
        )?;
    }
    w.flush()?;
    Ok(())
}

fn write_metrics(path: &Path, r: &MissionResult) -> anyhow::Result<()> {
    ensure_parent(path)?;
    let mut w =
        std::io::BufWriter::new(std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?);
    writeln!(
        w,
        "t_s,rmse_mps,rmse_u_mps,rmse_v_mps,rmse_speed_mps,samples,gp_rows,drifters_deployed,drifters_active,asv_distance_m,decision,assimilate_s,reward_s,proposals_s,decision_s"
    )?;
    // A stage that did not run at an update has an empty cell, not a zero.
    let secs = |x: Option<f64>| x.map_or(String::new(), |s| format!("{s:.6}"));
    for u in &r.updates {
        writeln!(
            w,
            "{:.1},{:.6},{:.6},{:.6},{:.6},{},{},{},{},{:.1},{},{:.6},{},{},{}",
            u.t_s,
            u.rmse.vector_mps,
            u.rmse.u_mps,
            u.rmse.v_mps,
            u.rmse.speed_mps,
            u.samples,
            u.rows,
            u.drifters_deployed,
            u.drifters_active,
            u.asv_distance_m,
            u.decision,
            u.wall.assimilate_s,
            secs(u.wall.reward_s),
            secs(u.wall.proposals_s),
            secs(u.wall.decision_s)
        )?;
    }
    w.flush()?;
    Ok(())
}
