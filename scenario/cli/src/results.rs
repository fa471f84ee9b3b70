//! What a finished mission writes, whichever driver ran it: metrics.csv, samples.csv,
//! links.csv, drifters.csv, summary.json and the figures.

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use driftfleet_estimate::Mode;
use driftfleet_mission::{MissionConfig, MissionResult, SampleSource, error_map_mps, predicted_track};
use driftfleet_ocean::{FlowField, Point};

use crate::ensure_parent;

/// Which files a run writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Figures {
    /// Every file and figure (a single run).
    All,
    /// The tables and summary only (a study's runs; `report` draws the study's figures).
    None,
}

/// Writes every result file of `result` into `dir`; returns the one-line summary.
pub fn write_results(
    dir: &Path,
    truth: &FlowField,
    cfg: &MissionConfig,
    field: &str,
    result: &MissionResult,
    wall: f64,
    driver: &str,
) -> anyhow::Result<String> {
    write_run(dir, truth, cfg, field, result, wall, driver, Figures::All)
}

/// [`write_results`], choosing whether to draw the figures.
#[allow(clippy::too_many_arguments)]
pub fn write_run(
    dir: &Path,
    truth: &FlowField,
    cfg: &MissionConfig,
    field: &str,
    result: &MissionResult,
    wall: f64,
    driver: &str,
    figures: Figures,
) -> anyhow::Result<String> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    write_metrics(&dir.join("metrics.csv"), result)?;
    write_samples(&dir.join("samples.csv"), result)?;
    write_links(&dir.join("links.csv"), result)?;
    write_drifters(&dir.join("drifters.csv"), result)?;
    let last = result.updates.last().context("a mission has at least one update")?;
    // Only times the mission reached have an RMSE (null in the summary otherwise).
    let at = |minutes: f64| result.rmse_at(minutes * 60.0);
    let (true_lo, true_hi) = truth.speed_range_mps();
    let estimate = result.final_posterior.mean_field();
    let (est_lo, est_hi) = estimate.speed_range_mps();
    let outages: Vec<serde_json::Value> = result
        .outages
        .iter()
        .map(|o| {
            serde_json::json!({"agent": o.agent, "lost_s": o.lost_s, "back_s": o.back_s, "gone_s": o.gone_s(result.end_s)})
        })
        .collect();
    let summary = serde_json::json!({
        "field": field,
        "driver": driver,
        "strategy": cfg.strategy.name(),
        "planner": cfg.planner.name(),
        "gamma": cfg.vi.gamma,
        "seed": cfg.seed,
        "f_n": cfg.f_n,
        "b_n": cfg.b_n,
        "drifters_carried": cfg.drifters,
        "gp": {
            "mode": match cfg.gp.mode { Mode::Exact => "exact".to_string(), Mode::Spectral(r) => format!("spectral: omega_l {}, pad {} l", r.omega_l, r.pad_l) },
            "kernel": cfg.gp.kernel.family.name(),
            "kernel_variance_m2ps2": cfg.gp.kernel.variance,
            "length_scale_m": cfg.gp.kernel.length_scale_m,
            "prior_mean": cfg.gp.prior_mean.name(),
            "noise_floor_mps": cfg.noise.floor_mps,
            "assumed_asv_noise_mps": cfg.noise.asv_sd_mps,
            "assumed_diffusivity_m2ps": cfg.noise.diffusivity_m2ps,
            "assumed_gps_noise_m": cfg.noise.gps_sd_m,
            "sample_window_s": cfg.sample_window_s,
            "path_min_l": cfg.gp.path_min_l,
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
        "drifter_prediction_error_m": prediction_errors(result, &estimate, cfg),
        "true_speed_range_mps": [true_lo, true_hi],
        "estimated_speed_range_mps": [est_lo, est_hi],
        "samples": last.samples,
        "gp_rows": last.rows,
        "drifters_deployed": last.drifters_deployed,
        "asv_distance_m": last.asv_distance_m,
        "wall_time_s": wall,
        "comms": {
            "link": cfg.comms.link,
            "planner_site": cfg.comms.planner_site,
            "store_and_forward": cfg.comms.store_and_forward,
            "drifter_samples_made": result.drifter_comms.iter().map(|c| c.made).sum::<u64>(),
            "drifter_samples_received": result.drifter_comms.iter().map(|c| c.received).sum::<u64>(),
            "drifter_samples_unsent": result.drifter_comms.iter().map(|c| c.unsent).sum::<u64>(),
            "radio_sent": result.links.iter().map(|l| l.counters.sent).sum::<u64>(),
            "radio_dropped": result.links.iter().map(|l| l.counters.dropped()).sum::<u64>(),
            "lost_agents": result.lost,
            // Each time an agent's process was gone, and for how long (until the end when
            // it never came back).
            "outages": outages,
        },
    });
    std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("writing {}", dir.join("summary.json").display()))?;
    let at_30 = match at(30.0) {
        Some(r) => format!("RMSE {r:.3} m/s at 30 min, "),
        None => "no RMSE at 30 min (the mission ended before), ".to_string(),
    };
    let line = format!(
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
    if figures == Figures::None {
        return Ok(line);
    }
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
    Ok(line)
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

fn create(path: &Path) -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
    Ok(std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    ))
}

/// Every delivered sample, in the samples-CSV layout `assimilate` reads, with when and
/// from whom it came.
fn write_samples(path: &Path, r: &MissionResult) -> anyhow::Result<()> {
    let mut w = create(path)?;
    writeln!(w, "t_s,source,x_m,y_m,u_mps,v_mps,noise_var,dt_s")?;
    for d in &r.delivered {
        let source = match d.source {
            SampleSource::Asv => "asv".to_string(),
            SampleSource::Drifter(n) => format!("drifter{n}"),
        };
        let s = d.sample;
        writeln!(
            w,
            "{:.3},{source},{},{},{},{},{:e},{}",
            d.t_s, s.p.x_m, s.p.y_m, s.u_mps, s.v_mps, s.noise_var, s.dt_s
        )?;
    }
    w.flush()?;
    Ok(())
}

fn write_metrics(path: &Path, r: &MissionResult) -> anyhow::Result<()> {
    ensure_parent(path)?;
    let mut w = create(path)?;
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

/// Every radio link's counters: sent, delivered, dropped by cause, delays.
fn write_links(path: &Path, r: &MissionResult) -> anyhow::Result<()> {
    let mut w = create(path)?;
    let bins: Vec<String> = driftfleet_mission::link::DELAY_BINS_S
        .iter()
        .map(|b| format!("delay_le_{b}s"))
        .chain(
            driftfleet_mission::link::DELAY_BINS_S
                .last()
                .map(|b| format!("delay_gt_{b}s")),
        )
        .collect();
    writeln!(
        w,
        "from,to,sent,delivered,dropped_loss,dropped_burst,dropped_range,{},longest_silence_s",
        bins.join(",")
    )?;
    for l in &r.links {
        let c = &l.counters;
        let h: Vec<String> = c.delay_histogram.iter().map(|n| n.to_string()).collect();
        writeln!(
            w,
            "{},{},{},{},{},{},{},{},{:.3}",
            l.from,
            l.to,
            c.sent,
            c.delivered,
            c.dropped_loss,
            c.dropped_burst,
            c.dropped_range,
            h.join(","),
            c.longest_silence_ms as f64 / 1000.0
        )?;
    }
    w.flush()?;
    Ok(())
}

/// What became of each drifter's samples.
fn write_drifters(path: &Path, r: &MissionResult) -> anyhow::Result<()> {
    let mut w = create(path)?;
    writeln!(
        w,
        "drifter,released_s,made,received,unsent,overflowed,lost,fixes_rejected"
    )?;
    for c in &r.drifter_comms {
        let released = r
            .drifters
            .iter()
            .find(|d| d.drifter == c.drifter)
            .map_or(String::new(), |d| format!("{:.1}", d.released_s));
        // A real drifter's refused fixes by class: "future:2;malformed:1".
        let rejected: Vec<String> = c.rejected.iter().map(|(k, n)| format!("{k}:{n}")).collect();
        writeln!(
            w,
            "{},{released},{},{},{},{},{},{}",
            c.drifter,
            c.made,
            c.received,
            c.unsent,
            c.overflowed,
            c.lost,
            rejected.join(";")
        )?;
    }
    w.flush()?;
    Ok(())
}
