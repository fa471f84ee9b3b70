//! What a finished mission writes, whichever driver ran it: metrics.csv, samples.csv,
//! links.csv, drifters.csv, summary.json and the figures.

use std::path::Path;

use anyhow::Context;
use driftfleet_estimate::Mode;
use driftfleet_formats::run;
use driftfleet_mission::{MissionConfig, MissionResult, SampleSource, error_map_mps, predicted_track};
use driftfleet_ocean::{FlowField, Point};

/// Which files a run writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Figures {
    /// Every file and figure (a single run).
    All,
    /// The tables and summary only (a study's runs; `report` draws the study's figures).
    None,
}

/// What a run is in a study: its label and its comms sweep point (a single run: its
/// strategy's name, no sweep).
#[derive(Debug, Clone, PartialEq)]
pub struct RunTag {
    pub label: String,
    pub link_sweep: Option<run::LinkPoint>,
}

impl RunTag {
    /// A run on its own.
    pub fn single(cfg: &MissionConfig) -> RunTag {
        RunTag {
            label: cfg.strategy.name().to_string(),
            link_sweep: None,
        }
    }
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
    run::write_metrics(&dir.join(run::METRICS), &metrics_rows(result))?;
    run::write_samples(&dir.join(run::SAMPLES), &delivered_rows(result))?;
    run::write_links(&dir.join(run::LINKS), &links_table(result))?;
    run::write_drifters(&dir.join(run::DRIFTERS), &drifter_rows(result))?;
    if result.planners.len() > 1 {
        run::write_planners(&dir.join(run::PLANNERS), &planner_rows(truth, cfg, result)?)?;
    }
    let last = result.updates.last().context("a mission has at least one update")?;
    // Only times the mission reached have an RMSE (null in the summary otherwise).
    let at = |minutes: f64| result.rmse_at(minutes * 60.0);
    let (true_lo, true_hi) = truth.speed_range_mps();
    let estimate = result.final_posterior.mean_field();
    let (est_lo, est_hi) = estimate.speed_range_mps();
    let summary = run::Summary {
        field: field.to_string(),
        driver: driver.to_string(),
        label: tag.label.clone(),
        link_sweep: tag.link_sweep,
        strategy: cfg.strategy.name().to_string(),
        planner: cfg.planner.name().to_string(),
        gamma: cfg.vi.gamma,
        seed: cfg.seed,
        f_n: cfg.f_n as u64,
        b_n: cfg.b_n as u64,
        drifters_carried: cfg.drifters as u64,
        gp: run::GpSummary {
            mode: match cfg.gp.mode {
                Mode::Exact => "exact".to_string(),
                Mode::Spectral(r) => format!("spectral: omega_l {}, pad {} l", r.omega_l, r.pad_l),
            },
            kernel: cfg.gp.kernel.family.name().to_string(),
            kernel_variance_m2ps2: cfg.gp.kernel.variance,
            length_scale_m: cfg.gp.kernel.length_scale_m,
            prior_mean: cfg.gp.prior_mean.name().to_string(),
            noise_floor_mps: cfg.noise.floor_mps,
            assumed_asv_noise_mps: cfg.noise.asv_sd_mps,
            assumed_diffusivity_m2ps: cfg.noise.diffusivity_m2ps,
            assumed_gps_noise_m: cfg.noise.gps_sd_m,
            sample_window_s: cfg.sample_window_s,
            path_min_l: cfg.gp.path_min_l,
            asv_sample_noise_var: cfg.noise.asv_var(),
        },
        truth: run::TruthSummary {
            diffusivity_m2ps: cfg.physics.diffusivity_m2ps,
            asv_noise_mps: cfg.asv_noise_mps,
            gps_noise_m: cfg.gps_noise_m,
        },
        updates: result.updates.len() as u64,
        end_s: result.end_s,
        final_rmse_mps: last.rmse.vector_mps,
        rmse_at_15_min_mps: at(15.0),
        rmse_at_30_min_mps: at(30.0),
        rmse_at_60_min_mps: at(60.0),
        rmse_at_120_min_mps: at(120.0),
        drifter_prediction_error_m: prediction_errors(result, &estimate, cfg),
        true_speed_range_mps: [true_lo, true_hi],
        estimated_speed_range_mps: [est_lo, est_hi],
        samples: last.samples as u64,
        gp_rows: last.rows as u64,
        drifters_deployed: last.drifters_deployed as u64,
        asv_distance_m: last.asv_distance_m,
        wall_time_s: wall,
        comms: run::CommsSummary {
            link: serde_json::to_value(cfg.comms.link)?,
            planner_site: serde_json::to_value(cfg.comms.planner_site)?,
            store_and_forward: cfg.comms.store_and_forward,
            drifter_samples_made: result.drifter_comms.iter().map(|c| c.made).sum(),
            drifter_samples_received: result.drifter_comms.iter().map(|c| c.received).sum(),
            drifter_samples_unsent: result.drifter_comms.iter().map(|c| c.unsent).sum(),
            radio_sent: result.links.iter().map(|l| l.counters.sent).sum(),
            radio_dropped: result.links.iter().map(|l| l.counters.dropped()).sum(),
            lost_agents: result.lost.clone(),
            outages: result
                .outages
                .iter()
                .map(|o| run::OutageRow {
                    agent: o.agent.clone(),
                    lost_s: o.lost_s,
                    back_s: o.back_s,
                    gone_s: o.gone_s(result.end_s),
                })
                .collect(),
            sharing: if cfg.comms.planning == driftfleet_mission::Planning::OnBoard {
                result
                    .planners
                    .iter()
                    .map(|p| run::SharingRow {
                        planner: p.planner,
                        samples: p.samples,
                        increments_added: p.increments_added,
                        increments_repeated: p.increments_repeated,
                        increments_as_statistics: p.increments_as_statistics,
                        statistics_digest: p.statistics_digest.map(|d| format!("{d:016x}")),
                    })
                    .collect()
            } else {
                Vec::new()
            },
        },
    };
    run::write_summary(&dir.join(run::SUMMARY), &summary)?;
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

/// How far each drifter was from its predicted track 30 min and 1 h after release, as
/// predicted at release and under the final estimate.
fn prediction_errors(r: &MissionResult, final_estimate: &FlowField, cfg: &MissionConfig) -> Vec<run::PredictionError> {
    let dt = cfg.fix_period_s;
    r.drifters
        .iter()
        .map(|d| {
            let start = d.fixes.first().map_or(Point::default(), |f| f.1);
            let later = predicted_track(final_estimate, start, cfg.drifter_life_s, dt);
            run::PredictionError {
                released_s: d.released_s,
                at_release_30_min: d.separation_m(&d.predicted, 1800.0, dt),
                at_release_60_min: d.separation_m(&d.predicted, 3600.0, dt),
                final_estimate_30_min: d.separation_m(&later, 1800.0, dt),
                final_estimate_60_min: d.separation_m(&later, 3600.0, dt),
            }
        })
        .collect()
}

fn metrics_rows(r: &MissionResult) -> Vec<run::MetricsRow> {
    r.updates
        .iter()
        .map(|u| run::MetricsRow {
            t_s: u.t_s,
            rmse_mps: u.rmse.vector_mps,
            rmse_u_mps: u.rmse.u_mps,
            rmse_v_mps: u.rmse.v_mps,
            rmse_speed_mps: u.rmse.speed_mps,
            samples: u.samples as u64,
            gp_rows: u.rows as u64,
            drifters_deployed: u.drifters_deployed as u64,
            drifters_active: u.drifters_active as u64,
            asv_distance_m: u.asv_distance_m,
            decision: u.decision.to_string(),
            assimilate_s: u.wall.assimilate_s,
            reward_s: u.wall.reward_s,
            proposals_s: u.wall.proposals_s,
            decision_s: u.wall.decision_s,
        })
        .collect()
}

/// Each planner's model over time, then the fleet's (every sample, one model).
fn planner_rows(truth: &FlowField, cfg: &MissionConfig, r: &MissionResult) -> anyhow::Result<Vec<run::PlannerRow>> {
    let mut rows: Vec<run::PlannerRow> = r
        .planners
        .iter()
        .flat_map(|p| &p.scores)
        .map(|s| run::PlannerRow {
            t_s: s.t_s,
            model: s.planner.to_string(),
            rmse_mps: s.rmse.vector_mps,
            samples: s.samples,
        })
        .collect();
    let fleet = driftfleet_mission::fleet_model_scores(truth, cfg, r).context("the fleet's model")?;
    rows.extend(fleet.into_iter().map(|(t_s, rmse, samples)| run::PlannerRow {
        t_s,
        model: "fleet".into(),
        rmse_mps: rmse.vector_mps,
        samples,
    }));
    Ok(rows)
}

/// Every delivered sample, with when and from whom it came.
fn delivered_rows(r: &MissionResult) -> Vec<run::DeliveredRow> {
    r.delivered
        .iter()
        .map(|d| run::DeliveredRow {
            t_s: d.t_s,
            source: match d.source {
                SampleSource::Asv(k) => run::SourceName::Asv(k as usize),
                SampleSource::Drifter(n) => run::SourceName::Drifter(n as usize),
            },
            x_m: d.sample.p.x_m,
            y_m: d.sample.p.y_m,
            u_mps: d.sample.u_mps,
            v_mps: d.sample.v_mps,
            noise_var: d.sample.noise_var,
            dt_s: d.sample.dt_s,
        })
        .collect()
}

/// Every radio link's counters: sent, delivered, dropped by cause, delays.
fn links_table(r: &MissionResult) -> run::LinksTable {
    run::LinksTable {
        delay_bins_s: driftfleet_mission::link::DELAY_BINS_S.to_vec(),
        rows: r
            .links
            .iter()
            .map(|l| {
                let c = &l.counters;
                run::LinkRow {
                    from: l.from.to_string(),
                    to: l.to.to_string(),
                    sent: c.sent,
                    delivered: c.delivered,
                    dropped_loss: c.dropped_loss,
                    dropped_burst: c.dropped_burst,
                    dropped_range: c.dropped_range,
                    delay_histogram: c.delay_histogram.to_vec(),
                    longest_silence_s: c.longest_silence_ms as f64 / 1000.0,
                }
            })
            .collect(),
    }
}

/// What became of each drifter's samples.
fn drifter_rows(r: &MissionResult) -> Vec<run::DrifterRow> {
    r.drifter_comms
        .iter()
        .map(|c| run::DrifterRow {
            drifter: c.drifter,
            released_s: r.drifters.iter().find(|d| d.drifter == c.drifter).map(|d| d.released_s),
            made: c.made,
            received: c.received,
            unsent: c.unsent,
            overflowed: c.overflowed,
            lost: c.lost,
            fixes_rejected: c.rejected.clone(),
        })
        .collect()
}
