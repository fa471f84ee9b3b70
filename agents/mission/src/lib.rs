//! The mission (SPEC §9) as four kinds of agent, deterministic state machines that talk
//! only by messages: the environment (truth, drifter bodies, the radio medium, scoring),
//! the planner (GP, value iteration, proposals, decision), the ASV and one agent per
//! drifter. `agent` is their contract and the part of driving them every driver shares;
//! `in_memory` is the in-memory discrete-event driver, the fast reference; the Zenoh runtime
//! (`driftfleet-runtime`) drives the same agents over the bus and gives the same results.
//!
//! Every random choice comes from the config's seed, each agent and link with its own
//! stream; the only outside input is a stopwatch the driver passes the planner for the
//! stage wall times (this crate reads no clock and does no I/O).

pub mod agent;
pub mod assembly;
pub mod asv;
pub mod drifter;
pub mod env;
pub mod external;
pub mod fleet;
pub mod in_memory;
pub mod link;
pub mod msg;
pub mod planner;
pub mod report;
pub mod strategy;
pub mod streams;

pub use assembly::assemble;
pub use fleet::{MAX_ASVS, Vehicle, VehicleSettings, fleet_model_scores};
pub use in_memory::{build_agents, run_mission, run_mission_with};
pub use link::{CommsConfig, GilbertElliott, LinkConfig, LinkCounters, LinkReport, PlannerSite, Planning, RangeModel};
pub use planner::Stopwatch;
pub use strategy::Strategy;

use driftfleet_estimate::{GpConfig, GpError, NoiseModel, Posterior, Sample, SampleError, SampleWindow};
use driftfleet_ocean::{Advection, DrifterPhysics, FlowField, Point, Scheme, Track};
use driftfleet_plan::ViParams;
use driftfleet_plan::proposals::ProposalParams;
use driftfleet_plan::reward::CoverageParams;
use rand_distr::Normal;
use thiserror::Error;

/// How the planner looks ahead along a path between assimilations (SPEC §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum LookAhead {
    /// The paper's: negate R at each cell the path enters; every move discounted by γ.
    Paper,
    /// Lower R over the kernel's disc by the GP's variance drop from each planned sample
    /// (`driftfleet_plan::visit`), and discount moves by the time they take (a diagonal by
    /// γ^√2).
    VarianceDrop,
    /// The variance drop from the GP's own posterior covariance (`VisitModel::Exact`) on
    /// the legs it drives; the deploy decision's candidate paths keep the stand-in (each
    /// exact visit costs the GP a product with its covariance: docs/planning.md measures
    /// both).
    ExactDrop,
}

impl LookAhead {
    pub const ALL: [LookAhead; 3] = [LookAhead::VarianceDrop, LookAhead::Paper, LookAhead::ExactDrop];

    pub fn name(self) -> &'static str {
        match self {
            LookAhead::Paper => "paper",
            LookAhead::VarianceDrop => "variance-drop",
            LookAhead::ExactDrop => "exact-drop",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == s)
    }

    /// The value-iteration discount it plans with: the paper's γ = 0.95 sees about 20
    /// moves ahead, which is enough while only the cell entered loses its reward; once a
    /// pass empties the whole kernel disc around it, the nearest rewarding water can be
    /// further than that, and γ = 0.99 (about 100 moves, the region's width) keeps it in
    /// view (docs/mission.md measures both).
    pub fn default_gamma(self) -> f64 {
        match self {
            LookAhead::Paper => 0.95,
            LookAhead::VarianceDrop | LookAhead::ExactDrop => 0.99,
        }
    }
}

/// Every parameter of SPEC §2, with the paper's defaults from [`MissionConfig::paper`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MissionConfig {
    pub strategy: Strategy,
    pub planner: LookAhead,
    pub f_n: usize,
    pub b_n: usize,
    /// Drifters each ASV carries, unless its own settings say otherwise.
    pub drifters: usize,
    /// ASVs in the fleet, `AgentId::Asv(0 … asvs − 1)`.
    pub asvs: usize,
    /// Per-vehicle overrides of the fleet's defaults (speed, time, drifters, start), by
    /// index; a vehicle beyond the list takes the defaults ([`MissionConfig::vehicle`]).
    #[serde(default)]
    pub vehicles: Vec<VehicleSettings>,
    pub deploy_time_s: f64,
    pub asv_speed_mps: f64,
    pub asv_time_s: f64,
    pub drifter_life_s: f64,
    pub fix_period_s: f64,
    /// The true drifters' physics (slip, diffusion).
    pub physics: DrifterPhysics,
    /// The true sensors: ASV current-sensor noise (m/s, Gaussian sd) and drifter GPS noise
    /// (m, sd per axis).
    pub asv_noise_mps: f64,
    pub gps_noise_m: f64,
    /// What the planner assumes about the sensors, from which each sample's noise variance
    /// follows; its defaults equal the truth's, and a study may set them apart.
    pub noise: NoiseModel,
    /// Drifter flow samples come from fixes at least this far apart (s); None (the
    /// default): chosen per window from the fixes' accuracy ([`MissionConfig::sample_window`]).
    pub sample_window_s: Option<f64>,
    pub gp: GpConfig,
    pub vi: ViParams,
    pub proposals: ProposalParams,
    pub coverage: CoverageParams,
    /// Assimilation period after the ASV has stopped, while drifters still sample (s).
    pub tail_update_s: f64,
    /// Radio links, where the planner runs, store and forward.
    pub comms: CommsConfig,
    pub seed: u64,
    /// Real drifters: ids whose fixes come from outside (a GPS peer, a recorded track)
    /// through `external::FixGate`, not from a simulated body. An id the strategy also
    /// carries is put in the water on the ASV's order (published for the crew); any other
    /// is in the water from its first fix.
    pub external_drifters: Vec<u32>,
    /// Where the local frame is on the Earth; real drifters need one.
    pub frame: Option<driftfleet_ocean::GeoFrame>,
}

impl MissionConfig {
    /// The drifters' sample window: the fixed one, or the auto rule with paths of at most
    /// one length scale (a sample then observes the flow at the kernel's scale).
    pub fn sample_window(&self) -> SampleWindow {
        match self.sample_window_s {
            Some(w) => SampleWindow::Fixed(w),
            None => SampleWindow::Auto {
                max_path_m: self.gp.kernel.length_scale_m,
            },
        }
    }

    pub fn paper(strategy: Strategy, cell_size_m: f64) -> Self {
        Self {
            strategy,
            planner: LookAhead::VarianceDrop,
            f_n: 15,
            b_n: 90,
            drifters: 5,
            asvs: 1,
            vehicles: Vec::new(),
            deploy_time_s: 10.0,
            asv_speed_mps: 1.0,
            asv_time_s: 2.0 * 3600.0,
            drifter_life_s: 4.0 * 3600.0,
            fix_period_s: 5.0,
            physics: DrifterPhysics::default(),
            asv_noise_mps: 0.0,
            gps_noise_m: 0.0,
            noise: NoiseModel::default(),
            sample_window_s: None,
            gp: GpConfig::new(cell_size_m),
            vi: ViParams {
                gamma: LookAhead::VarianceDrop.default_gamma(),
                ..ViParams::default()
            },
            proposals: ProposalParams::default(),
            coverage: CoverageParams::default(),
            tail_update_s: 600.0,
            comms: CommsConfig::default(),
            seed: 1,
            external_drifters: Vec::new(),
            frame: None,
        }
    }
}

#[derive(Debug, Error)]
pub enum MissionError {
    #[error(transparent)]
    Gp(#[from] GpError),
    #[error(transparent)]
    Ocean(#[from] driftfleet_ocean::OceanError),
    #[error(transparent)]
    Noise(#[from] SampleError),
    #[error("invalid mission setting `{name}` = {value}: expected {expected}")]
    Config {
        name: String,
        value: String,
        expected: String,
    },
    #[error(
        "ASV {asv}'s start cell ({}, {}) is land or boxed in; the ASV cannot move (its start is fleet.asv[{asv}].start_cell)",
        cell.0,
        cell.1
    )]
    Stuck { asv: u32, cell: (usize, usize) },
    #[error("agent `{agent}` stopped the run: {reason}")]
    Agent { agent: String, reason: String },
    #[error("agent `{agent}` cannot take up its saved state: {reason}")]
    Load { agent: String, reason: String },
}

/// Wall time of each stage of one update (s), from the caller's stopwatch; `None` for a
/// stage that did not run at that update (no planning after the ASV has stopped, no
/// proposals without drifters on board), so averages can be taken per call.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct StageTimes {
    pub assimilate_s: f64,
    pub reward_s: Option<f64>,
    pub proposals_s: Option<f64>,
    pub decision_s: Option<f64>,
}

/// RMSE of an estimate against the truth over water cells (m/s).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct Rmse {
    /// Of the vector error |V̂ − V|.
    pub vector_mps: f64,
    pub u_mps: f64,
    pub v_mps: f64,
    /// Of the speed error |V̂| − |V|.
    pub speed_mps: f64,
}

/// One row of `metrics.csv`: the state at one assimilation update, at time `t_s`. The
/// RMSE and sample counts are those of the posterior computed at `t_s` from every
/// sample delivered by then; the drifter counts and the ASV distance are at the same
/// instant; `decision` is what the planner chose at this update (the leg it starts at
/// `t_s`), and `wall` what each stage of the update cost.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct UpdateMetrics {
    pub t_s: f64,
    pub rmse: Rmse,
    pub samples: usize,
    pub rows: usize,
    pub drifters_deployed: usize,
    pub drifters_active: usize,
    pub asv_distance_m: f64,
    #[serde(deserialize_with = "decision_from")]
    #[schemars(with = "String")]
    pub decision: DecisionName,
    pub wall: StageTimes,
}

/// One of [`DECISIONS`]. A name of its own so that serde's derive, which would take a
/// `&'static str` field for one borrowed from the input, reads it through
/// `decision_from` into the list's own strings instead.
pub type DecisionName = &'static str;

/// The names a metrics row's `decision` takes; anything else reads as `none`.
pub const DECISIONS: [&str; 4] = ["lawnmower", "adapt", "deploy", "none"];

/// `name` as one of [`DECISIONS`].
pub fn decision_name(name: &str) -> &'static str {
    DECISIONS.iter().copied().find(|d| *d == name).unwrap_or("none")
}

fn decision_from<'de, D: serde::Deserializer<'de>>(de: D) -> Result<&'static str, D::Error> {
    let name: String = serde::Deserialize::deserialize(de)?;
    Ok(decision_name(&name))
}

/// Who made a sample (the one name for it: the planner reports it so, the results keep it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub enum SampleSource {
    /// The ASV with this index.
    Asv(u32),
    /// The drifter with this id.
    Drifter(u32),
}

/// A sample and the simulated time at which it reached the planner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeliveredSample {
    pub t_s: f64,
    pub source: SampleSource,
    pub sample: Sample,
}

/// A drifter's whole life.
#[derive(Debug, Clone)]
pub struct DrifterRun {
    pub drifter: u32,
    pub released_s: f64,
    /// True positions at every fix: (t_s, position), afloat.
    pub fixes: Vec<(f64, Point)>,
    /// Its track as the planner predicted it at release (pure advection under the estimate
    /// of the time; empty for drifters released before the first assimilation).
    pub predicted: Vec<Point>,
}

/// Everything a mission produced.
#[derive(Debug, Clone)]
pub struct MissionResult {
    pub strategy: &'static str,
    pub updates: Vec<UpdateMetrics>,
    /// Each ASV's true path (cell centres entered), by index.
    pub asv_paths: Vec<Vec<Point>>,
    /// Every sample in the order it reached the planner, with when and from whom.
    pub delivered: Vec<DeliveredSample>,
    pub drifters: Vec<DrifterRun>,
    /// The state at each deploy decision (the decision-state figure), as the planner
    /// reported it.
    pub decisions: Vec<report::DecisionReport>,
    pub final_posterior: Posterior,
    /// The reward map at the end (variance / σ², minus the predicted coverage of drifters
    /// still sampling), as the planner would have seen it.
    pub final_reward: Vec<f64>,
    pub end_s: f64,
    /// Every radio link that carried a message, with what it did to them.
    pub links: Vec<LinkReport>,
    /// What became of each drifter's samples.
    pub drifter_comms: Vec<DrifterComms>,
    /// Agents whose process died during the run (and did not come back).
    pub lost: Vec<String>,
    /// Every time an agent's process was gone: the planner's may end, when it started
    /// again and took the run up.
    pub outages: Vec<Outage>,
    /// Each planner's model: the fleet's one, or one per ASV on board.
    pub planners: Vec<PlannerSummary>,
}

/// One planner's model over the run: its estimates scored against the truth, its final
/// statistics' digest (equal digests: the same samples' statistics, bit for bit), and the
/// other planners' increments it added and the repeats it dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerSummary {
    pub planner: u32,
    pub samples: u64,
    pub statistics_digest: Option<u64>,
    pub increments_added: u64,
    pub increments_repeated: u64,
    /// Of its own increments, those it sent as statistics rather than samples.
    pub increments_as_statistics: u64,
    pub scores: Vec<report::PlannerScore>,
}

/// An agent's process gone during a run, from `lost_s` until `back_s` (None: for good).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct Outage {
    pub agent: String,
    pub lost_s: f64,
    pub back_s: Option<f64>,
}

impl Outage {
    /// How long it was gone, up to `end_s` when it never came back.
    pub fn gone_s(&self, end_s: f64) -> f64 {
        self.back_s.unwrap_or(end_s) - self.lost_s
    }
}

/// Equal bit for bit (so NaN on land equals NaN).
fn bits_eq(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// One drifter's samples: made, received by the planner, never received (lost with the
/// drifter, or still unsent when the run ended), pushed out of its full store; and whether
/// its process was lost.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DrifterComms {
    pub drifter: u32,
    pub made: u64,
    pub received: u64,
    pub unsent: u64,
    pub overflowed: u64,
    pub lost: bool,
    /// A real drifter's fixes refused at the gate (malformed, time, coordinates, accuracy,
    /// scalar, backwards, duplicate, future), by class; empty for a simulated one.
    pub rejected: Vec<(String, u64)>,
}

impl DrifterRun {
    /// Distance (m) between the true drifter `after_s` after release and a predicted track
    /// with a point every `dt_s` from release; None when either has ended by then.
    pub fn separation_m(&self, predicted: &[Point], after_s: f64, dt_s: f64) -> Option<f64> {
        let t = self.released_s + after_s;
        let truth = self.fixes.iter().find(|(ft, _)| (ft - t).abs() < 0.5 * dt_s)?.1;
        let p = predicted.get((after_s / dt_s).round() as usize)?;
        Some(truth.distance_m(*p))
    }
}

impl MissionResult {
    /// The first difference from `other` in anything the seed determines: every metrics
    /// row but its wall times, every delivered sample, drifter fix and prediction, the
    /// decisions, the final posterior and reward, the link counters and the drifters'
    /// tallies. None when the runs are the same bit for bit.
    pub fn first_difference(&self, other: &MissionResult) -> Option<String> {
        let strip = |r: &MissionResult| {
            r.updates
                .iter()
                .map(|u| UpdateMetrics {
                    wall: StageTimes::default(),
                    ..u.clone()
                })
                .collect::<Vec<_>>()
        };
        let (a, b) = (strip(self), strip(other));
        if a.len() != b.len() {
            return Some(format!("{} metrics rows against {}", a.len(), b.len()));
        }
        if let Some((k, (x, y))) = a.iter().zip(&b).enumerate().find(|(_, (x, y))| x != y) {
            return Some(format!("metrics row {k}: {x:?} against {y:?}"));
        }
        let checks: [(&str, bool); 10] = [
            ("delivered samples", self.delivered == other.delivered),
            (
                "drifter runs",
                self.drifters
                    .iter()
                    .map(|d| (&d.fixes, &d.predicted, d.released_s))
                    .eq(other.drifters.iter().map(|d| (&d.fixes, &d.predicted, d.released_s))),
            ),
            (
                "decisions",
                self.decisions.len() == other.decisions.len()
                    && self.decisions.iter().zip(&other.decisions).all(|(x, y)| {
                        (x.t_s, x.asv, &x.chosen_path) == (y.t_s, y.asv, &y.chosen_path)
                            && bits_eq(&x.reward, &y.reward)
                    }),
            ),
            (
                "final posterior",
                bits_eq(&self.final_posterior.mean_u, &other.final_posterior.mean_u)
                    && bits_eq(&self.final_posterior.mean_v, &other.final_posterior.mean_v)
                    && bits_eq(&self.final_posterior.variance, &other.final_posterior.variance),
            ),
            ("final reward", bits_eq(&self.final_reward, &other.final_reward)),
            ("ASV paths", self.asv_paths == other.asv_paths),
            ("end time", self.end_s == other.end_s),
            ("link counters", self.links == other.links),
            ("drifter tallies", self.drifter_comms == other.drifter_comms),
            ("planners' models", self.planners == other.planners),
        ];
        checks
            .iter()
            .find(|(_, same)| !same)
            .map(|(what, _)| format!("the {what} differ"))
    }

    /// The mission time of `final_posterior`: its last update's (the end, without one).
    pub fn final_posterior_s(&self) -> f64 {
        self.updates.last().map_or(self.end_s, |u| u.t_s)
    }

    /// The RMSE of the posterior in force at `t_s`: the last update at or before it. None
    /// when the mission had not made its first update by then or had ended before it.
    pub fn rmse_at(&self, t_s: f64) -> Option<f64> {
        if t_s > self.end_s {
            return None;
        }
        self.updates
            .iter()
            .rev()
            .find(|u| u.t_s <= t_s)
            .map(|u| u.rmse.vector_mps)
    }
}

/// The planner's prediction of a drifter released at `start`: pure advection under
/// `estimate` (RK4 at `dt_s`, a point every step) while it is afloat (the stop rule of
/// [`driftfleet_ocean::advect`], the environment's for true bodies too) and `life_s` lasts.
pub fn predicted_track(estimate: &FlowField, start: Point, life_s: f64, dt_s: f64) -> Vec<Point> {
    match Advection::new(Scheme::Rk4, dt_s, life_s) {
        Ok(cfg) => Track::new(estimate, start, cfg)
            .filter(|p| p.afloat)
            .map(|p| p.p)
            .collect(),
        Err(_) => Vec::new(),
    }
}

/// A zero-mean sensor noise of standard deviation `sd` (None for a perfect sensor).
pub(crate) fn normal(sd: f64) -> Option<Normal<f64>> {
    // Validated finite and non-negative, so `Normal::new` cannot fail.
    (sd > 0.0).then(|| Normal::new(0.0, sd)).and_then(Result::ok)
}

/// The RMSE of `post`'s mean against `truth` over water cells.
pub fn rmse(truth: &FlowField, post: &Posterior) -> Rmse {
    rmse_of(truth, &post.mean_u, &post.mean_v)
}

/// The RMSE of a mean field (row-major components) against `truth` over water cells.
pub fn rmse_of(truth: &FlowField, mean_u: &[f64], mean_v: &[f64]) -> Rmse {
    let (mut su, mut sv, mut ss, mut n) = (0.0, 0.0, 0.0, 0usize);
    for k in 0..truth.grid().len() {
        if !truth.water()[k] {
            continue;
        }
        let (u, v) = (truth.u_mps()[k], truth.v_mps()[k]);
        let (eu, ev) = (mean_u[k] - u, mean_v[k] - v);
        su += eu * eu;
        sv += ev * ev;
        ss += (mean_u[k].hypot(mean_v[k]) - u.hypot(v)).powi(2);
        n += 1;
    }
    let n = n.max(1) as f64;
    Rmse {
        vector_mps: ((su + sv) / n).sqrt(),
        u_mps: (su / n).sqrt(),
        v_mps: (sv / n).sqrt(),
        speed_mps: (ss / n).sqrt(),
    }
}

/// |V̂ − V| at every cell (m/s; NaN on land), the final-state figure's error map.
pub fn error_map_mps(truth: &FlowField, post: &Posterior) -> Vec<f64> {
    (0..truth.grid().len())
        .map(|k| {
            if truth.water()[k] {
                (post.mean_u[k] - truth.u_mps()[k]).hypot(post.mean_v[k] - truth.v_mps()[k])
            } else {
                f64::NAN
            }
        })
        .collect()
}

/// The longest mission time, drifter life and prediction horizon accepted (7 days): beyond
/// it the run would take days of computing and its tracks gigabytes.
pub const MAX_DURATION_S: f64 = 7.0 * 86_400.0;
/// The most fixes one drifter may take in its life (life / fix period).
pub const MAX_FIXES_PER_DRIFTER: f64 = 1_000_000.0;
/// The most drifters a mission may carry.
pub const MAX_DRIFTERS: usize = 10_000;

pub(crate) fn setting(name: impl Into<String>, value: impl ToString, expected: impl Into<String>) -> MissionError {
    MissionError::Config {
        name: name.into(),
        value: value.to_string(),
        expected: expected.into(),
    }
}

impl MissionConfig {
    /// Every ASV of the fleet, by index.
    pub fn asv_ids(&self) -> std::ops::Range<u32> {
        0..self.asvs as u32
    }

    /// Every drifter of the run: those the fleet carries (0 … N − 1, ASV 0's first), then
    /// the real ones not among them, in id order.
    pub fn drifter_ids(&self) -> Vec<u32> {
        let carried = self.carried_drifters();
        let mut ids: Vec<u32> = (0..carried).collect();
        ids.extend(self.external_drifters.iter().copied().filter(|&n| n >= carried));
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    pub fn is_external(&self, drifter: u32) -> bool {
        self.external_drifters.contains(&drifter)
    }

    /// Whether `drifter` is one of the run's ([`MissionConfig::drifter_ids`]), without
    /// listing them.
    pub fn has_drifter(&self, drifter: u32) -> bool {
        drifter < self.carried_drifters() || self.is_external(drifter)
    }

    /// The bound on any path length an ASV is asked to plan (F_n, B_n): the most moves a
    /// vehicle can make in its mission time or the grid's cell count, whichever is larger.
    pub fn max_moves(&self, grid: &driftfleet_ocean::Grid) -> usize {
        let reach_m = self
            .vehicles_on(grid)
            .iter()
            .map(|v| v.time_s * v.speed_mps)
            .fold(self.asv_time_s * self.asv_speed_mps, f64::max);
        let moves = (reach_m / grid.cell_size_m).ceil();
        let moves = if moves.is_finite() { moves as usize } else { 0 };
        moves.max(grid.len())
    }

    /// Checks every setting against its range, the grid and the mission time, naming the
    /// setting (its field name here; the CLI reports its flag) and what was expected.
    pub fn validate(&self, grid: &driftfleet_ocean::Grid) -> Result<(), MissionError> {
        self.gp.validate()?;
        self.validate_fleet(grid)?;
        if !self.external_drifters.is_empty() && self.frame.is_none() {
            return Err(MissionError::Config {
                name: "external_drifters".into(),
                value: format!("{:?}", self.external_drifters),
                expected: "a geographic frame (origin latitude and longitude) for real drifters' fixes".into(),
            });
        }
        let mut ids = self.external_drifters.clone();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            return Err(MissionError::Config {
                name: "external_drifters".into(),
                value: format!("{:?}", self.external_drifters),
                expected: format!("each id once (drifter {} is named twice)", w[0]),
            });
        }
        let finite_in = |name: &'static str, x: f64, lo: f64, hi: f64, what: &str| {
            if x.is_finite() && x >= lo && x <= hi {
                Ok(())
            } else {
                Err(setting(name, x, what))
            }
        };
        finite_in(
            "asv_speed_mps",
            self.asv_speed_mps,
            1e-6,
            f64::MAX,
            "a positive speed in m/s",
        )?;
        finite_in(
            "asv_time_s",
            self.asv_time_s,
            0.0,
            MAX_DURATION_S,
            "a duration from 0 to 7 days",
        )?;
        finite_in(
            "drifter_life_s",
            self.drifter_life_s,
            0.0,
            MAX_DURATION_S,
            "a duration from 0 to 7 days",
        )?;
        finite_in(
            "fix_period_s",
            self.fix_period_s,
            1e-3,
            f64::MAX,
            "a positive period in seconds",
        )?;
        if self.drifter_life_s / self.fix_period_s > MAX_FIXES_PER_DRIFTER {
            return Err(setting(
                "drifter_life_s",
                self.drifter_life_s,
                format!(
                    "at most {MAX_FIXES_PER_DRIFTER} fixes per drifter ({} s at a fix every {} s)",
                    MAX_FIXES_PER_DRIFTER * self.fix_period_s,
                    self.fix_period_s
                ),
            ));
        }
        finite_in(
            "deploy_time_s",
            self.deploy_time_s,
            0.0,
            MAX_DURATION_S,
            "a duration from 0 to 7 days",
        )?;
        finite_in(
            "tail_update_s",
            self.tail_update_s,
            1.0,
            MAX_DURATION_S,
            "a period from 1 s to 7 days",
        )?;
        finite_in(
            "asv_noise_mps",
            self.asv_noise_mps,
            0.0,
            f64::MAX,
            "a standard deviation ≥ 0 in m/s",
        )?;
        finite_in(
            "gps_noise_m",
            self.gps_noise_m,
            0.0,
            f64::MAX,
            "a standard deviation ≥ 0 in m",
        )?;
        let moves = self.max_moves(grid);
        let moves_expected = format!(
            "1 to {moves} (the larger of the grid's {} cells and the moves the ASV can make in {} s at {} m/s on {} m cells)",
            grid.len(),
            self.asv_time_s,
            self.asv_speed_mps,
            grid.cell_size_m
        );
        for (name, n) in [("f_n", self.f_n), ("b_n", self.b_n)] {
            if n == 0 || n > moves {
                return Err(setting(name, n, moves_expected.clone()));
            }
        }
        for v in self.vehicles_on(grid) {
            let deployments = if self.deploy_time_s > 0.0 {
                ((v.time_s / self.deploy_time_s).floor() as usize).min(MAX_DRIFTERS)
            } else {
                MAX_DRIFTERS
            };
            if v.drifters as usize > deployments {
                let own = self
                    .vehicles
                    .get(v.index as usize)
                    .is_some_and(|o| o.drifters.is_some());
                let name = if own {
                    format!("fleet.asv[{}].drifters", v.index)
                } else {
                    "drifters".to_string()
                };
                return Err(setting(
                    name,
                    v.drifters,
                    format!(
                        "0 to {deployments} (one deployment per {} s of the {} s of ASV time, at most {MAX_DRIFTERS})",
                        self.deploy_time_s, v.time_s
                    ),
                ));
            }
        }
        if self.carried_drifters() as usize > MAX_DRIFTERS {
            return Err(setting(
                "drifters",
                self.carried_drifters(),
                format!("at most {} drifters in the whole fleet", MAX_DRIFTERS),
            ));
        }
        finite_in(
            "proposals.noise_sigma",
            self.proposals.noise_sigma,
            0.0,
            f64::MAX,
            "a standard deviation ≥ 0",
        )?;
        finite_in(
            "proposals.horizon_s",
            self.proposals.horizon_s,
            0.0,
            MAX_DURATION_S,
            "a duration from 0 to 7 days",
        )?;
        finite_in(
            "proposals.dt_s",
            self.proposals.dt_s,
            1e-3,
            f64::MAX,
            "a positive period in seconds",
        )?;
        finite_in(
            "proposals.nms_radius_cells",
            self.proposals.nms_radius_cells,
            0.0,
            f64::MAX,
            "a radius ≥ 0 in cells",
        )?;
        finite_in(
            "coverage.radius_m",
            self.coverage.radius_m,
            0.0,
            f64::MAX,
            "a radius ≥ 0 in m",
        )?;
        finite_in(
            "coverage.dt_s",
            self.coverage.dt_s,
            1e-3,
            f64::MAX,
            "a positive period in seconds",
        )?;
        if self.coverage.seeds == 0 || self.coverage.seeds > 1000 {
            return Err(setting(
                "coverage.seeds",
                self.coverage.seeds,
                "1 to 1000 seeds per drifter",
            ));
        }
        for (name, dt) in [
            ("proposals.dt_s", self.proposals.dt_s),
            ("coverage.dt_s", self.coverage.dt_s),
        ] {
            if self.drifter_life_s.max(self.proposals.horizon_s) / dt > MAX_FIXES_PER_DRIFTER {
                return Err(setting(
                    name,
                    dt,
                    format!("at most {MAX_FIXES_PER_DRIFTER} predicted points per track"),
                ));
            }
        }
        if let Some(w) = self.sample_window_s {
            finite_in("sample_window_s", w, 0.0, MAX_DURATION_S, "a window from 0 to 7 days")?;
        }
        self.noise.validate()?;
        finite_in("vi.gamma", self.vi.gamma, 0.0, 0.999_999, "a discount in [0, 1)")?;
        finite_in("vi.tol", self.vi.tol, 1e-15, f64::MAX, "a positive tolerance")?;
        self.physics.validate()?;
        self.comms
            .validate()
            .map_err(|(name, value, expected)| MissionError::Config {
                name: name.into(),
                value,
                expected: expected.into(),
            })?;
        Ok(())
    }
}
