//! `driftfleet mission …`: the in-memory driver, every strategy if asked.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use driftfleet_mission::{MissionConfig, MissionResult, run_mission_with};
use driftfleet_ocean::FlowField;
use indicatif::{ProgressBar, ProgressStyle};

use crate::flags::by_flag;
use crate::settings::{STRATEGIES, SettingsArgs, strategy};
use crate::{ensure_parent, load_field};

#[derive(Args)]
pub struct MissionArgs {
    #[command(flatten)]
    settings: SettingsArgs,
    /// lawnmower | adaptive | adaptive-drifters | random-drifters | drifters-at-start | all
    #[arg(long, default_value = "adaptive-drifters")]
    strategy: String,
    /// Output directory for metrics.csv, summary.json and figures.
    #[arg(long, default_value = "runs/mission")]
    out: PathBuf,
}

pub fn run(a: MissionArgs) -> anyhow::Result<()> {
    let s = &a.settings;
    let truth = Arc::new(load_field(&s.field)?);
    let names: Vec<&str> = if a.strategy == "all" {
        STRATEGIES.to_vec()
    } else {
        vec![a.strategy.as_str()]
    };
    let mut series = Vec::new();
    for name in &names {
        let cfg = s.config(&truth, strategy(name)?)?;
        let dir = if names.len() > 1 {
            a.out.join(name)
        } else {
            a.out.clone()
        };
        let result = run_one(&truth, &cfg, &dir, s)?;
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
            s.field, s.f_n, s.b_n, s.seed
        ),
        &series,
    )?;
    println!("wrote {}", rmse.display());
    Ok(())
}

/// A progress bar over the ASV's time, in minutes of simulated time.
pub fn progress_bar(cfg: &MissionConfig) -> ProgressBar {
    let pb = ProgressBar::new((cfg.asv_time_s / 60.0).round() as u64).with_style(
        ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {pos}/{len} min of ASV time [{elapsed_precise}]")
            .expect("static template"),
    );
    pb.set_message(cfg.strategy.name());
    pb
}

fn run_one(truth: &Arc<FlowField>, cfg: &MissionConfig, dir: &Path, s: &SettingsArgs) -> anyhow::Result<MissionResult> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let pb = progress_bar(cfg);
    let clock = Instant::now();
    let stopwatch: driftfleet_mission::Stopwatch = Box::new(move || clock.elapsed().as_secs_f64());
    let mut progress = |t: f64| pb.set_position(((t / 60.0).round() as u64).min(pb.length().unwrap_or(0)));
    let result = run_mission_with(truth.clone(), cfg, stopwatch, &mut progress).map_err(by_flag)?;
    let wall = clock.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let line = crate::results::write_results(dir, truth, cfg, &s.field, &result, wall, "in-memory")?;
    println!("{line}");
    Ok(result)
}
