//! The reference mission (SPEC §9): ground-truth field, true drifter model, sensors, GP,
//! planner and decision in simulated time, sequentially, with no messaging. The actor
//! system must reproduce it. Every random choice comes from the config's seed; the only
//! outside input is a stopwatch the caller passes in for the stage wall times (this crate
//! reads no clock).

use driftfleet_estimate::{Gp, GpConfig, GpError, Mode, Posterior, Sample, flow_samples_from_fixes};
use driftfleet_ocean::{Advection, DrifterPhysics, FlowField, Point, Scheme, Track, drifter::particle_seed};
use driftfleet_plan::decision::{Decision, decide};
use driftfleet_plan::proposals::{Proposal, ProposalParams, propose, safety_buffer};
use driftfleet_plan::reward::{CoverageParams, KnownDrifter, reward_map};
use driftfleet_plan::routes::{lawnmower, shortest_path, start_manoeuvre};
use driftfleet_plan::value_iteration::travel_time_s;
use driftfleet_plan::{Cell, ValueIteration, ViParams};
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

    fn uses_drifters(&self) -> bool {
        !matches!(self, Strategy::Lawnmower { .. } | Strategy::Adaptive)
    }
}

/// Every parameter of SPEC §2, with the paper's defaults from [`MissionConfig::paper`].
#[derive(Debug, Clone, PartialEq)]
pub struct MissionConfig {
    pub strategy: Strategy,
    pub f_n: usize,
    pub b_n: usize,
    pub drifters: usize,
    pub deploy_time_s: f64,
    pub asv_speed_mps: f64,
    pub asv_time_s: f64,
    pub drifter_life_s: f64,
    pub fix_period_s: f64,
    pub physics: DrifterPhysics,
    /// ASV sensor noise (m/s, Gaussian sd) and drifter GPS noise (m, sd per axis).
    pub asv_noise_mps: f64,
    pub gps_noise_m: f64,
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
            gp: GpConfig {
                mode: Mode::Fast { bin_m: cell_size_m },
                ..GpConfig::paper(cell_size_m)
            },
            vi: ViParams::default(),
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
    #[error("invalid mission setting `{name}` = {value}: expected {expected}")]
    Config {
        name: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("the start cell (0, 0) is land or boxed in; the ASV cannot move")]
    Stuck,
}

/// Wall time of each stage of one update (s), from the caller's stopwatch.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StageTimes {
    pub assimilate_s: f64,
    pub reward_s: f64,
    pub proposals_s: f64,
    pub decision_s: f64,
}

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateMetrics {
    pub t_s: f64,
    pub rmse_u_mps: f64,
    pub rmse_v_mps: f64,
    pub rmse_speed_mps: f64,
    /// RMSE of the vector error |V̂ − V| over water cells.
    pub rmse_mps: f64,
    pub samples: usize,
    pub rows: usize,
    pub drifters_deployed: usize,
    pub drifters_active: usize,
    pub asv_distance_m: f64,
    pub decision: &'static str,
    pub wall: StageTimes,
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
}

/// A drifter's whole life.
#[derive(Debug, Clone)]
pub struct DrifterRun {
    pub released_s: f64,
    /// True positions at every fix: (t_s, position), inside the domain.
    pub fixes: Vec<(f64, Point)>,
}

/// Everything a mission produced.
#[derive(Debug, Clone)]
pub struct MissionResult {
    pub strategy: &'static str,
    pub updates: Vec<UpdateMetrics>,
    pub asv_path: Vec<Point>,
    pub asv_samples: Vec<Point>,
    pub drifters: Vec<DrifterRun>,
    pub decisions: Vec<DecisionState>,
    pub final_posterior: Posterior,
    pub end_s: f64,
}

struct World<'a> {
    truth: &'a FlowField,
    cfg: &'a MissionConfig,
    rng: ChaCha8Rng,
    gp: Gp,
    t: f64,
    at: Cell,
    distance_m: f64,
    path: Vec<Point>,
    pending: Vec<Sample>,
    asv_samples: Vec<Point>,
    drifters: Vec<DrifterRun>,
    /// Drifter samples already handed to the GP, per drifter.
    delivered: Vec<usize>,
    drifter_samples: Vec<Vec<(f64, Sample)>>,
    on_board: usize,
}

impl World<'_> {
    fn sample_here(&mut self) {
        let g = *self.truth.grid();
        let c = g.cell_centre(self.at.0, self.at.1);
        let k = g.index(self.at.0, self.at.1);
        let mut u = self.truth.u_mps()[k];
        let mut v = self.truth.v_mps()[k];
        if self.cfg.asv_noise_mps > 0.0 {
            let n = Normal::new(0.0, self.cfg.asv_noise_mps).expect("positive sd");
            u += n.sample(&mut self.rng);
            v += n.sample(&mut self.rng);
        }
        self.pending.push(Sample::flow(c.x_m, c.y_m, u, v));
        self.asv_samples.push(c);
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
    fn drive_and_deploy(&mut self, route: &[Cell]) {
        self.drive(route);
        if route.last().is_none_or(|&c| c == self.at) && self.t < self.cfg.asv_time_s {
            self.deploy();
        }
    }

    /// Releases a drifter at the ASV's cell (after D_p seconds) and computes its true
    /// life: fixes every period under the true field with slip and diffusion.
    fn deploy(&mut self) {
        if self.on_board == 0 {
            return;
        }
        self.t = (self.t + self.cfg.deploy_time_s).min(self.cfg.asv_time_s);
        self.on_board -= 1;
        let g = *self.truth.grid();
        let start = g.cell_centre(self.at.0, self.at.1);
        let n = self.drifters.len() as u64;
        let cfg = Advection::new(Scheme::Rk4, self.cfg.fix_period_s, self.cfg.drifter_life_s).expect("validated");
        let track = Track::drifter(
            self.truth,
            start,
            cfg,
            &self.cfg.physics,
            particle_seed(self.cfg.seed, 1000 + n),
        );
        let released = self.t;
        let mut gps = ChaCha8Rng::seed_from_u64(particle_seed(self.cfg.seed, 2000 + n));
        let noise = (self.cfg.gps_noise_m > 0.0).then(|| Normal::new(0.0, self.cfg.gps_noise_m).expect("validated sd"));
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
        // A sample is known once its second fix is: time stamp = the later fix.
        let samples: Vec<(f64, Sample)> = fixes
            .windows(2)
            .zip(flow_samples_from_fixes(&fixes))
            .map(|(w, s)| (w[1].0, s))
            .collect();
        self.drifters.push(DrifterRun {
            released_s: released,
            fixes,
        });
        self.drifter_samples.push(samples);
        self.delivered.push(0);
    }

    /// Moves every drifter sample known by now into the pending batch.
    fn collect_drifter_samples(&mut self) {
        for (d, samples) in self.drifter_samples.iter().enumerate() {
            while self.delivered[d] < samples.len() && samples[self.delivered[d]].0 <= self.t {
                self.pending.push(samples[self.delivered[d]].1);
                self.delivered[d] += 1;
            }
        }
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

fn rmse(truth: &FlowField, post: &Posterior) -> (f64, f64, f64, f64) {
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
    (
        (su / n).sqrt(),
        (sv / n).sqrt(),
        (ss / n).sqrt(),
        ((su + sv) / n).sqrt(),
    )
}

/// Runs a whole mission on `truth`. `stopwatch()` returns wall seconds (for stage times
/// only); `progress(t_s)` is called after every update.
pub fn run_mission(
    truth: &FlowField,
    cfg: &MissionConfig,
    stopwatch: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(f64),
) -> Result<MissionResult, MissionError> {
    for (name, value, ok) in [
        ("f_n", cfg.f_n as f64, cfg.f_n >= 1),
        ("b_n", cfg.b_n as f64, cfg.b_n >= 1),
        (
            "asv_speed_mps",
            cfg.asv_speed_mps,
            cfg.asv_speed_mps > 0.0 && cfg.asv_speed_mps.is_finite(),
        ),
        (
            "asv_time_s",
            cfg.asv_time_s,
            cfg.asv_time_s >= 0.0 && cfg.asv_time_s.is_finite(),
        ),
        ("fix_period_s", cfg.fix_period_s, cfg.fix_period_s > 0.0),
        ("drifter_life_s", cfg.drifter_life_s, cfg.drifter_life_s >= 0.0),
        ("tail_update_s", cfg.tail_update_s, cfg.tail_update_s > 0.0),
        (
            "asv_noise_mps",
            cfg.asv_noise_mps,
            cfg.asv_noise_mps >= 0.0 && cfg.asv_noise_mps.is_finite(),
        ),
        (
            "gps_noise_m",
            cfg.gps_noise_m,
            cfg.gps_noise_m >= 0.0 && cfg.gps_noise_m.is_finite(),
        ),
    ] {
        if !ok {
            return Err(MissionError::Config {
                name,
                value: value.to_string(),
                expected: "a finite value (noise ≥ 0; counts, speed and periods > 0)",
            });
        }
    }
    cfg.physics.validate()?;
    let g = *truth.grid();
    let water = truth.water().to_vec();
    if !water[g.index(0, 0)] {
        return Err(MissionError::Stuck);
    }
    let mut w = World {
        truth,
        cfg,
        rng: ChaCha8Rng::seed_from_u64(cfg.seed),
        gp: Gp::new(g, water.clone(), cfg.gp)?,
        t: 0.0,
        at: (0, 0),
        distance_m: 0.0,
        path: vec![g.cell_centre(0, 0)],
        pending: Vec::new(),
        asv_samples: Vec::new(),
        drifters: Vec::new(),
        delivered: Vec::new(),
        drifter_samples: Vec::new(),
        on_board: if cfg.strategy.uses_drifters() { cfg.drifters } else { 0 },
    };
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
                        w.deploy();
                    }
                }
                while w.on_board > 0 {
                    w.deploy();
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
        let asv_done = w.t >= cfg.asv_time_s;
        w.collect_drifter_samples();
        let t0 = stopwatch();
        let batch = std::mem::take(&mut w.pending);
        w.gp.add(&batch)?;
        let post = w.gp.posterior();
        let t1 = stopwatch();
        let (ru, rv, rs, r) = rmse(truth, &post);
        let mut wall = StageTimes {
            assimilate_s: t1 - t0,
            ..StageTimes::default()
        };
        let mut decision_name = "none";
        let t_before = w.t;
        if !asv_done {
            let estimate = post.mean_field();
            let reward = reward_map(&estimate, &post.variance, prior_var, &w.known_drifters(), &cfg.coverage);
            let mut vi = ValueIteration::new(g, &water, &reward, cfg.vi);
            let t2 = stopwatch();
            wall.reward_s = t2 - t1;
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
                    decision_name = "lawnmower";
                }
                Strategy::Adaptive | Strategy::DriftersAtStart => {
                    let (path, _) = vi.plan_path(w.at, cfg.f_n);
                    w.drive(&path);
                    decision_name = "adapt";
                }
                Strategy::RandomDrifters => {
                    let mut done = false;
                    if w.on_board > 0 && w.rng.random::<f64>() < 0.5 && !buffered.is_empty() {
                        let target = g.cell(buffered[w.rng.random_range(0..buffered.len())]);
                        if let Some(route) = shortest_path(&g, &water, w.at, target)
                            && route.len() <= cfg.b_n
                        {
                            w.drive_and_deploy(&route);
                            decision_name = "deploy";
                            done = true;
                        }
                    }
                    if !done {
                        let (path, _) = vi.plan_path(w.at, cfg.f_n);
                        w.drive(&path);
                        decision_name = "adapt";
                    }
                }
                Strategy::AdaptiveDrifters => {
                    let proposals = if w.on_board > 0 {
                        propose(&estimate, &reward, &cfg.proposals, &mut w.rng)
                    } else {
                        Vec::new()
                    };
                    let t3 = stopwatch();
                    wall.proposals_s = t3 - t2;
                    let d = decide(&vi, w.at, &proposals, cfg.b_n, cfg.f_n, w.on_board);
                    wall.decision_s = stopwatch() - t3;
                    match d {
                        Decision::Deploy { path, comparison, .. } => {
                            decisions.push(DecisionState {
                                t_s: w.t,
                                asv: w.at,
                                estimate,
                                reward,
                                proposals,
                                comparison_path: comparison,
                                chosen_path: path.clone(),
                            });
                            w.drive_and_deploy(&path);
                            decision_name = "deploy";
                        }
                        Decision::Adapt { path, .. } => {
                            w.drive(&path);
                            decision_name = "adapt";
                        }
                    }
                }
            }
        }
        updates.push(UpdateMetrics {
            t_s: w.t,
            rmse_u_mps: ru,
            rmse_v_mps: rv,
            rmse_speed_mps: rs,
            rmse_mps: r,
            samples: w.gp.samples(),
            rows: w.gp.rows(),
            drifters_deployed: w.drifters.len(),
            drifters_active: w.active_drifters(),
            asv_distance_m: w.distance_m,
            decision: decision_name,
            wall,
        });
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
    Ok(MissionResult {
        strategy: cfg.strategy.name(),
        final_posterior: w.gp.posterior(),
        updates,
        asv_path: w.path,
        asv_samples: w.asv_samples,
        drifters: w.drifters,
        decisions,
        end_s: w.t,
    })
}
