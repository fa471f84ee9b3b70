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
use crate::settings::{STRATEGIES, SettingsArgs, mission_config};
use crate::{ensure_parent, load_scenario_field};

#[derive(Args)]
pub struct MissionArgs {
    #[command(flatten)]
    settings: SettingsArgs,
    /// Output directory for metrics.csv, summary.json and figures [outputs.dir].
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(a: MissionArgs) -> anyhow::Result<()> {
    let scenario = a.settings.scenario()?;
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(&scenario.outputs.dir));
    let truth = Arc::new(load_scenario_field(&scenario)?);
    let names: Vec<String> = if a.settings.strategy.as_deref() == Some("all") {
        STRATEGIES.iter().map(|s| s.to_string()).collect()
    } else {
        vec![scenario.strategy.name.clone()]
    };
    let mut series = Vec::new();
    for name in &names {
        let mut one = scenario.clone();
        one.strategy.name = name.clone();
        let cfg = mission_config(&one, &truth)?;
        let dir = if names.len() > 1 { out.join(name) } else { out.clone() };
        let result = run_one(&truth, &cfg, &dir, &scenario.field_name())?;
        series.push((
            name.to_string(),
            result
                .updates
                .iter()
                .map(|u| (u.t_s / 60.0, u.rmse.vector_mps))
                .collect::<Vec<_>>(),
        ));
    }
    let rmse = out.join("rmse.png");
    ensure_parent(&rmse)?;
    driftfleet_figures::rmse_png(
        &rmse,
        &format!(
            "{} — RMSE against time (F_n = {}, B_n = {}, seed {})",
            scenario.field_name(),
            scenario.strategy.f_n,
            scenario.strategy.b_n,
            scenario.seed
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

fn run_one(truth: &Arc<FlowField>, cfg: &MissionConfig, dir: &Path, field: &str) -> anyhow::Result<MissionResult> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let pb = progress_bar(cfg);
    let clock = Instant::now();
    let stopwatch: driftfleet_mission::Stopwatch = Box::new(move || clock.elapsed().as_secs_f64());
    let mut progress = |t: f64| pb.set_position(((t / 60.0).round() as u64).min(pb.length().unwrap_or(0)));
    let result = run_mission_with(truth.clone(), cfg, stopwatch, &mut progress).map_err(by_flag)?;
    let wall = clock.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let line = crate::results::write_results(dir, truth, cfg, field, &result, wall, "in-memory")?;
    println!("{line}");
    Ok(result)
}
