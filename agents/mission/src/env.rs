//! The environment agent: owns the truth. It answers the ASV's sensor with the true current
//! in the cell it entered, puts released drifters in the water and steps their bodies one
//! fix period at a time under the true field with slip and diffusion (`TrackState`, so a
//! body's position at t is computed at t), is the radio medium that applies each link's
//! model from the true positions at the send time, scores every estimate the planner
//! makes against the truth, and ends the run when the ASV has stopped and every body has
//! (and drained). At the end it sends the driver its record of the world and the medium
//! (`Report::Env`), once the planner's last estimate is scored; the driver makes the
//! results of it and the other agents' reports (`crate::assembly`).

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use driftfleet_ocean::{Advection, FlowField, Point, Scheme, TrackState};
use driftfleet_plan::value_iteration::travel_time_s;
use serde::{Deserialize, Serialize};

use crate::agent::{Agent, Outbox, Saved, Saving};
use crate::link::{Link, LinkReport};
use crate::msg::{Body, Envelope, EstimateMsg, Radio, Xy};
use crate::report::{DrifterFixes, PlannerScore, Report, cell, point, xy};
use crate::streams::Stream;
use crate::{
    MissionConfig, MissionError, Outage, PlannerSite, Planning, StageTimes, UpdateMetrics, Vehicle, decision_name,
    rmse_of,
};
use driftfleet_wire::AgentId;

/// A drifter's body in the water.
#[derive(Serialize, Deserialize)]
struct DrifterBody {
    drifter: u32,
    released_s: f64,
    state: TrackState,
    /// Where it is now (its latest fix), and its next fix, one step ahead so that the fix
    /// that is its last is known as such when it is taken.
    at: Point,
    next: Option<(f64, Point)>,
    fixes: Vec<(f64, Point)>,
    /// Stopped (left the region, stranded, life over) or its device lost.
    ended: bool,
}

impl DrifterBody {
    /// When it ended: the time of its last fix (a body always has its first).
    fn ended_at_s(&self) -> Option<f64> {
        self.fixes.last().map(|f| f.0).filter(|_| self.ended)
    }
}

/// How long the survey's end waits, after a drifter's body stops, for its store to drain
/// (its device says so with `Drained`): a drifter stranded out of range would otherwise
/// hold the run open for ever. Simulated seconds.
pub const DRAIN_S: f64 = 600.0;

pub struct EnvAgent {
    cfg: MissionConfig,
    truth: Arc<FlowField>,
    drifters: Vec<u32>,
    vehicles: Vec<Vehicle>,
    /// Everything else: what it was told made it so ([`Agent::save`] keeps it).
    s: EnvState,
}

/// The environment's state beyond its settings and the truth.
#[derive(Serialize, Deserialize)]
pub struct EnvState {
    links: BTreeMap<(AgentId, AgentId), Link>,
    bodies: Vec<DrifterBody>,
    /// Each ASV's true state, by index.
    asvs: BTreeMap<u32, AsvTruth>,
    lost: Vec<AgentId>,
    outages: Vec<Outage>,
    /// When the planner was last heard from (what its outage starts at when nobody
    /// announced it: only the planner rejoins).
    planner_heard_s: Option<f64>,
    failure: Option<(AgentId, String)>,
    /// Drifters whose devices have said they hold nothing more to send.
    drained: BTreeSet<u32>,
    /// Planners on board whose samples are all in the other planners' hands, as they last
    /// said; and since when the survey's end has waited for the rest of them.
    synced: BTreeSet<AgentId>,
    sync_wait_s: Option<f64>,
    updates: Vec<UpdateMetrics>,
    end_at: Option<f64>,
    ended_s: Option<f64>,
    now_s: f64,
    /// The planners that have said `Reported` (or are lost): their last estimates are
    /// scored.
    planners_done: BTreeSet<AgentId>,
    /// Every estimate of every planner, scored, when each vehicle plans on board.
    planner_scores: Vec<PlannerScore>,
    /// The record has gone to the driver: the environment's part is done.
    reported: bool,
    /// The newest sample number each drifter has put on the air, delivered or not (the
    /// medium hears every attempt): what is known of a drifter whose process is lost.
    announced: BTreeMap<u32, u64>,
    /// Real drifters as the medium has heard them: when first, and every fix reported.
    heard: BTreeMap<u32, (f64, Vec<(f64, Point)>)>,
}

/// Where an ASV truly is, how far it has driven, and whether its time is over.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct AsvTruth {
    cell: (usize, usize),
    distance_m: f64,
    path: Vec<Point>,
    stopped: bool,
}

impl EnvAgent {
    pub fn new(truth: Arc<FlowField>, cfg: &MissionConfig) -> Self {
        let g = *truth.grid();
        let vehicles = cfg.vehicles_on(&g);
        Self {
            cfg: cfg.clone(),
            drifters: cfg.drifter_ids(),
            s: EnvState {
                links: BTreeMap::new(),
                bodies: Vec::new(),
                asvs: vehicles
                    .iter()
                    .map(|v| {
                        let truth = AsvTruth {
                            cell: v.start,
                            distance_m: 0.0,
                            path: vec![g.cell_centre(v.start.0, v.start.1)],
                            stopped: false,
                        };
                        (v.index, truth)
                    })
                    .collect(),
                lost: Vec::new(),
                outages: Vec::new(),
                planner_heard_s: None,
                failure: None,
                drained: BTreeSet::new(),
                synced: BTreeSet::new(),
                sync_wait_s: None,
                updates: Vec::new(),
                end_at: None,
                ended_s: None,
                now_s: 0.0,
                planners_done: BTreeSet::new(),
                planner_scores: Vec::new(),
                reported: false,
                announced: BTreeMap::new(),
                heard: BTreeMap::new(),
            },
            truth,
            vehicles,
        }
    }

    fn asv_position(&self, n: u32) -> Point {
        let c = self.s.asvs.get(&n).map_or((0, 0), |a| a.cell);
        self.truth.grid().cell_centre(c.0, c.1)
    }

    /// Where an agent's radio is now (the truth, which only the medium sees).
    fn position(&self, a: AgentId) -> Point {
        match a {
            AgentId::Drifter(n) => self
                .s
                .bodies
                .iter()
                .find(|b| b.drifter == n)
                // Not yet in the water: on board the ASV that carries it.
                .map_or_else(|| self.asv_position(self.cfg.carrier(n).unwrap_or(0)), |b| b.at),
            AgentId::Planner(k) => match (self.cfg.comms.planning, self.cfg.comms.planner_site) {
                (Planning::OnBoard, _) => self.asv_position(k),
                (Planning::Fleet, PlannerSite::Asv) => self.asv_position(0),
                (Planning::Fleet, PlannerSite::Shore { x_m, y_m }) => Point::new(x_m, y_m),
            },
            AgentId::Asv(n) => self.asv_position(n),
            AgentId::Driver | AgentId::Env => self.asv_position(0),
        }
    }

    /// Whether an agent's radio is on a vehicle (an ASV, or a planner on board one): a link
    /// between two of them is a vehicle link.
    fn is_vehicle(&self, a: AgentId) -> bool {
        match a {
            AgentId::Asv(_) => true,
            AgentId::Planner(_) => {
                self.cfg.comms.planning == Planning::OnBoard || self.cfg.comms.planner_site == PlannerSite::Asv
            }
            _ => false,
        }
    }

    fn release(&mut self, t_s: f64, drifter: u32, at: Xy, out: &mut Outbox) {
        if self.s.bodies.iter().any(|b| b.drifter == drifter) || !self.drifters.contains(&drifter) {
            return;
        }
        if self.cfg.is_external(drifter) {
            // A real drifter has no simulated body: its device passes the order on.
            out.send(AgentId::Drifter(drifter), Body::Deploy { at });
            return;
        }
        let cfg = &self.cfg;
        let Ok(adv) = Advection::new(Scheme::Rk4, cfg.fix_period_s, cfg.drifter_life_s) else {
            return;
        };
        let mut state = TrackState::drifter(point(at), adv, &cfg.physics, Stream::Body(drifter).seed(cfg.seed));
        let Some(first) = state.step(&self.truth) else {
            return;
        };
        let mut body = DrifterBody {
            drifter,
            released_s: t_s,
            state,
            at: first.p,
            next: None,
            fixes: Vec::new(),
            ended: false,
        };
        let lost = self.s.lost.contains(&AgentId::Drifter(drifter));
        Self::fix(&self.truth, &mut body, t_s, lost, out);
        self.s.bodies.push(body);
    }

    /// Takes body `b`'s fix at `t_s` (it is at `b.at`), looks one step ahead and tells
    /// the drifter's device, unless it is lost.
    fn fix(truth: &FlowField, b: &mut DrifterBody, t_s: f64, lost: bool, out: &mut Outbox) {
        b.fixes.push((t_s, b.at));
        b.next = b
            .state
            .step(truth)
            .filter(|p| p.afloat)
            .map(|p| (b.released_s + p.t_s, p.p));
        let last = b.next.is_none();
        if !lost {
            out.send(AgentId::Drifter(b.drifter), Body::Position { at: xy(b.at), last });
        }
        b.ended = last || lost;
    }

    /// Ends the survey when the ASV has stopped and every body has; the radio drains for
    /// the longest delay a link can give first.
    ///
    /// The end is announced when its instant has settled, so that what the last fix sent
    /// is through first.
    fn check_end(&mut self, t_s: f64, out: &mut Outbox) {
        if self.s.ended_s.is_some() {
            return;
        }
        let failed = self.s.failure.is_some();
        let bodies_done =
            self.s.asvs.values().all(|a| a.stopped) && self.s.bodies.iter().all(|b| b.ended && self.waited_for(b, t_s));
        if self.s.end_at.is_none() && (failed || (bodies_done && self.planners_synced(t_s))) {
            let l = self.cfg.comms.link;
            let drain = if failed { 0.0 } else { l.latency_s + l.jitter_s };
            self.s.end_at = Some(t_s + drain);
        }
        if self.s.end_at.is_some_and(|end| end <= t_s) {
            out.settle();
        }
    }

    /// Whether the end need wait no longer for the planners on board: each has said all it
    /// made is in the others' hands, is lost, or they have had [`DRAIN_S`] since
    /// everything else was over (a vehicle out of every other's range for good).
    fn planners_synced(&mut self, t_s: f64) -> bool {
        if self.cfg.comms.planning != Planning::OnBoard {
            return true;
        }
        let from = *self.s.sync_wait_s.get_or_insert(t_s);
        t_s >= from + DRAIN_S
            || self
                .cfg
                .planner_ids()
                .iter()
                .all(|p| self.s.synced.contains(p) || self.s.lost.contains(p))
    }

    /// Whether the end need wait no longer for ended body `b`'s device: it has drained, it
    /// is lost, or it has had [`DRAIN_S`] since its body stopped.
    fn waited_for(&self, b: &DrifterBody, t_s: f64) -> bool {
        self.s.drained.contains(&b.drifter)
            || self.s.lost.contains(&AgentId::Drifter(b.drifter))
            || b.ended_at_s().is_none_or(|s| t_s >= s + DRAIN_S)
    }

    fn live_agents(&self) -> Vec<AgentId> {
        let mut all = self.cfg.planner_ids();
        all.extend(self.cfg.asv_ids().map(AgentId::Asv));
        all.extend(self.drifters.iter().map(|&n| AgentId::Drifter(n)));
        all.retain(|a| !self.s.lost.contains(a));
        all
    }

    fn estimate(&mut self, t_s: f64, e: &EstimateMsg) {
        let deployed = self.s.bodies.iter().filter(|b| b.released_s <= t_s).count() + self.s.heard.len();
        let active = self.s.bodies.iter().filter(|b| !b.ended).count()
            + self
                .s
                .heard
                .keys()
                .filter(|n| !self.s.lost.contains(&AgentId::Drifter(**n)))
                .count();
        let decision = decision_name(&e.decision);
        self.s.updates.push(UpdateMetrics {
            t_s,
            rmse: rmse_of(&self.truth, &e.mean_u, &e.mean_v),
            samples: e.samples as usize,
            rows: e.rows as usize,
            drifters_deployed: deployed,
            drifters_active: active,
            asv_distance_m: self.s.asvs.values().map(|a| a.distance_m).sum(),
            decision,
            wall: StageTimes {
                assimilate_s: e.wall[0].unwrap_or(0.0),
                reward_s: e.wall[1],
                proposals_s: e.wall[2],
                decision_s: e.wall[3],
            },
        });
    }

    /// Sends the driver the record once the survey is over and the planner's last estimate
    /// is scored (at once after a failure, or when the planner is lost). Called from
    /// `settle`, so that every message due at the instant is handled first (a planner's
    /// last estimate due beside the notice that its process went).
    fn try_report(&mut self, out: &mut Outbox) {
        let planner_done = self
            .cfg
            .planner_ids()
            .iter()
            .all(|p| self.s.planners_done.contains(p) || self.s.lost.contains(p));
        if self.s.ended_s.is_none() || self.s.reported || !(planner_done || self.s.failure.is_some()) {
            return;
        }
        self.s.reported = true;
        // Simulated bodies and real drifters heard from, in id order.
        let mut runs: BTreeMap<u32, (f64, Vec<(f64, Point)>)> = std::mem::take(&mut self.s.bodies)
            .into_iter()
            .map(|b| (b.drifter, (b.released_s, b.fixes)))
            .collect();
        runs.extend(std::mem::take(&mut self.s.heard));
        let report = Report::Env {
            runs: runs
                .into_iter()
                .map(|(drifter, (released_s, fixes))| DrifterFixes {
                    drifter,
                    released_s,
                    fixes: fixes.into_iter().map(|(t, p)| (t, xy(p))).collect(),
                })
                .collect(),
            links: self
                .s
                .links
                .iter()
                .map(|(&(from, to), l)| LinkReport {
                    from,
                    to,
                    counters: l.counters,
                })
                .collect(),
            asv_paths: self
                .s
                .asvs
                .values_mut()
                .map(|a| std::mem::take(&mut a.path).into_iter().map(xy).collect())
                .collect(),
            updates: std::mem::take(&mut self.s.updates),
            announced: std::mem::take(&mut self.s.announced).into_iter().collect(),
            lost: std::mem::take(&mut self.s.lost),
            outages: std::mem::take(&mut self.s.outages),
            end_s: self.s.ended_s.unwrap_or(0.0),
            failure: self.s.failure.take(),
            planner_scores: std::mem::take(&mut self.s.planner_scores),
        };
        out.send(AgentId::Driver, Body::Report(Box::new(report)));
    }
}

impl Agent for EnvAgent {
    fn id(&self) -> AgentId {
        AgentId::Env
    }

    fn start(&mut self, _out: &mut Outbox) {
        // With no drifters to wait for, the run ends when the ASV stops.
    }

    fn handle(&mut self, t_s: f64, msg: &Envelope, out: &mut Outbox) {
        if self.s.reported {
            return;
        }
        self.s.now_s = t_s;
        if msg.from == AgentId::Planner(0) && !matches!(msg.body, Body::AgentBack { .. }) {
            self.s.planner_heard_s = Some(t_s);
        }
        match &msg.body {
            Body::Arrived { cell: c } => {
                let g = *self.truth.grid();
                let to = cell(*c);
                let AgentId::Asv(n) = msg.from else {
                    return;
                };
                let Some(speed_mps) = self.vehicles.get(n as usize).map(|v| v.speed_mps) else {
                    return;
                };
                let Some(asv) = self.s.asvs.get_mut(&n) else {
                    return;
                };
                if to.0 >= g.cols || to.1 >= g.rows {
                    return;
                }
                // The start cell is reported where the ASV already is: no move.
                let start = t_s == 0.0 && to == asv.cell && asv.path.len() == 1;
                if !start {
                    let dt = travel_time_s(&g, asv.cell, &[to], speed_mps);
                    asv.distance_m += dt * speed_mps;
                    asv.path.push(g.cell_centre(to.0, to.1));
                }
                asv.cell = to;
                let k = g.index(to.0, to.1);
                out.send(
                    msg.from,
                    Body::Reading {
                        cell: *c,
                        u_mps: self.truth.u_mps()[k],
                        v_mps: self.truth.v_mps()[k],
                    },
                );
            }
            Body::Release { drifter, at } => self.release(t_s, *drifter, *at, out),
            Body::Stopped => {
                if let AgentId::Asv(n) = msg.from
                    && let Some(a) = self.s.asvs.get_mut(&n)
                {
                    a.stopped = true;
                }
                self.check_end(t_s, out);
            }
            Body::Transmit { to, msg: radio } => {
                if self.s.ended_s.is_some() {
                    return;
                }
                let (from, to) = (msg.from, *to);
                if let Radio::DrifterSamples {
                    drifter,
                    newest,
                    last_fix,
                    fix_s,
                    released_s,
                    ..
                } = radio
                {
                    let a = self.s.announced.entry(*drifter).or_default();
                    *a = (*a).max(*newest);
                    if self.cfg.is_external(*drifter) {
                        let (_, fixes) = self.s.heard.entry(*drifter).or_insert((*released_s, Vec::new()));
                        if fixes.last().is_none_or(|(t, _)| fix_s > t) {
                            fixes.push((*fix_s, point(*last_fix)));
                        }
                    }
                }
                let external = |a: AgentId| matches!(a, AgentId::Drifter(n) if self.cfg.is_external(n));
                if external(from) || external(to) {
                    // A real drifter's radio is the real network, already crossed.
                    out.send_at(
                        to,
                        Body::Received {
                            from,
                            msg: radio.clone(),
                        },
                        t_s,
                    );
                    return;
                }
                let distance = self.position(from).distance_m(self.position(to));
                let seed = self.cfg.seed;
                let config = if self.is_vehicle(from) && self.is_vehicle(to) {
                    self.cfg.comms.vehicle_link()
                } else {
                    self.cfg.comms.link
                };
                let link = self
                    .s
                    .links
                    .entry((from, to))
                    .or_insert_with(|| Link::new(config, Stream::Link { from, to }.seed(seed)));
                if let Ok(at) = link.transmit(t_s, distance) {
                    out.send_at(
                        to,
                        Body::Received {
                            from,
                            msg: radio.clone(),
                        },
                        at,
                    );
                }
            }
            Body::Estimate(e) => {
                if self.cfg.comms.planning == Planning::OnBoard
                    && let AgentId::Planner(k) = msg.from
                {
                    self.s.planner_scores.push(PlannerScore {
                        planner: k,
                        t_s,
                        rmse: rmse_of(&self.truth, &e.mean_u, &e.mean_v),
                        samples: e.samples,
                    });
                }
                if msg.from == AgentId::Planner(0) {
                    self.estimate(t_s, e);
                }
            }
            Body::Synced { synced } => {
                if *synced {
                    self.s.synced.insert(msg.from);
                } else {
                    self.s.synced.remove(&msg.from);
                }
                self.check_end(t_s, out);
            }
            Body::Drained => {
                if let AgentId::Drifter(n) = msg.from {
                    self.s.drained.insert(n);
                    self.check_end(t_s, out);
                }
            }
            Body::Reported if matches!(msg.from, AgentId::Planner(_)) => {
                self.s.planners_done.insert(msg.from);
                out.settle();
            }
            Body::Failed { reason } => {
                if self.s.failure.is_none() {
                    self.s.failure = Some((msg.from, reason.clone()));
                }
                self.check_end(t_s, out);
                // A failure after the end (the planner's last update): report it.
                out.settle();
            }
            // After the end nobody is back: the outages are final (as the losses are).
            Body::AgentBack { .. } if self.s.ended_s.is_some() => {}
            Body::AgentBack { agent } => {
                self.s.lost.retain(|a| a != agent);
                match self
                    .s
                    .outages
                    .iter_mut()
                    .rev()
                    .find(|o| o.agent == agent.key() && o.back_s.is_none())
                {
                    Some(o) => o.back_s = Some(t_s),
                    // Back before anyone called it lost (a realtime planner started again
                    // within LOST_AFTER): gone since it was last heard.
                    None => self.s.outages.push(Outage {
                        agent: agent.key(),
                        lost_s: self
                            .s
                            .planner_heard_s
                            .filter(|_| *agent == AgentId::Planner(0))
                            .unwrap_or(t_s),
                        back_s: Some(t_s),
                    }),
                }
            }
            Body::AgentLost { agent } => {
                // After the end, whether an agent did its part is for its report to the
                // driver to say: here a lost planner only ends the wait for its last
                // estimate.
                if self.s.ended_s.is_some() {
                    if matches!(agent, AgentId::Planner(_)) {
                        self.s.planners_done.insert(*agent);
                        out.settle();
                    }
                    return;
                }
                if !self.s.lost.contains(agent) {
                    self.s.lost.push(*agent);
                    self.s.outages.push(Outage {
                        agent: agent.key(),
                        lost_s: t_s,
                        back_s: None,
                    });
                }
                match agent {
                    AgentId::Drifter(n) => {
                        if let Some(b) = self.s.bodies.iter_mut().find(|b| b.drifter == *n) {
                            b.ended = true;
                            b.next = None;
                        }
                    }
                    AgentId::Asv(n) => {
                        if let Some(a) = self.s.asvs.get_mut(n) {
                            a.stopped = true;
                        }
                    }
                    _ => {}
                }
                self.check_end(t_s, out);
            }
            _ => {}
        }
    }

    fn wake(&mut self, t_s: f64, out: &mut Outbox) {
        self.s.now_s = t_s;
        for k in 0..self.s.bodies.len() {
            let b = &mut self.s.bodies[k];
            if let Some((next_s, p)) = b.next
                && next_s <= t_s
            {
                b.at = p;
                let lost = self.s.lost.contains(&AgentId::Drifter(b.drifter));
                Self::fix(&self.truth, b, next_s, lost, out);
            }
        }
        self.check_end(t_s, out);
    }

    fn settle(&mut self, t_s: f64, out: &mut Outbox) {
        if let Some(end) = self.s.end_at
            && end <= t_s
        {
            self.s.end_at = None;
            self.s.ended_s = Some(t_s);
            for a in self.live_agents() {
                out.send(a, Body::EndRun);
            }
        }
        self.try_report(out);
    }

    fn next_wake(&self) -> Option<f64> {
        // The instants an undrained device's wait runs out, while the end is not yet due.
        let drain_ends = self
            .s
            .bodies
            .iter()
            .filter(|b| self.s.end_at.is_none() && !self.waited_for(b, self.s.now_s))
            .filter_map(|b| b.ended_at_s().map(|s| s + DRAIN_S));
        self.s
            .bodies
            .iter()
            .filter_map(|b| b.next.map(|n| n.0))
            .chain(drain_ends)
            // An end due now waits for the settle, not a wake-up.
            .chain(self.s.end_at.filter(|&end| end > self.s.now_s))
            // The bound on the wait for planners on board to be in sync.
            .chain(
                self.s
                    .sync_wait_s
                    .map(|s| s + DRAIN_S)
                    .filter(|&w| self.s.end_at.is_none() && self.s.ended_s.is_none() && w > self.s.now_s),
            )
            .reduce(f64::min)
    }

    fn finished(&self) -> bool {
        self.s.reported
    }

    fn save(&self) -> Saving<'_> {
        Saving::Env(&self.s)
    }

    fn load(&mut self, saved: Saved) -> Result<(), MissionError> {
        let Saved::Env(state) = saved else {
            return Err(saved.mismatch(self.id()));
        };
        self.s = *state;
        Ok(())
    }
}
