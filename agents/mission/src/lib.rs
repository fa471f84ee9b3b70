//! The reference mission (SPEC §9): ground-truth field, true drifter model, sensors, GP,
//! planner and decision in simulated time, sequentially, with no messaging. The actor
//! system must reproduce it. Every random choice comes from the config's seed; the only
//! outside input is a stopwatch the caller passes in for the stage wall times (this crate
//! reads no clock).

use driftfleet_estimate::{
    Fix, Gp, GpConfig, GpError, Mode, NoiseModel, Posterior, Sample, SampleError, flow_samples_from_fixes,
};
use driftfleet_ocean::{Advection, DrifterPhysics, FlowField, Point, Scheme, Track, drifter::particle_seed};
use driftfleet_plan::decision::{Decision, decide};
use driftfleet_plan::proposals::{Proposal, ProposalParams, propose, safety_buffer};
use driftfleet_plan::reward::{CoverageParams, KnownDrifter, reward_map};
use driftfleet_plan::routes::{lawnmower, shortest_path, start_manoeuvre};
use driftfleet_plan::value_iteration::travel_time_s;
use driftfleet_plan::{Cell, ValueIteration, VarianceDrop, ViParams, VisitModel};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use thiserror::Error;

/// Which survey to fly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Strategy {
    /// Boustrophedon lanes `lane_spacing_cells` apart, ASV only.
    Lawnmower { lane_spacing_cells: usize },
    /// Value-iteration paths, ASV only.
    Adaptive,
    /// Value-iteration paths and the deploy decision (the paper's method).
    AdaptiveDrifters,
    /// Adaptive, and at each update with drifters left a drifter goes, with probability ½,
    /// to a random buffered water cell.
    RandomDrifters,
    /// Adaptive, with every drifter dropped at even spacing along the start manoeuvre.
    DriftersAtStart,
}

impl Strategy {
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "lawnmower" => Strategy::Lawnmower { lane_spacing_cells: 10 },
            "adaptive" => Strategy::Adaptive,
            "adaptive-drifters" => Strategy::AdaptiveDrifters,
            "random-drifters" => Strategy::RandomDrifters,
            "drifters-at-start" => Strategy::DriftersAtStart,
            _ => return None,
        })
    }

    pub fn name(&self) -> &'static str {
        match self {
            Strategy::Lawnmower { .. } => "lawnmower",
            Strategy::Adaptive => "adaptive",
            Strategy::AdaptiveDrifters => "adaptive-drifters",
            Strategy::RandomDrifters => "random-drifters",
            Strategy::DriftersAtStart => "drifters-at-start",
        }
    }

    pub fn uses_drifters(&self) -> bool {
        !matches!(self, Strategy::Lawnmower { .. } | Strategy::Adaptive)
    }
}

/// How the planner looks ahead along a path between assimilations (SPEC §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Planner {
    /// The paper's: negate R at each cell the path enters; every move discounted by γ.
    Paper,
    /// Lower R over the kernel's disc by the GP's variance drop from each planned sample
    /// (`driftfleet_plan::visit`), and discount moves by the time they take (a diagonal by
    /// γ^√2).
    VarianceDrop,
}

impl Planner {
    pub const ALL: [Planner; 2] = [Planner::VarianceDrop, Planner::Paper];

    pub fn name(self) -> &'static str {
        match self {
            Planner::Paper => "paper",
            Planner::VarianceDrop => "variance-drop",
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
            Planner::Paper => 0.95,
            Planner::VarianceDrop => 0.99,
        }
    }
}

/// Every parameter of SPEC §2, with the paper's defaults from [`MissionConfig::paper`].
#[derive(Debug, Clone, PartialEq)]
pub struct MissionConfig {
    pub strategy: Strategy,
    pub planner: Planner,
    pub f_n: usize,
    pub b_n: usize,
    pub drifters: usize,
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
    /// Drifter flow samples come from fixes at least this far apart (s; one fix period by
    /// default).
    pub sample_window_s: f64,
    pub gp: GpConfig,
    pub vi: ViParams,
    pub proposals: ProposalParams,
    pub coverage: CoverageParams,
    /// Assimilation period after the ASV has stopped, while drifters still sample (s).
    pub tail_update_s: f64,
    pub seed: u64,
}

impl MissionConfig {
    pub fn paper(strategy: Strategy, cell_size_m: f64) -> Self {
        Self {
            strategy,
            planner: Planner::VarianceDrop,
            f_n: 15,
            b_n: 90,
            drifters: 5,
            deploy_time_s: 10.0,
            asv_speed_mps: 1.0,
            asv_time_s: 2.0 * 3600.0,
            drifter_life_s: 4.0 * 3600.0,
            fix_period_s: 5.0,
            physics: DrifterPhysics::default(),
            asv_noise_mps: 0.0,
            gps_noise_m: 0.0,
            noise: NoiseModel::default(),
            sample_window_s: 5.0,
            gp: GpConfig {
                mode: Mode::TILED,
                ..GpConfig::new(cell_size_m)
            },
            vi: ViParams {
                gamma: Planner::VarianceDrop.default_gamma(),
                ..ViParams::default()
            },
            proposals: ProposalParams::default(),
            coverage: CoverageParams::default(),
            tail_update_s: 600.0,
            seed: 1,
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
        name: &'static str,
        value: String,
        expected: String,
    },
    #[error("the start cell (0, 0) is land or boxed in; the ASV cannot move")]
    Stuck,
}

/// Wall time of each stage of one update (s), from the caller's stopwatch; `None` for a
/// stage that did not run at that update (no planning after the ASV has stopped, no
/// proposals without drifters on board), so averages can be taken per call.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageTimes {
    pub assimilate_s: f64,
    pub reward_s: Option<f64>,
    pub proposals_s: Option<f64>,
    pub decision_s: Option<f64>,
}

/// RMSE of an estimate against the truth over water cells (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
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
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateMetrics {
    pub t_s: f64,
    pub rmse: Rmse,
    pub samples: usize,
    pub rows: usize,
    pub drifters_deployed: usize,
    pub drifters_active: usize,
    pub asv_distance_m: f64,
    pub decision: &'static str,
    pub wall: StageTimes,
}

/// Who made a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleSource {
    Asv,
    /// Drifter n, in order of deployment.
    Drifter(usize),
}

/// A sample and the simulated time at which it reached the planner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeliveredSample {
    pub t_s: f64,
    pub source: SampleSource,
    pub sample: Sample,
}

/// The state at a deployment, for the decision-state figure.
#[derive(Debug, Clone)]
pub struct DecisionState {
    pub t_s: f64,
    pub asv: Cell,
    pub estimate: FlowField,
    pub reward: Vec<f64>,
    pub proposals: Vec<Proposal>,
    pub comparison_path: Vec<Cell>,
    pub chosen_path: Vec<Cell>,
    /// Where the drifters already deployed are predicted to go (from their last fix,
    /// under the estimate, for the life they have left).
    pub deployed_tracks: Vec<Vec<Point>>,
}

/// A drifter's whole life.
#[derive(Debug, Clone)]
pub struct DrifterRun {
    pub released_s: f64,
    /// True positions at every fix: (t_s, position), inside the domain.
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
    pub asv_path: Vec<Point>,
    /// Every sample in the order it reached the planner, with when and from whom.
    pub delivered: Vec<DeliveredSample>,
    pub drifters: Vec<DrifterRun>,
    pub decisions: Vec<DecisionState>,
    pub final_posterior: Posterior,
    /// The reward map at the end (variance / σ², minus the predicted coverage of drifters
    /// still sampling), as the planner would have seen it.
    pub final_reward: Vec<f64>,
    pub end_s: f64,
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

struct World<'a> {
    truth: &'a FlowField,
    cfg: &'a MissionConfig,
    rng: ChaCha8Rng,
    asv_noise: Option<Normal<f64>>,
    t: f64,
    at: Cell,
    distance_m: f64,
    path: Vec<Point>,
    /// Samples that reached the planner and are not yet assimilated.
    pending: Vec<Sample>,
    delivered: Vec<DeliveredSample>,
    drifters: Vec<DrifterRun>,
    /// Per drifter: its samples stamped with the time they become known, and how many
    /// have reached the planner.
    drifter_samples: Vec<Vec<(f64, Sample)>>,
    drifter_delivered: Vec<usize>,
    on_board: usize,
    /// The latest estimated field, for predicting a released drifter's track.
    estimate: Option<FlowField>,
}

impl World<'_> {
    fn deliver(&mut self, t_s: f64, source: SampleSource, sample: Sample) {
        self.pending.push(sample);
        self.delivered.push(DeliveredSample { t_s, source, sample });
    }

    fn sample_here(&mut self) {
        let g = *self.truth.grid();
        let c = g.cell_centre(self.at.0, self.at.1);
        let k = g.index(self.at.0, self.at.1);
        let mut u = self.truth.u_mps()[k];
        let mut v = self.truth.v_mps()[k];
        if let Some(n) = &self.asv_noise {
            u += n.sample(&mut self.rng);
            v += n.sample(&mut self.rng);
        }
        let noise_var = self.cfg.noise.asv_var();
        self.deliver(self.t, SampleSource::Asv, Sample::flow(c.x_m, c.y_m, u, v, noise_var));
    }

    /// Drives `cells` in order, sampling each, until the ASV's time runs out.
    fn drive(&mut self, cells: &[Cell]) {
        let g = *self.truth.grid();
        for &c in cells {
            let dt = travel_time_s(&g, self.at, &[c], self.cfg.asv_speed_mps);
            if self.t + dt > self.cfg.asv_time_s {
                self.t = self.cfg.asv_time_s;
                return;
            }
            self.t += dt;
            self.distance_m += dt * self.cfg.asv_speed_mps;
            self.at = c;
            self.path.push(g.cell_centre(c.0, c.1));
            self.sample_here();
        }
    }

    /// Drives to the end of `route` and deploys there, unless the ASV's time runs out on
    /// the way (then it keeps its drifter).
    fn drive_and_deploy(&mut self, route: &[Cell]) -> Result<(), MissionError> {
        self.drive(route);
        if route.last().is_none_or(|&c| c == self.at) && self.t < self.cfg.asv_time_s {
            self.deploy()?;
        }
        Ok(())
    }

    /// Releases a drifter at the ASV's cell (after D_p seconds) and computes its true
    /// life: fixes every period under the true field with slip and diffusion.
    fn deploy(&mut self) -> Result<(), MissionError> {
        if self.on_board == 0 {
            return Ok(());
        }
        self.t = (self.t + self.cfg.deploy_time_s).min(self.cfg.asv_time_s);
        self.on_board -= 1;
        let g = *self.truth.grid();
        let start = g.cell_centre(self.at.0, self.at.1);
        let n = self.drifters.len() as u64;
        let cfg = Advection::new(Scheme::Rk4, self.cfg.fix_period_s, self.cfg.drifter_life_s)?;
        let track = Track::drifter(
            self.truth,
            start,
            cfg,
            &self.cfg.physics,
            particle_seed(self.cfg.seed, 1000 + n),
        );
        let released = self.t;
        let mut gps = ChaCha8Rng::seed_from_u64(particle_seed(self.cfg.seed, 2000 + n));
        let noise = gps_noise(self.cfg.gps_noise_m);
        let fixes: Vec<(f64, Point)> = track
            .filter(|p| p.inside && !self.truth.is_land_at(p.p))
            .map(|p| {
                let mut q = p.p;
                if let Some(noise) = &noise {
                    q.x_m += noise.sample(&mut gps);
                    q.y_m += noise.sample(&mut gps);
                }
                (released + p.t_s, q)
            })
            .collect();
        // A sample is known once its later fix is.
        let as_fixes: Vec<Fix> = fixes.iter().map(|&(t, p)| Fix::new(t, p)).collect();
        let samples: Vec<(f64, Sample)> = flow_samples_from_fixes(&as_fixes, &self.cfg.noise, self.cfg.sample_window_s)
            .into_iter()
            .map(|d| (d.known_s, d.sample))
            .collect();
        let predicted = match &self.estimate {
            Some(estimate) => predicted_track(estimate, start, self.cfg.drifter_life_s, self.cfg.fix_period_s),
            None => Vec::new(),
        };
        self.drifters.push(DrifterRun {
            released_s: released,
            fixes,
            predicted,
        });
        self.drifter_samples.push(samples);
        self.drifter_delivered.push(0);
        Ok(())
    }

    /// Hands every drifter sample known by now to the planner.
    fn collect_drifter_samples(&mut self) {
        for d in 0..self.drifter_samples.len() {
            while let Some(&(t, s)) = self.drifter_samples[d].get(self.drifter_delivered[d])
                && t <= self.t
            {
                self.deliver(t, SampleSource::Drifter(d), s);
                self.drifter_delivered[d] += 1;
            }
        }
    }

    fn deployed_by_now(&self) -> usize {
        self.drifters.iter().filter(|d| d.released_s <= self.t).count()
    }

    fn active_drifters(&self) -> usize {
        self.drifters
            .iter()
            .filter(|d| d.fixes.last().is_some_and(|&(t, _)| t > self.t) && d.released_s <= self.t)
            .count()
    }

    /// What the planner knows of each deployed drifter: its last received fix and the
    /// life it has left.
    fn known_drifters(&self) -> Vec<KnownDrifter> {
        self.drifters
            .iter()
            .filter_map(|d| {
                let last = d.fixes.iter().rev().find(|(t, _)| *t <= self.t)?;
                let end = d.fixes.last()?.0;
                (end > self.t).then(|| KnownDrifter {
                    last_fix: last.1,
                    remaining_life_s: (d.released_s + self.cfg.drifter_life_s - self.t).max(0.0),
                })
            })
            .collect()
    }
}

/// The planner's prediction of a drifter released at `start`: pure advection under
/// `estimate` (RK4 at `dt_s`, a point every step) until `life_s` ends or it leaves the
/// domain.
pub fn predicted_track(estimate: &FlowField, start: Point, life_s: f64, dt_s: f64) -> Vec<Point> {
    match Advection::new(Scheme::Rk4, dt_s, life_s) {
        Ok(cfg) => Track::new(estimate, start, cfg)
            .filter(|p| p.inside)
            .map(|p| p.p)
            .collect(),
        Err(_) => Vec::new(),
    }
}

fn gps_noise(sd_m: f64) -> Option<Normal<f64>> {
    // Validated finite and non-negative, so `Normal::new` cannot fail.
    (sd_m > 0.0).then(|| Normal::new(0.0, sd_m)).and_then(Result::ok)
}

/// The RMSE of `post`'s mean against `truth` over water cells.
pub fn rmse(truth: &FlowField, post: &Posterior) -> Rmse {
    let (mut su, mut sv, mut ss, mut n) = (0.0, 0.0, 0.0, 0usize);
    for k in 0..truth.grid().len() {
        if !truth.water()[k] {
            continue;
        }
        let (u, v) = (truth.u_mps()[k], truth.v_mps()[k]);
        let (eu, ev) = (post.mean_u[k] - u, post.mean_v[k] - v);
        su += eu * eu;
        sv += ev * ev;
        ss += (post.mean_u[k].hypot(post.mean_v[k]) - u.hypot(v)).powi(2);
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

fn setting(name: &'static str, value: impl ToString, expected: impl Into<String>) -> MissionError {
    MissionError::Config {
        name,
        value: value.to_string(),
        expected: expected.into(),
    }
}

impl MissionConfig {
    /// The bound on any path length the ASV is asked to plan (F_n, B_n): the moves it can
    /// make in its mission time or the grid's cell count, whichever is larger.
    pub fn max_moves(&self, grid: &driftfleet_ocean::Grid) -> usize {
        let moves = (self.asv_time_s * self.asv_speed_mps / grid.cell_size_m).ceil();
        let moves = if moves.is_finite() { moves as usize } else { 0 };
        moves.max(grid.len())
    }

    /// Checks every setting against its range, the grid and the mission time, naming the
    /// setting (its field name here; the CLI reports its flag) and what was expected.
    pub fn validate(&self, grid: &driftfleet_ocean::Grid) -> Result<(), MissionError> {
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
        let deployments = if self.deploy_time_s > 0.0 {
            ((self.asv_time_s / self.deploy_time_s).floor() as usize).min(MAX_DRIFTERS)
        } else {
            MAX_DRIFTERS
        };
        if self.strategy.uses_drifters() && self.drifters > deployments {
            return Err(setting(
                "drifters",
                self.drifters,
                format!(
                    "0 to {deployments} (one deployment per {} s of the {} s of ASV time, at most {MAX_DRIFTERS})",
                    self.deploy_time_s, self.asv_time_s
                ),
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
        finite_in(
            "sample_window_s",
            self.sample_window_s,
            0.0,
            MAX_DURATION_S,
            "a window from 0 to 7 days",
        )?;
        self.noise.validate()?;
        finite_in("vi.gamma", self.vi.gamma, 0.0, 0.999_999, "a discount in [0, 1)")?;
        finite_in("vi.tol", self.vi.tol, 1e-15, f64::MAX, "a positive tolerance")?;
        self.physics.validate()?;
        Ok(())
    }
}

/// Runs a whole mission on `truth`. `stopwatch()` returns wall seconds (for stage times
/// only); `progress(t_s)` is called after every update.
pub fn run_mission(
    truth: &FlowField,
    cfg: &MissionConfig,
    stopwatch: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(f64),
) -> Result<MissionResult, MissionError> {
    let g = *truth.grid();
    cfg.validate(&g)?;
    let water = truth.water().to_vec();
    if !water[g.index(0, 0)] {
        return Err(MissionError::Stuck);
    }
    let mut w = World {
        truth,
        cfg,
        rng: ChaCha8Rng::seed_from_u64(cfg.seed),
        asv_noise: gps_noise(cfg.asv_noise_mps),
        t: 0.0,
        at: (0, 0),
        distance_m: 0.0,
        path: vec![g.cell_centre(0, 0)],
        pending: Vec::new(),
        delivered: Vec::new(),
        drifters: Vec::new(),
        drifter_samples: Vec::new(),
        drifter_delivered: Vec::new(),
        on_board: if cfg.strategy.uses_drifters() { cfg.drifters } else { 0 },
        estimate: None,
    };
    let mut gp = Gp::new(g, water.clone(), cfg.gp)?;
    w.sample_here();
    let mut lawn: Vec<Cell> = Vec::new();
    match cfg.strategy {
        Strategy::Lawnmower { lane_spacing_cells } => lawn = lawnmower(&g, &water, lane_spacing_cells),
        _ => {
            let start = start_manoeuvre(&g, &water).ok_or(MissionError::Stuck)?;
            if cfg.strategy == Strategy::DriftersAtStart && cfg.drifters > 0 {
                let every = (start.len() / cfg.drifters).max(1);
                for (k, chunk) in start.chunks(every).enumerate() {
                    w.drive(chunk);
                    if k < cfg.drifters {
                        w.deploy()?;
                    }
                }
                while w.on_board > 0 {
                    w.deploy()?;
                }
            } else {
                w.drive(&start);
            }
        }
    }
    let mut lawn_at = 0;
    // Where random deployments may go: the proposals' safety buffer, fixed for the run.
    let buffer = safety_buffer(&g, &water, cfg.proposals.margin_cells);
    let buffered: Vec<usize> = (0..g.len()).filter(|&k| buffer[k]).collect();
    let mut updates = Vec::new();
    let mut decisions = Vec::new();
    let prior_var = cfg.gp.kernel.variance;
    loop {
        // The update at time t: assimilate what has arrived by t, measure, then plan the
        // leg that starts at t. The row describes the instant t.
        let asv_done = w.t >= cfg.asv_time_s;
        w.collect_drifter_samples();
        let t0 = stopwatch();
        let batch = std::mem::take(&mut w.pending);
        gp.add(&batch)?;
        let post = gp.posterior();
        let t1 = stopwatch();
        let mut row = UpdateMetrics {
            t_s: w.t,
            rmse: rmse(truth, &post),
            samples: gp.samples(),
            rows: gp.rows(),
            drifters_deployed: w.deployed_by_now(),
            drifters_active: w.active_drifters(),
            asv_distance_m: w.distance_m,
            decision: "none",
            wall: StageTimes {
                assimilate_s: t1 - t0,
                ..StageTimes::default()
            },
        };
        let t_before = w.t;
        if !asv_done {
            let estimate = post.mean_field();
            w.estimate = Some(estimate.clone());
            let reward = reward_map(&estimate, &post.variance, prior_var, &w.known_drifters(), &cfg.coverage);
            let vi_params = ViParams {
                discount_by_time: cfg.planner != Planner::Paper,
                ..cfg.vi
            };
            let mut vi = ValueIteration::new(g, &water, &reward, vi_params);
            let visit = match cfg.planner {
                Planner::Paper => VisitModel::Negate,
                Planner::VarianceDrop => VisitModel::VarianceDrop(VarianceDrop::new(
                    g,
                    &post.variance,
                    prior_var,
                    cfg.gp.kernel.length_scale_m,
                    cfg.noise.asv_var(),
                    3.0,
                )),
            };
            let t2 = stopwatch();
            row.wall.reward_s = Some(t2 - t1);
            match cfg.strategy {
                Strategy::Lawnmower { .. } => {
                    let end = (lawn_at + cfg.f_n).min(lawn.len());
                    let leg = lawn[lawn_at..end].to_vec();
                    lawn_at = end;
                    if leg.is_empty() {
                        // Covered: start the pattern again.
                        lawn_at = 0;
                    }
                    w.drive(&leg);
                    row.decision = "lawnmower";
                }
                Strategy::Adaptive | Strategy::DriftersAtStart => {
                    let (path, _) = vi.plan_path(w.at, cfg.f_n, &mut visit.clone());
                    w.drive(&path);
                    row.decision = "adapt";
                }
                Strategy::RandomDrifters => {
                    let mut done = false;
                    if w.on_board > 0 && w.rng.random::<f64>() < 0.5 && !buffered.is_empty() {
                        let target = g.cell(buffered[w.rng.random_range(0..buffered.len())]);
                        if let Some(route) = shortest_path(&g, &water, w.at, target)
                            && route.len() <= cfg.b_n
                        {
                            w.drive_and_deploy(&route)?;
                            row.decision = "deploy";
                            done = true;
                        }
                    }
                    if !done {
                        let (path, _) = vi.plan_path(w.at, cfg.f_n, &mut visit.clone());
                        w.drive(&path);
                        row.decision = "adapt";
                    }
                }
                Strategy::AdaptiveDrifters => {
                    let proposals = if w.on_board > 0 {
                        let p = propose(&estimate, &reward, &cfg.proposals, &mut w.rng);
                        row.wall.proposals_s = Some(stopwatch() - t2);
                        p
                    } else {
                        Vec::new()
                    };
                    let t3 = stopwatch();
                    let d = decide(&vi, w.at, &proposals, cfg.b_n, cfg.f_n, w.on_board, &visit);
                    row.wall.decision_s = Some(stopwatch() - t3);
                    match d {
                        Decision::Deploy { path, comparison, .. } => {
                            let deployed_tracks = w
                                .known_drifters()
                                .iter()
                                .map(|d| predicted_track(&estimate, d.last_fix, d.remaining_life_s, cfg.fix_period_s))
                                .collect();
                            decisions.push(DecisionState {
                                deployed_tracks,
                                t_s: w.t,
                                asv: w.at,
                                estimate,
                                reward,
                                proposals,
                                comparison_path: comparison,
                                chosen_path: path.clone(),
                            });
                            w.drive_and_deploy(&path)?;
                            row.decision = "deploy";
                        }
                        Decision::Adapt { path, .. } => {
                            w.drive(&path);
                            row.decision = "adapt";
                        }
                    }
                }
            }
        }
        updates.push(row);
        progress(w.t);
        if asv_done {
            // The ASV has stopped; drifters sample on until the last one ends.
            let last_fix = w
                .drifter_samples
                .iter()
                .filter_map(|s| s.last().map(|x| x.0))
                .fold(0.0, f64::max);
            if w.t >= last_fix {
                break;
            }
            w.t = (w.t + cfg.tail_update_s).min(last_fix);
        } else if w.t == t_before {
            // Nowhere to go (boxed in by land): wait one leg's time rather than spin.
            w.t = (w.t + cfg.f_n as f64 * g.cell_size_m / cfg.asv_speed_mps).min(cfg.asv_time_s);
        }
    }
    let final_posterior = gp.posterior();
    let final_reward = reward_map(
        &final_posterior.mean_field(),
        &final_posterior.variance,
        prior_var,
        &w.known_drifters(),
        &cfg.coverage,
    );
    Ok(MissionResult {
        strategy: cfg.strategy.name(),
        final_posterior,
        final_reward,
        updates,
        asv_path: w.path,
        delivered: w.delivered,
        drifters: w.drifters,
        decisions,
        end_s: w.t,
    })
}
