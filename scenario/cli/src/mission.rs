//! `driftfleet mission …`: the in-memory driver, every strategy if asked.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use clap::Args;
use driftfleet_mission::{MissionConfig, MissionResult};
use driftfleet_ocean::FlowField;
use indicatif::{ProgressBar, ProgressStyle};

use crate::flags::by_flag;
use crate::settings::{SettingsArgs, mission_config};
use crate::{ensure_parent, load_scenario_field};

#[derive(Args)]
pub struct MissionArgs {
    #[command(flatten)]
    settings: SettingsArgs,
    /// Output directory for metrics.csv, summary.json and figures [outputs.dir].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Feed a recorded track (CSV t,lat,lon[,accuracy_m], or FILE.nc#K: trajectory K of a CF
    /// trajectory netCDF as OpenDrift writes it) to real drifter ID, its first fix
    /// at mission time START_S (default 0), as its device would get it live; ID joins
    /// fleet.external_drifters. Needs the scenario's [frame]. Repeat for more drifters.
    #[arg(long = "track", value_name = "ID=FILE[@START_S]")]
    tracks: Vec<String>,
    /// Also write the final estimate (the last update's posterior mean and standard
    /// deviation) as CF-1.8 netCDF; with `--strategy all`, one per strategy's folder under
    /// this file name. Needs the `netcdf` build.
    #[arg(long, value_name = "FILE")]
    estimate_nc: Option<PathBuf>,
}

/// A `--track ID=FILE[@START_S]` flag, read.
pub struct TrackFlag {
    pub drifter: u32,
    pub fixes: Vec<driftfleet_wire::ExternalFix>,
    pub start_s: f64,
}

/// A recorded track: a CSV (`t,lat,lon[,accuracy_m]…`), or trajectory K of a CF trajectory
/// netCDF file as OpenDrift writes it, named `FILE.nc#K` (`#K` may be left out when the
/// file holds one trajectory).
pub fn read_track(spec: &Path) -> anyhow::Result<Vec<driftfleet_wire::ExternalFix>> {
    let text = spec.to_string_lossy();
    let (file, trajectory) = match text.rsplit_once('#') {
        Some((f, k)) if f.to_ascii_lowercase().ends_with(".nc") => {
            let k: usize = k.parse().map_err(|_| {
                anyhow::anyhow!("{text}: `#{k}` is not a trajectory index; expected FILE.nc#K, e.g. drift.nc#0")
            })?;
            (Path::new(f), Some(k))
        }
        _ => (spec, None),
    };
    if file.to_string_lossy().to_ascii_lowercase().ends_with(".nc") {
        return read_trajectory_nc(file, trajectory);
    }
    Ok(driftfleet_formats::track_csv::read(file)?)
}

#[cfg(feature = "netcdf")]
fn read_trajectory_nc(file: &Path, trajectory: Option<usize>) -> anyhow::Result<Vec<driftfleet_wire::ExternalFix>> {
    Ok(driftfleet_formats::trajectory_nc::read(file, trajectory)?)
}

#[cfg(not(feature = "netcdf"))]
fn read_trajectory_nc(file: &Path, _trajectory: Option<usize>) -> anyhow::Result<Vec<driftfleet_wire::ExternalFix>> {
    anyhow::bail!(
        "{}: this driftfleet was built without netCDF support; install libnetcdf-dev and rebuild with `cargo build --release --features netcdf`, or write the track as CSV (t,lat,lon)",
        file.display()
    )
}

pub fn read_track_flag(text: &str) -> anyhow::Result<TrackFlag> {
    let bad = || {
        anyhow::anyhow!(
            "--track {text:?}: expected ID=FILE or ID=FILE@START_S, e.g. 7=track.csv@600 or 7=drift.nc#0@600"
        )
    };
    let (id, rest) = text.split_once('=').ok_or_else(bad)?;
    let drifter: u32 = id.trim().parse().map_err(|_| bad())?;
    let (file, start_s) = match rest.rsplit_once('@') {
        Some((f, s)) => (
            f,
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|s| s.is_finite() && *s >= 0.0)
                .ok_or_else(bad)?,
        ),
        None => (rest, 0.0),
    };
    let fixes = read_track(Path::new(file))?;
    Ok(TrackFlag {
        drifter,
        fixes,
        start_s,
    })
}

/// The messages that feed `tracks` to their drifters, after adding them to the config's
/// real drifters.
pub fn track_feeds(
    cfg: &mut MissionConfig,
    tracks: &[TrackFlag],
) -> anyhow::Result<Vec<driftfleet_mission::msg::Envelope>> {
    let mut feed = Vec::new();
    for t in tracks {
        let frame = cfg.frame.ok_or_else(|| {
            anyhow::anyhow!(
                "--track {}: the scenario has no [frame] (origin_lat_deg, origin_lon_deg) to place a track's fixes in",
                t.drifter
            )
        })?;
        if !cfg.external_drifters.contains(&t.drifter) {
            cfg.external_drifters.push(t.drifter);
        }
        feed.extend(driftfleet_mission::external::track_feed(
            t.drifter, &t.fixes, frame, t.start_s,
        ));
    }
    Ok(feed)
}

pub fn run(a: MissionArgs) -> anyhow::Result<()> {
    if let Some(nc) = &a.estimate_nc {
        crate::can_write_estimate_nc(nc)?;
    }
    let scenario = a.settings.scenario()?;
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from(&scenario.outputs.dir));
    let truth = Arc::new(load_scenario_field(&scenario)?);
    let names: Vec<String> = if a.settings.strategy.as_deref() == Some("all") {
        driftfleet_mission::Strategy::names()
            .into_iter()
            .map(String::from)
            .collect()
    } else {
        vec![scenario.strategy.name.clone()]
    };
    let tracks = a
        .tracks
        .iter()
        .map(|t| read_track_flag(t))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut series = Vec::new();
    for name in &names {
        let mut one = scenario.clone();
        one.strategy.name = name.clone();
        let mut cfg = mission_config(&one, &truth)?;
        let feed = track_feeds(&mut cfg, &tracks)?;
        let dir = if names.len() > 1 { out.join(name) } else { out.clone() };
        let result = run_one(&truth, &cfg, feed, &dir, &scenario.field_name())?;
        if let Some(nc) = &a.estimate_nc {
            let path = match (names.len() > 1, nc.file_name()) {
                (true, Some(file)) => dir.join(file),
                _ => nc.clone(),
            };
            crate::write_estimate_nc(
                &path,
                &result.final_posterior,
                result.final_posterior_s(),
                cfg.frame.as_ref(),
            )?;
            println!("wrote {}", path.display());
        }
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

pub fn run_one(
    truth: &Arc<FlowField>,
    cfg: &MissionConfig,
    feed: Vec<driftfleet_mission::msg::Envelope>,
    dir: &Path,
    field: &str,
) -> anyhow::Result<MissionResult> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let pb = progress_bar(cfg);
    let mut progress = |t: f64| pb.set_position(((t / 60.0).round() as u64).min(pb.length().unwrap_or(0)));
    let driftfleet_session::Finished { result, wall_s: wall } =
        driftfleet_session::run_in_memory(truth, cfg, feed, &mut progress).map_err(by_flag)?;
    pb.finish_and_clear();
    let line = crate::results::write_results(dir, truth, cfg, field, &result, wall, "in-memory")?;
    println!("{line}");
    Ok(result)
}
