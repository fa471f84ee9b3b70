//! The planner agent: assimilates every sample that reaches it into the GP, and at each
//! update (a plan driven, a tail period after the ASV has stopped, the end of the run)
//! plans the next leg by value iteration and decides whether to detour and drop a drifter
//! (SPEC §6–§8). It acknowledges drifter samples, predicts each released drifter's track,
//! and reports its estimate to the environment for scoring. An update runs when its
//! instant has settled, so it sees every message due by then.

use std::collections::{BTreeMap, BTreeSet};

use driftfleet_estimate::{Gp, Sample};
use driftfleet_ocean::{FlowField, Grid, Point};
use driftfleet_plan::reward::{KnownDrifter, reward_map};
use driftfleet_plan::{Cell, ExactDrop, PosteriorCovariance, ValueIteration, VarianceDrop, ViParams, VisitModel};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::{Agent, Outbox, Saved, Saving};
use crate::msg::{Body, Envelope, EstimateMsg, Leg, Radio, SampleMsg};
use crate::report::{DecisionReport, DrifterTally, Report, cell, point, xy};
use crate::strategy::{Survey, Update};
use crate::streams::Stream;
use crate::{LookAhead, MissionConfig, MissionError, PlannerSite, SampleSource, Vehicle, predicted_track};
use driftfleet_wire::AgentId;

/// The GP's posterior covariance, for the exact-drop planner.
struct GpCovariance<'a>(&'a Gp);

impl PosteriorCovariance for GpCovariance<'_> {
    fn covariance(&self, x: usize, cells: &[usize]) -> Vec<f64> {
        self.0.covariance(x, cells)
    }
}

/// Wall seconds from the driver's stopwatch (the planner reads no clock itself).
pub type Stopwatch = Box<dyn Fn() -> f64 + Send>;

/// What the planner knows of a drifter.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Known {
    released_s: Option<f64>,
    last_fix: Option<(f64, Point)>,
    ended: bool,
    /// Samples received: every sequence number up to `through`, and those beyond it.
    through: u64,
    beyond: BTreeSet<u64>,
    newest: u64,
    received: u64,
    predicted: Option<Vec<Point>>,
}

pub struct PlannerAgent {
    cfg: MissionConfig,
    grid: Grid,
    water: Vec<bool>,
    stopwatch: Stopwatch,
    /// Each vehicle's settings, and its strategy's state, by index.
    fleet: Vec<Vehicle>,
    surveys: Vec<Box<dyn Survey>>,
    /// Everything else: what it was told made it so ([`Agent::save`] keeps it).
    s: PlannerState,
}

/// The planner's state beyond its settings and its strategy's.
#[derive(Serialize, Deserialize)]
pub struct PlannerState {
    gp: Gp,
    rng: ChaCha8Rng,
    /// Each vehicle's start legs, until sent.
    start_legs: BTreeMap<u32, Vec<Leg>>,
    asv_pending: Vec<Sample>,
    drifter_pending: BTreeMap<(u32, u64), Sample>,
    delivered: Vec<(f64, SampleSource, SampleMsg)>,
    drifters: BTreeMap<u32, Known>,
    estimate: Option<FlowField>,
    decisions: Vec<DecisionReport>,
    /// Each ASV of the fleet, by index.
    vehicles: BTreeMap<u32, VehicleView>,
    update_due: bool,
    last_update_s: Option<f64>,
    ended: bool,
    over: bool,
    failed: bool,
    wake: Option<f64>,
    /// When this planner's process started again mid-run (None: it ran from the start).
    rejoined_s: Option<f64>,
    /// Since rejoining: drifters yet to send their stores again.
    resyncing: BTreeSet<u32>,
}

/// What the planner knows of one ASV, and what it last told it.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct VehicleView {
    at: Cell,
    on_board: u32,
    done: bool,
    /// It has reported the plan last sent: the next update plans for it.
    awaiting: bool,
    /// The cells of its plan it has not been heard sampling yet: the other vehicles plan
    /// around them.
    claimed: Vec<Cell>,
    /// Where its plan drops a drifter, until the drop is reported: the other vehicles'
    /// reward counts that drifter's predicted coverage.
    drop: Option<Cell>,
    /// The plan last sent, and the report it answered.
    plan: u64,
    last_plan: Option<Radio>,
    answered: u64,
    /// Since this planner rejoined: the ASV has sent its history.
    resynced: bool,
}

impl PlannerAgent {
    pub fn new(grid: Grid, water: Vec<bool>, cfg: &MissionConfig, stopwatch: Stopwatch) -> Result<Self, MissionError> {
        // Kept batches: the planner's checkpoint saves its GP as them.
        let gp = Gp::new(grid, water.clone(), cfg.gp)?.keeping_batches();
        let fleet = cfg.vehicles_on(&grid);
        let surveys = fleet
            .iter()
            .map(|v| (cfg.strategy.info().build)(&grid, &water, cfg, v))
            .collect::<Result<Vec<_>, _>>()?;
        let start_legs = fleet
            .iter()
            .zip(&surveys)
            .map(|(v, s)| (v.index, s.start_legs()))
            .collect();
        let vehicles = fleet
            .iter()
            .map(|v| {
                let view = VehicleView {
                    at: v.start,
                    on_board: v.drifters,
                    done: false,
                    awaiting: false,
                    claimed: Vec::new(),
                    drop: None,
                    plan: 0,
                    last_plan: None,
                    answered: 0,
                    resynced: false,
                };
                (v.index, view)
            })
            .collect();
        Ok(Self {
            cfg: cfg.clone(),
            grid,
            water,
            stopwatch,
            fleet,
            surveys,
            s: PlannerState {
                gp,
                rng: Stream::Planner.rng(cfg.seed),
                start_legs,
                asv_pending: Vec::new(),
                drifter_pending: BTreeMap::new(),
                delivered: Vec::new(),
                drifters: BTreeMap::new(),
                estimate: None,
                decisions: Vec::new(),
                vehicles,
                update_due: false,
                last_update_s: None,
                ended: false,
                over: false,
                failed: false,
                wake: None,
                rejoined_s: None,
                resyncing: BTreeSet::new(),
            },
        })
    }

    /// Asks `to` to send everything it holds again (this planner started again).
    fn ask_resync(&self, to: AgentId, out: &mut Outbox) {
        if let Some(incarnation_s) = self.s.rejoined_s {
            self.send_radio(to, Radio::Resync { incarnation_s }, out);
        }
    }

    fn send_radio(&self, to: AgentId, msg: Radio, out: &mut Outbox) {
        // A planner on board rides ASV 0 (one wire); every other link is radio.
        let wired = to == AgentId::Asv(0) && self.cfg.comms.planner_site == PlannerSite::Asv;
        if wired {
            out.send(
                to,
                Body::Received {
                    from: AgentId::Planner,
                    msg,
                },
            );
        } else {
            out.send(AgentId::Env, Body::Transmit { to, msg });
        }
    }

    fn send_plan(&mut self, asv: u32, legs: Vec<Leg>, out: &mut Outbox) {
        let Some(speed_mps) = self.fleet.get(asv as usize).map(|v| v.speed_mps) else {
            return;
        };
        let idle_s = self.cfg.f_n as f64 * self.grid.cell_size_m / speed_mps;
        let Some(v) = self.s.vehicles.get_mut(&asv) else {
            return;
        };
        (v.claimed, v.drop) = claims(v.at, v.on_board, &legs);
        v.awaiting = false;
        v.plan += 1;
        let msg = Radio::Plan {
            plan: v.plan,
            legs,
            idle_s,
        };
        v.last_plan = Some(msg.clone());
        self.send_radio(AgentId::Asv(asv), msg, out);
    }

    /// What the planner knows of each deployed drifter still sampling: its last fix and
    /// the life it has left.
    fn known_drifters(&self, t_s: f64) -> Vec<KnownDrifter> {
        self.s
            .drifters
            .values()
            .filter(|d| !d.ended)
            .filter_map(|d| {
                let (_, p) = d.last_fix?;
                let released = d.released_s?;
                Some(KnownDrifter {
                    last_fix: p,
                    remaining_life_s: (released + self.cfg.drifter_life_s - t_s).max(0.0),
                })
            })
            .collect()
    }

    /// A drifter a vehicle is on its way to drop at `c`, as the reward map counts it.
    fn planned_drop(&self, c: Cell) -> KnownDrifter {
        KnownDrifter {
            last_fix: self.grid.cell_centre(c.0, c.1),
            remaining_life_s: self.cfg.drifter_life_s,
        }
    }

    fn receive_drifter(&mut self, t_s: f64, msg: &Radio, out: &mut Outbox) {
        let Radio::DrifterSamples {
            drifter,
            samples,
            newest,
            last_fix,
            fix_s,
            released_s,
        } = msg
        else {
            return;
        };
        if !self.cfg.has_drifter(*drifter) {
            return;
        }
        let d = self.s.drifters.entry(*drifter).or_default();
        if self.s.resyncing.contains(drifter) {
            // A drifter that sends from beyond what this planner has did not hear the
            // request to send its whole store again: ask again.
            match samples.first() {
                Some(first) if first.seq > d.through + 1 => {
                    self.ask_resync(AgentId::Drifter(*drifter), out);
                }
                Some(_) => {
                    self.s.resyncing.remove(drifter);
                }
                None => {}
            }
        }
        let d = self.s.drifters.entry(*drifter).or_default();
        d.released_s.get_or_insert(*released_s);
        d.newest = d.newest.max(*newest);
        if d.last_fix.is_none_or(|(t, _)| *fix_s > t) {
            d.last_fix = Some((*fix_s, point(*last_fix)));
        }
        for s in samples {
            if s.seq <= d.through || !d.beyond.insert(s.seq) {
                continue;
            }
            while d.beyond.remove(&(d.through + 1)) {
                d.through += 1;
            }
            d.received += 1;
            let m = s.sample;
            self.s.drifter_pending.insert((*drifter, s.seq), m.sample());
            self.s.delivered.push((t_s, SampleSource::Drifter(*drifter), m));
        }
        if self.cfg.comms.store_and_forward && !samples.is_empty() {
            let through = self.s.drifters[drifter].through;
            self.send_radio(
                AgentId::Drifter(*drifter),
                Radio::Ack {
                    drifter: *drifter,
                    through,
                },
                out,
            );
        }
    }

    fn leg_done(&mut self, asv: u32, msg: &Radio, out: &mut Outbox) {
        let Radio::LegDone {
            plan,
            cell: c,
            on_board,
            released,
            done,
            ..
        } = msg
        else {
            return;
        };
        let Some(v) = self.s.vehicles.get_mut(&asv) else {
            return;
        };
        if v.done {
            return;
        }
        if *plan == v.answered && v.answered > 0 {
            // The ASV did not hear the answer: say it again.
            if let Some(p) = v.last_plan.clone() {
                self.send_radio(AgentId::Asv(asv), p, out);
            }
            return;
        }
        if *plan < v.plan {
            return;
        }
        // A planner started again numbers its plans on from the ASV's (which ignores
        // numbers it has driven); otherwise this is the plan it sent.
        v.plan = *plan;
        v.answered = *plan;
        v.at = cell(*c);
        v.on_board = *on_board;
        v.done = *done;
        v.awaiting = true;
        v.claimed.clear();
        v.drop = None;
        if self.s.rejoined_s.is_some()
            && let Some(survey) = self.surveys.get_mut(asv as usize)
        {
            survey.resume_at(v.at);
        }
        for r in released {
            let d = self.s.drifters.entry(r.drifter).or_default();
            d.released_s.get_or_insert(r.t_s);
            if d.last_fix.is_none() {
                d.last_fix = Some((r.t_s, point(r.at)));
            }
            if d.predicted.is_none() {
                // Predicted at release from the estimate of the time (none before the
                // first assimilation).
                d.predicted = Some(match &self.s.estimate {
                    Some(e) => predicted_track(e, point(r.at), self.cfg.drifter_life_s, self.cfg.fix_period_s),
                    None => Vec::new(),
                });
            }
        }
        self.s.update_due = true;
        out.settle();
    }

    /// The ASV's answer to a resync: every sample it has taken, its plan, its drops.
    fn asv_history(&mut self, asv: u32, t_s: f64, msg: &Radio) {
        let Radio::AsvHistory {
            samples,
            plan,
            released,
        } = msg
        else {
            return;
        };
        let Some(v) = self.s.vehicles.get_mut(&asv) else {
            return;
        };
        if self.s.rejoined_s.is_none() || v.resynced {
            return;
        }
        v.resynced = true;
        v.plan = v.plan.max(*plan);
        for m in samples {
            self.s.asv_pending.push(m.sample());
            self.s.delivered.push((t_s, SampleSource::Asv(asv), *m));
        }
        for r in released {
            let d = self.s.drifters.entry(r.drifter).or_default();
            d.released_s.get_or_insert(r.t_s);
            if d.last_fix.is_none() {
                d.last_fix = Some((r.t_s, point(r.at)));
            }
        }
    }

    fn fail(&mut self, e: impl std::fmt::Display, out: &mut Outbox) {
        self.s.failed = true;
        self.s.wake = None;
        out.send(AgentId::Env, Body::Failed { reason: e.to_string() });
    }

    /// The update at `t_s`: assimilate what has arrived, report the estimate, then plan
    /// the leg that starts now (while the ASV has time).
    fn update(&mut self, t_s: f64, out: &mut Outbox) {
        let cfg = self.cfg.clone();
        let g = self.grid;
        self.s.last_update_s = Some(t_s);
        let t0 = (self.stopwatch)();
        let mut batch = std::mem::take(&mut self.s.asv_pending);
        batch.extend(std::mem::take(&mut self.s.drifter_pending).into_values());
        if let Err(e) = self.s.gp.add(&batch) {
            return self.fail(e, out);
        }
        let post = self.s.gp.posterior();
        let t1 = (self.stopwatch)();
        let mut wall = [Some(t1 - t0), None, None, None];
        let mut decision = "none";
        // The vehicles that have reported their plan; the others drive theirs.
        let to_plan: Vec<u32> = self
            .s
            .vehicles
            .iter()
            .filter(|(_, v)| !v.done && v.awaiting)
            .map(|(&n, _)| n)
            .collect();
        let all_done = self.s.vehicles.values().all(|v| v.done);
        if !to_plan.is_empty() {
            let prior_var = cfg.gp.kernel.variance;
            let estimate = post.mean_field();
            self.s.estimate = Some(estimate.clone());
            // A fleet's vehicles plan around each other: the cells the others have yet to
            // drive count as sampled, and a drop they are on the way to as deployed.
            let fleet = self.fleet.len() > 1;
            let mut known = self.known_drifters(t_s);
            let mut claimed: Vec<Cell> = Vec::new();
            if fleet {
                for v in self.s.vehicles.values().filter(|v| !v.done && !v.awaiting) {
                    claimed.extend(&v.claimed);
                    known.extend(v.drop.map(|c| self.planned_drop(c)));
                }
            }
            let mut reward = reward_map(&estimate, &post.variance, prior_var, &known, &cfg.coverage);
            let vi_params = ViParams {
                discount_by_time: cfg.planner != LookAhead::Paper,
                ..cfg.vi
            };
            let stand_in = VisitModel::VarianceDrop(VarianceDrop::new(
                g,
                &post.variance,
                prior_var,
                cfg.gp.kernel.length_scale_m,
                cfg.noise.asv_var(),
                3.0,
            ));
            let source = GpCovariance(&self.s.gp);
            let visit = match cfg.planner {
                LookAhead::Paper => VisitModel::Negate,
                LookAhead::VarianceDrop => stand_in.clone(),
                // Over 5 l: next to ASV lanes the posterior covariance reaches past the
                // stand-in's 3 l (tests/planner.rs measures what each disc misses).
                LookAhead::ExactDrop => VisitModel::Exact(ExactDrop::new(
                    g,
                    &post.variance,
                    &source,
                    prior_var,
                    cfg.gp.kernel.length_scale_m,
                    cfg.noise.asv_var(),
                    5.0,
                )),
            };
            let mut fleet_visit = visit.clone();
            for &c in &claimed {
                fleet_visit.visit_map(&g, &mut reward, c);
            }
            let mut vi = ValueIteration::new(g, &self.water, &reward, vi_params);
            wall[1] = Some((self.stopwatch)() - t1);
            let mut plans = Vec::new();
            for (k, &asv) in to_plan.iter().enumerate() {
                let v = &self.s.vehicles[&asv];
                let (at, on_board) = (v.at, v.on_board);
                let mut u = Update {
                    cfg: &cfg,
                    grid: g,
                    water: &self.water,
                    t_s,
                    at,
                    on_board,
                    estimate: &estimate,
                    reward: &reward,
                    known: &known,
                    vi: &mut vi,
                    visit: &fleet_visit,
                    stand_in: &stand_in,
                    rng: &mut self.s.rng,
                    stopwatch: &self.stopwatch,
                    proposals_s: None,
                    decision_s: None,
                    decisions: &mut self.s.decisions,
                };
                let choice = self.surveys[asv as usize].at_update(&mut u);
                wall[2] = sum_stage(wall[2], u.proposals_s);
                wall[3] = sum_stage(wall[3], u.decision_s);
                if decision != "deploy" {
                    decision = choice.decision;
                }
                let legs = choice.legs;
                // A leg that moves nowhere and drops nothing (boxed in by land, or a
                // pattern starting again) is an empty plan: wait one leg's time.
                let idle = legs.iter().all(|l| l.cells.is_empty() && (!l.deploy || on_board == 0));
                let legs = if idle { Vec::new() } else { legs };
                if fleet && k + 1 < to_plan.len() {
                    // The vehicles planned next plan around this one's leg.
                    let (cells, drop) = claims(at, on_board, &legs);
                    let fresh = if let Some(c) = drop {
                        // A drop changes the coverage term: the map is made again.
                        known.push(self.planned_drop(c));
                        reward = reward_map(&estimate, &post.variance, prior_var, &known, &cfg.coverage);
                        fleet_visit = visit.clone();
                        &claimed[..]
                    } else {
                        &[][..]
                    };
                    for &c in fresh.iter().chain(&cells) {
                        fleet_visit.visit_map(&g, &mut reward, c);
                    }
                    claimed.extend(cells);
                    vi = ValueIteration::new(g, &self.water, &reward, vi_params);
                }
                plans.push((asv, legs));
            }
            for (asv, legs) in plans {
                self.send_plan(asv, legs, out);
            }
        } else if all_done && !self.s.ended {
            // The ASVs have stopped; drifters sample on until the run ends.
            self.s.wake = Some(t_s + cfg.tail_update_s);
        }
        out.send(
            AgentId::Env,
            Body::Estimate(Box::new(EstimateMsg {
                t_s,
                mean_u: post.mean_u.clone(),
                mean_v: post.mean_v.clone(),
                samples: self.s.gp.samples() as u64,
                rows: self.s.gp.rows() as u64,
                decision: decision.into(),
                wall,
            })),
        );
        if self.s.ended {
            self.report(t_s, &post, out);
        }
    }

    fn report(&mut self, t_s: f64, post: &driftfleet_estimate::Posterior, out: &mut Outbox) {
        self.s.over = true;
        self.s.wake = None;
        let final_reward = reward_map(
            &post.mean_field(),
            &post.variance,
            self.cfg.gp.kernel.variance,
            &self.known_drifters(t_s),
            &self.cfg.coverage,
        );
        let report = Report::Planner {
            delivered: std::mem::take(&mut self.s.delivered),
            decisions: std::mem::take(&mut self.s.decisions),
            final_mean_u: post.mean_u.clone(),
            final_mean_v: post.mean_v.clone(),
            final_variance: post.variance.clone(),
            final_reward,
            samples: self.s.gp.samples() as u64,
            rows: self.s.gp.rows() as u64,
            predicted: self
                .s
                .drifters
                .iter()
                .filter_map(|(&n, d)| Some((n, d.predicted.clone()?.into_iter().map(xy).collect())))
                .collect(),
            tallies: self
                .s
                .drifters
                .iter()
                .map(|(&n, d)| DrifterTally {
                    drifter: n,
                    received: d.received,
                    newest: d.newest,
                })
                .collect(),
        };
        out.send(AgentId::Driver, Body::Report(Box::new(report)));
        // After its last estimate: the environment's record is complete.
        out.send(AgentId::Env, Body::Reported);
    }
}

/// A stage's wall time over the vehicles planned at one update.
fn sum_stage(total: Option<f64>, one: Option<f64>) -> Option<f64> {
    match (total, one) {
        (Some(a), Some(b)) => Some(a + b),
        (a, b) => a.or(b),
    }
}

/// What a plan of `legs` from `at` (with `on_board` drifters) claims: the cells it drives,
/// and where it drops its first drifter.
fn claims(at: Cell, on_board: u32, legs: &[Leg]) -> (Vec<Cell>, Option<Cell>) {
    let mut cells = Vec::new();
    let mut drop = None;
    let mut here = at;
    for l in legs {
        for &c in &l.cells {
            here = cell(c);
            cells.push(here);
        }
        if l.deploy && on_board > 0 && drop.is_none() {
            drop = Some(here);
        }
    }
    (cells, drop)
}

impl Agent for PlannerAgent {
    fn id(&self) -> AgentId {
        AgentId::Planner
    }

    fn rejoin(&mut self, t_s: f64, out: &mut Outbox) {
        // The run is under way: no start manoeuvre; the state comes back from the ASV
        // (its samples, plan and drops, then its report, which is answered with a plan)
        // and from what the drifters still hold.
        self.s.start_legs.clear();
        self.s.rejoined_s = Some(t_s);
        for n in self.cfg.asv_ids() {
            self.ask_resync(AgentId::Asv(n), out);
        }
        if self.cfg.comms.store_and_forward {
            for n in self.cfg.drifter_ids() {
                self.s.resyncing.insert(n);
                self.ask_resync(AgentId::Drifter(n), out);
            }
        }
    }

    fn start(&mut self, out: &mut Outbox) {
        let mut plan_now = false;
        for n in self.cfg.asv_ids() {
            let legs = self.s.start_legs.remove(&n).unwrap_or_default();
            if legs.is_empty() {
                // The lawnmower plans from the start cell's sample, at once.
                if let Some(v) = self.s.vehicles.get_mut(&n) {
                    v.awaiting = true;
                }
                plan_now = true;
            } else {
                // The start manoeuvre is planned without an update; its report is
                // answered by the first one.
                self.send_plan(n, legs, out);
            }
        }
        if plan_now {
            self.s.update_due = true;
            out.settle();
        }
    }

    fn handle(&mut self, t_s: f64, msg: &Envelope, out: &mut Outbox) {
        if self.s.over || self.s.failed {
            return;
        }
        match &msg.body {
            Body::Received { from, msg: radio } => match (from, radio) {
                (AgentId::Asv(n), Radio::AsvSample { sample: m }) => {
                    self.s.asv_pending.push(m.sample());
                    self.s.delivered.push((t_s, SampleSource::Asv(*n), *m));
                    // Sampled: no longer a cell it has yet to drive.
                    if let (Some(v), Some(c)) =
                        (self.s.vehicles.get_mut(n), self.grid.cell_of(Point::new(m.x_m, m.y_m)))
                        && let Some(k) = v.claimed.iter().position(|&x| x == c)
                    {
                        v.claimed.remove(k);
                    }
                }
                (AgentId::Asv(n), Radio::LegDone { .. }) => self.leg_done(*n, radio, out),
                (AgentId::Asv(n), Radio::AsvHistory { .. }) => self.asv_history(*n, t_s, radio),
                (AgentId::Drifter(_), Radio::DrifterSamples { .. }) => self.receive_drifter(t_s, radio, out),
                (AgentId::Drifter(_), Radio::DrifterEnded { drifter, .. }) => {
                    self.s.drifters.entry(*drifter).or_default().ended = true;
                }
                _ => {}
            },
            Body::EndRun => {
                self.s.ended = true;
                self.s.update_due = true;
                self.s.wake = None;
                out.settle();
            }
            _ => {}
        }
    }

    fn wake(&mut self, _t_s: f64, out: &mut Outbox) {
        self.s.wake = None;
        self.s.update_due = true;
        out.settle();
    }

    fn settle(&mut self, t_s: f64, out: &mut Outbox) {
        if self.s.over || self.s.failed {
            return;
        }
        // The end of the run right after an update at the same instant, with nothing new
        // since, adds no update of its own.
        let nothing_new =
            self.s.last_update_s == Some(t_s) && self.s.asv_pending.is_empty() && self.s.drifter_pending.is_empty();
        if self.s.update_due && !(self.s.ended && nothing_new) {
            self.s.update_due = false;
            self.update(t_s, out);
        } else if self.s.ended {
            self.s.update_due = false;
            let post = self.s.gp.posterior();
            self.report(t_s, &post, out);
        }
    }

    fn next_wake(&self) -> Option<f64> {
        self.s.wake
    }

    fn finished(&self) -> bool {
        self.s.over || self.s.failed
    }

    fn save(&self) -> Saving<'_> {
        Saving::Planner {
            state: &self.s,
            surveys: self.surveys.iter().map(|s| s.save()).collect(),
        }
    }

    fn load(&mut self, saved: Saved) -> Result<(), MissionError> {
        let Saved::Planner { state, surveys } = saved else {
            return Err(saved.mismatch(self.id()));
        };
        if surveys.len() != self.surveys.len() {
            return Err(MissionError::Load {
                agent: self.id().key(),
                reason: format!(
                    "its strategy's state for {} vehicles, in a fleet of {}",
                    surveys.len(),
                    self.surveys.len()
                ),
            });
        }
        let agent = self.id().key();
        for (k, (survey, saved)) in self.surveys.iter_mut().zip(&surveys).enumerate() {
            survey.load(saved).map_err(|reason| MissionError::Load {
                agent: agent.clone(),
                reason: format!("its strategy's state for ASV {k}: {reason}"),
            })?;
        }
        self.s = *state;
        Ok(())
    }
}
