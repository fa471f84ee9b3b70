//! One mission from a scenario, in memory, and the tables of its run folder. The CLI's
//! `mission` (and every driver's results) and the Python package go through here, so a
//! run's `metrics.csv` and a Python `run_mission(...).metrics` are the same rows by
//! construction, not by two copies kept in step.
//!
//! This crate owns: naming a field (a catalog spec or a field CSV), a scenario's
//! [`MissionConfig`] bounded against its field, running the agents in memory, and turning
//! a [`MissionResult`] into the rows of [`driftfleet_formats::run`]. It writes no file and
//! draws no figure; the CLI does, the Python package hands the rows to pandas.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use driftfleet_estimate::{GpError, Mode, SampleError};
use driftfleet_formats::{FormatError, run};
use driftfleet_mission::{MissionConfig, MissionError, MissionResult, Planning, SampleSource, predicted_track};
use driftfleet_ocean::{FlowField, OceanError, Point};
use driftfleet_scenario::{Scenario, ScenarioError};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SessionError {
    #[error(transparent)]
    Format(#[from] FormatError),
    #[error(transparent)]
    Ocean(#[from] OceanError),
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Mission(#[from] MissionError),
    /// A field named by a file this build cannot read.
    #[error("{spec}: {why}")]
    Field { spec: String, why: String },
    #[error("the mission ended without an update")]
    NoUpdate,
    #[error("summary: {0}")]
    Json(#[from] serde_json::Error),
}

/// A field named by the user: a `.csv` field file or a catalog spec (`norkyst:3`,
/// `synthetic:…`; `field list` prints them).
pub fn load_field(spec: &str) -> Result<FlowField, SessionError> {
    let lower = spec.to_ascii_lowercase();
    if lower.ends_with(".csv") {
        return Ok(driftfleet_formats::field_csv::read(Path::new(spec))?);
    }
    if lower.ends_with(".nc") {
        return Err(SessionError::Field {
            spec: spec.to_string(),
            why: format!(
                "netCDF files are read with `driftfleet field import {spec} --out field.csv` (choose time, window and cell size there), then use the CSV"
            ),
        });
    }
    Ok(driftfleet_ocean::catalog::build(spec)?)
}

/// The mission `scenario` describes on `truth`, bounded against its grid.
pub fn mission_config(scenario: &Scenario, truth: &FlowField) -> Result<MissionConfig, SessionError> {
    let cfg = scenario.mission_config(truth.grid().cell_size_m)?;
    cfg.validate(truth.grid())?;
    Ok(cfg)
}

/// A mission run in memory, with its wall time.
pub struct Finished {
    pub result: MissionResult,
    pub wall_s: f64,
}

/// Runs `cfg` on `truth` with every agent in this thread (the in-memory driver), `feed`
/// given to the agents as if it arrived on the bus (real drifters' recorded fixes);
/// `progress` hears the mission time (s) as it advances.
pub fn run_in_memory(
    truth: &Arc<FlowField>,
    cfg: &MissionConfig,
    feed: Vec<driftfleet_mission::msg::Envelope>,
    progress: &mut dyn FnMut(f64),
) -> Result<Finished, SessionError> {
    let clock = Instant::now();
    let stopwatch: driftfleet_mission::Stopwatch = Box::new(move || clock.elapsed().as_secs_f64());
    let agents = driftfleet_mission::build_agents(truth.clone(), cfg, stopwatch)?;
    let sent = driftfleet_mission::in_memory::run_agents(agents, &[], Vec::new(), feed, progress);
    let result = driftfleet_mission::assemble(truth, cfg, sent)?;
    Ok(Finished {
        result,
        wall_s: clock.elapsed().as_secs_f64(),
    })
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

/// Every table of a run folder, as rows.
#[derive(Debug, Clone)]
pub struct RunTables {
    pub metrics: Vec<run::MetricsRow>,
    pub samples: Vec<run::DeliveredRow>,
    pub links: run::LinksTable,
    pub drifters: Vec<run::DrifterRow>,
    /// Each planner's model over time and the fleet's; only for a fleet of planners.
    pub planners: Option<Vec<run::PlannerRow>>,
    pub summary: run::Summary,
}

/// The tables of `result`: `field` names the truth, `wall_s` and `driver` say how it ran.
pub fn tables(
    truth: &FlowField,
    cfg: &MissionConfig,
    field: &str,
    result: &MissionResult,
    wall_s: f64,
    driver: &str,
    tag: &RunTag,
) -> Result<RunTables, SessionError> {
    Ok(RunTables {
        metrics: metrics_rows(result),
        samples: delivered_rows(result),
        links: links_table(result),
        drifters: drifter_rows(result),
        planners: if result.planners.len() > 1 {
            Some(planner_rows(truth, cfg, result)?)
        } else {
            None
        },
        summary: summary(truth, cfg, field, result, wall_s, driver, tag)?,
    })
}

fn summary(
    truth: &FlowField,
    cfg: &MissionConfig,
    field: &str,
    result: &MissionResult,
    wall_s: f64,
    driver: &str,
    tag: &RunTag,
) -> Result<run::Summary, SessionError> {
    let last = result.updates.last().ok_or(SessionError::NoUpdate)?;
    // Only times the mission reached have an RMSE (null in the summary otherwise).
    let at = |minutes: f64| result.rmse_at(minutes * 60.0);
    let (true_lo, true_hi) = truth.speed_range_mps();
    let estimate = result.final_posterior.mean_field();
    let (est_lo, est_hi) = estimate.speed_range_mps();
    Ok(run::Summary {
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
        wall_time_s: wall_s,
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
            sharing: if cfg.comms.planning == Planning::OnBoard {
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
    })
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
fn planner_rows(
    truth: &FlowField,
    cfg: &MissionConfig,
    r: &MissionResult,
) -> Result<Vec<run::PlannerRow>, SessionError> {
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
    let fleet = driftfleet_mission::fleet_model_scores(truth, cfg, r)?;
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

/// The setting a library error is about: (the library's name for it, value, expected).
pub fn setting_of(e: &(dyn std::error::Error + 'static)) -> Option<(String, String, String)> {
    if let Some(e) = e.downcast_ref::<SessionError>() {
        return match e {
            SessionError::Mission(e) => setting_of(e),
            SessionError::Ocean(e) => setting_of(e),
            _ => None,
        };
    }
    if let Some(e) = e.downcast_ref::<MissionError>() {
        return match e {
            MissionError::Config { name, value, expected } => Some((name.clone(), value.clone(), expected.clone())),
            MissionError::Gp(e) => setting_of(e),
            MissionError::Ocean(e) => setting_of(e),
            MissionError::Noise(SampleError::NoiseModel { name, value, expected }) => {
                Some((name.to_string(), value.to_string(), expected.to_string()))
            }
            _ => None,
        };
    }
    if let Some(GpError::Config { name, value, expected }) = e.downcast_ref::<GpError>() {
        return Some((name.to_string(), value.to_string(), expected.to_string()));
    }
    if let Some(OceanError::Setting { name, value, expected }) = e.downcast_ref::<OceanError>() {
        return Some((name.to_string(), value.clone(), expected.to_string()));
    }
    None
}

/// The scenario key of a setting the library names.
pub fn scenario_key(setting: &str) -> Option<&'static str> {
    Some(match setting {
        "f_n" => "strategy.f_n",
        "b_n" => "strategy.b_n",
        "vi.gamma" => "strategy.gamma",
        "drifters" => "fleet.drifters",
        "fleet.asvs" => "fleet.asvs",
        "asv_time_s" => "fleet.asv_time",
        "drifter_life_s" => "fleet.drifter_life",
        "diffusivity_m2ps" => "fleet.diffusivity_m2ps",
        "asv_noise_mps" => "fleet.asv_noise_mps",
        "gps_noise_m" => "fleet.gps_noise_m",
        "noise.floor_mps" => "estimate.noise_floor_mps",
        "noise.asv_sd_mps" => "estimate.assumed_asv_noise_mps",
        "noise.diffusivity_m2ps" => "estimate.assumed_diffusivity_m2ps",
        "noise.gps_sd_m" => "estimate.assumed_gps_noise_m",
        "sample_window_s" => "estimate.sample_window",
        "omega_l" => "estimate.omega_l",
        "pad_l" => "estimate.pad_l",
        "path_min_l" => "estimate.path_min_l",
        "kernel.variance" => "estimate.kernel_variance",
        "kernel.length_scale_m" => "estimate.length_scale_cells",
        "asv_speed_mps" => "fleet.asv_speed_mps",
        "fix_period_s" => "fleet.fix_period",
        "coverage.seeds" => "strategy.n_f",
        "coverage.radius_m" => "strategy.seed_radius_m",
        _ => return None,
    })
}
