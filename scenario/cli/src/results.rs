//! What a finished mission writes, whichever driver ran it: metrics.csv, samples.csv,
//! links.csv, drifters.csv, summary.json and the figures.

use std::path::Path;

use anyhow::Context;
use driftfleet_formats::run;
use driftfleet_mission::{MissionConfig, MissionResult, error_map_mps, predicted_track};
use driftfleet_ocean::{FlowField, Point};
use driftfleet_session::RunTag;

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
    write_run(
        dir,
        truth,
        cfg,
        field,
        result,
        wall,
        driver,
        &RunTag::single(cfg),
        Figures::All,
    )
}

/// [`write_results`] for a study's run: its tag, and whether to draw the figures.
#[allow(clippy::too_many_arguments)]
pub fn write_run(
    dir: &Path,
    truth: &FlowField,
    cfg: &MissionConfig,
    field: &str,
    result: &MissionResult,
    wall: f64,
    driver: &str,
    tag: &RunTag,
    figures: Figures,
) -> anyhow::Result<String> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let t = driftfleet_session::tables(truth, cfg, field, result, wall, driver, tag).context("the run's tables")?;
    run::write_metrics(&dir.join(run::METRICS), &t.metrics)?;
    run::write_samples(&dir.join(run::SAMPLES), &t.samples)?;
    run::write_links(&dir.join(run::LINKS), &t.links)?;
    run::write_drifters(&dir.join(run::DRIFTERS), &t.drifters)?;
    if let Some(planners) = &t.planners {
        run::write_planners(&dir.join(run::PLANNERS), planners)?;
    }
    let summary = t.summary;
    run::write_summary(&dir.join(run::SUMMARY), &summary)?;
    let [true_lo, true_hi] = summary.true_speed_range_mps;
    let [est_lo, est_hi] = summary.estimated_speed_range_mps;
    let at_30 = match summary.rmse_at_30_min_mps {
        Some(r) => format!("RMSE {r:.3} m/s at 30 min, "),
        None => "no RMSE at 30 min (the mission ended before), ".to_string(),
    };
    let line = format!(
        "{}: {} updates, {} samples, {} drifters deployed, {at_30}{:.3} m/s at the end ({:.0} min); estimated speeds {est_lo:.2}–{est_hi:.2} m/s (truth {true_lo:.2}–{true_hi:.2}); {:.1} s wall; wrote {}",
        cfg.strategy.name(),
        summary.updates,
        summary.samples,
        summary.drifters_deployed,
        summary.final_rmse_mps,
        summary.end_s / 60.0,
        wall,
        dir.display()
    );
    if figures == Figures::None {
        return Ok(line);
    }
    // Only the figures draw the final estimate as a field.
    let estimate = result.final_posterior.mean_field();
    let g = *truth.grid();
    use driftfleet_mission::report::{cell, point};
    let cell_pt = |c: (u32, u32)| {
        let (i, j) = cell(c);
        g.cell_centre(i, j)
    };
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
        &result.asv_paths,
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
                    p.trajectory_cells
                        .iter()
                        .map(|&k| {
                            let (i, j) = g.cell(k as usize);
                            g.cell_centre(i, j)
                        })
                        .collect(),
                )
            })
            .collect();
        // The estimate of the time, on the truth's grid and water.
        let estimate = FlowField::new(g, d.estimate_u.clone(), d.estimate_v.clone(), truth.water().to_vec())?;
        let deployed: Vec<Vec<Point>> = d
            .deployed_tracks
            .iter()
            .map(|t| t.iter().copied().map(point).collect())
            .collect();
        driftfleet_figures::decision_png(
            &dir.join(format!("decision_{n:02}.png")),
            &estimate,
            &d.reward,
            cell_pt(d.asv),
            &props,
            &deployed,
            &d.comparison_path.iter().map(|&c| cell_pt(c)).collect::<Vec<_>>(),
            &d.chosen_path.iter().map(|&c| cell_pt(c)).collect::<Vec<_>>(),
            &format!("t = {:.0} min", d.t_s / 60.0),
        )?;
    }
    Ok(line)
}
