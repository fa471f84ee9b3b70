//! The planner agent: assimilates every sample that reaches it into the GP, and at each
//! update (a plan driven, a tail period after the ASV has stopped, the end of the run)
//! plans the next leg by value iteration and decides whether to detour and drop a drifter
//! (SPEC §6–§8). It acknowledges drifter samples, predicts each released drifter's track,
//! and reports its estimate to the environment for scoring. An update runs when its
//! instant has settled, so it sees every message due by then.

use std::collections::{BTreeMap, BTreeSet};

use driftfleet_estimate::{Gp, Sample, Statistics};
use driftfleet_ocean::{FlowField, Grid, Point};
use driftfleet_plan::reward::{KnownDrifter, reward_map};
use driftfleet_plan::{Cell, ExactDrop, PosteriorCovariance, ValueIteration, VarianceDrop, ViParams, VisitModel};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::{Agent, Outbox, Saved, Saving};
use crate::msg::{
    Announced, Body, Envelope, EstimateMsg, HeardDrifter, Increment, Leg, Payload, Radio, SampleMsg, ShareMsg,
    SharedSample,
};
use crate::report::{DecisionReport, DrifterTally, Report, cell, cell32, point, xy};
use crate::strategy::{Survey, Update};
use crate::streams::Stream;
use crate::{LookAhead, MissionConfig, MissionError, Planning, SampleSource, Vehicle, predicted_track};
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
    /// Its id: planner 0 plans for the fleet; on board, planner k for ASV k alone.
    me: AgentId,
    /// On board: the vehicle it rides, and the other vehicles' planners it shares with.
    own: Option<u32>,
    peers: Vec<u32>,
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
    /// On board: what it shares with the other planners and what they share with it.
    sharing: Sharing,
}

/// A planner on board's part in sharing the fleet's samples (docs/fleet.md): its own
/// samples as numbered increments, kept for every peer until it acknowledges them; what
/// each peer has shared.
#[derive(Debug, Default, Serialize, Deserialize)]
struct Sharing {
    /// Own samples received since the last increment was cut (the next increment).
    fresh: Vec<SharedSample>,
    /// Every increment it has made, by number (re-sent to a peer until acknowledged).
    log: BTreeMap<u64, Payload>,
    /// Shared samples, and shared statistics, added at the next update.
    pending: Vec<Sample>,
    pending_statistics: Vec<Statistics>,
    peers: BTreeMap<u32, Peer>,
    added: u64,
    repeated: u64,
    /// Of its own increments, those it made as statistics (the fewer bytes).
    as_statistics: u64,
    /// When to say again what a peer has not acknowledged.
    wake: Option<f64>,
    /// A share is due at this instant's settle (to acknowledge what just came).
    due: bool,
    /// What it last told the environment ([`Body::Synced`]).
    synced: bool,
}

/// What a planner on board knows of another.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Peer {
    /// Its own increments the peer has acknowledged, through this number.
    acked: u64,
    /// The peer's increments added: every number through `through`, and those beyond.
    through: u64,
    beyond: BTreeSet<u64>,
    heard_s: Option<f64>,
    plan: Option<Announced>,
    drifters: BTreeMap<u32, HeardDrifter>,
}

/// Increments per share message, oldest first: the rest follow in the next.
const INCREMENTS_PER_SHARE: usize = 16;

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
    /// Planner `index`: the fleet's (0), or ASV `index`'s own when each plans on board.
    pub fn new(
        index: u32,
        grid: Grid,
        water: Vec<bool>,
        cfg: &MissionConfig,
        stopwatch: Stopwatch,
    ) -> Result<Self, MissionError> {
        // Kept batches: the planner's checkpoint saves its GP as them.
        let gp = Gp::new(grid, water.clone(), cfg.gp)?.keeping_batches();
        let own = (cfg.comms.planning == Planning::OnBoard).then_some(index);
        let peers: Vec<u32> = match own {
            Some(k) => cfg.asv_ids().filter(|&j| j != k).collect(),
            None => Vec::new(),
        };
        let fleet = cfg.vehicles_on(&grid);
        let surveys = fleet
            .iter()
            .map(|v| (cfg.strategy.info().build)(&grid, &water, cfg, v))
            .collect::<Result<Vec<_>, _>>()?;
        // On board it plans for its own vehicle only.
        let mine = |v: &&Vehicle| own.is_none_or(|k| v.index == k);
        let start_legs = fleet
            .iter()
            .zip(&surveys)
            .filter(|(v, _)| mine(v))
            .map(|(v, s)| (v.index, s.start_legs()))
            .collect();
        let vehicles = fleet
            .iter()
            .filter(mine)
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
            me: AgentId::Planner(index),
            own,
            cfg: cfg.clone(),
            grid,
            water,
            stopwatch,
            fleet,
            surveys,
            s: PlannerState {
                gp,
                rng: Stream::Planner(index).rng(cfg.seed),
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
                sharing: Sharing {
                    peers: peers.iter().map(|&j| (j, Peer::default())).collect(),
                    ..Sharing::default()
                },
            },
            peers,
        })
    }

    /// Asks `to` to send everything it holds again (this planner started again).
    fn ask_resync(&self, to: AgentId, out: &mut Outbox) {
        if let Some(incarnation_s) = self.s.rejoined_s {
            self.send_radio(to, Radio::Resync { incarnation_s }, out);
        }
    }

    fn send_radio(&self, to: AgentId, msg: Radio, out: &mut Outbox) {
        // The ASV it rides is on a wire; every other link is radio.
        let wired = matches!(to, AgentId::Asv(k) if self.cfg.wired(k) && self.cfg.planner_of_asv(k) == self.me);
        if wired {
            out.send(to, Body::Received { from: self.me, msg });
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
        let life = |released: f64| (released + self.cfg.drifter_life_s - t_s).max(0.0);
        let mut known: Vec<KnownDrifter> = self
            .s
            .drifters
            .values()
            .filter(|d| !d.ended)
            .filter_map(|d| {
                let (_, p) = d.last_fix?;
                let released = d.released_s?;
                Some(KnownDrifter {
                    last_fix: p,
                    remaining_life_s: life(released),
                })
            })
            .collect();
        // On board: the drifters the other planners hear, as they last said.
        let mut heard: BTreeMap<u32, HeardDrifter> = BTreeMap::new();
        for p in self.s.sharing.peers.values() {
            for (&n, d) in &p.drifters {
                if !self.s.drifters.contains_key(&n) && heard.get(&n).is_none_or(|h| h.fix_s < d.fix_s) {
                    heard.insert(n, *d);
                }
            }
        }
        known.extend(
            heard
                .values()
                .filter(|d| life(d.released_s) > 0.0)
                .map(|d| KnownDrifter {
                    last_fix: point(d.at),
                    remaining_life_s: life(d.released_s),
                }),
        );
        known
    }

    /// A sample its own vehicle took reached it: delivered, and on board the next
    /// increment's.
    fn own_sample(&mut self, t_s: f64, source: SampleSource, m: SampleMsg, out: &mut Outbox) {
        if let Some(k) = self.own {
            self.s.sharing.fresh.push(SharedSample { source, sample: m });
            // Once its vehicle is done, updates come only every `tail_update_s`: the
            // drifters' last samples are shared within `retry_s` instead, so that they
            // reach the others before the survey's end stops waiting (DRAIN_S).
            if self.s.vehicles.get(&k).is_some_and(|v| v.done) && self.s.sharing.wake.is_none() {
                self.s.sharing.wake = Some(t_s + self.cfg.comms.retry_s);
            }
            self.tell_synced(out);
        }
        self.s.delivered.push((t_s, source, m));
    }

    /// On board: tells the environment when whether all it has made is in every peer's
    /// hands changes (the survey's end waits for it).
    fn tell_synced(&mut self, out: &mut Outbox) {
        let Some(k) = self.own else {
            return;
        };
        let sh = &self.s.sharing;
        let last = sh.log.keys().next_back().copied().unwrap_or(0);
        let synced = self.s.vehicles.get(&k).is_some_and(|v| v.done)
            && sh.fresh.is_empty()
            && sh.peers.values().all(|p| p.acked >= last);
        if synced != sh.synced {
            self.s.sharing.synced = synced;
            out.send(AgentId::Env, Body::Synced { synced });
        }
    }

    /// Another planner's share: each increment it has not added goes to the next update
    /// (a repeat is counted and dropped); its acknowledgement, plan and drifters are
    /// taken as the newest it has said.
    fn receive_share(&mut self, t_s: f64, m: &ShareMsg, out: &mut Outbox) {
        let Some(peer) = self.s.sharing.peers.get_mut(&m.from) else {
            return;
        };
        peer.heard_s = Some(t_s);
        peer.acked = peer.acked.max(m.ack_through);
        if peer.plan.as_ref().is_none_or(|p| m.plan.plan >= p.plan) {
            peer.plan = Some(m.plan.clone());
        }
        for d in &m.drifters {
            if peer.drifters.get(&d.drifter).is_none_or(|h| h.fix_s <= d.fix_s) {
                peer.drifters.insert(d.drifter, *d);
            }
        }
        for inc in &m.increments {
            if inc.seq <= peer.through || !peer.beyond.insert(inc.seq) {
                self.s.sharing.repeated += 1;
                continue;
            }
            while peer.beyond.remove(&(peer.through + 1)) {
                peer.through += 1;
            }
            self.s.sharing.added += 1;
            match &inc.payload {
                Payload::Samples(samples) => self.s.sharing.pending.extend(samples.iter().map(|x| x.sample.sample())),
                Payload::Statistics(st) => self.s.sharing.pending_statistics.push((**st).clone()),
            }
        }
        if !m.increments.is_empty() {
            // Acknowledged at once, repeats too (the acknowledgement before may have been
            // lost): the sender says it again until it hears.
            self.s.sharing.due = true;
            out.settle();
        }
        self.tell_synced(out);
    }

    /// On board: every peer is sent what it has not acknowledged, with this vehicle's plan
    /// and drifters; at an update (`at_update`) its own samples since the last one become
    /// the next increment first. While its vehicle drives, increments are cut at updates
    /// only, so that one holds an update's samples and can go as their statistics when
    /// those are the fewer bytes; once it is done, at every share (the drifters' tail).
    fn share(&mut self, t_s: f64, at_update: bool, out: &mut Outbox) {
        let Some(k) = self.own else {
            return;
        };
        self.s.sharing.due = false;
        let done = self.s.vehicles.get(&k).is_some_and(|v| v.done);
        let fresh = if at_update || done {
            std::mem::take(&mut self.s.sharing.fresh)
        } else {
            Vec::new()
        };
        if !fresh.is_empty() {
            let seq = self.s.sharing.log.keys().next_back().map_or(1, |s| s + 1);
            let payload = self.fewer_bytes(fresh);
            self.s.sharing.as_statistics += u64::from(matches!(payload, Payload::Statistics(_)));
            self.s.sharing.log.insert(seq, payload);
        }
        let Some(v) = self.s.vehicles.get(&k) else {
            return;
        };
        let plan = Announced {
            plan: v.plan,
            at: cell32(v.at),
            cells: v.claimed.iter().map(|&c| cell32(c)).collect(),
            drop: v.drop.map(cell32),
            done: v.done,
        };
        let drifters: Vec<HeardDrifter> = self
            .s
            .drifters
            .iter()
            .filter(|(_, d)| !d.ended)
            .filter_map(|(&n, d)| {
                let (fix_s, p) = d.last_fix?;
                Some(HeardDrifter {
                    drifter: n,
                    released_s: d.released_s?,
                    fix_s,
                    at: xy(p),
                })
            })
            .collect();
        for &j in &self.peers {
            let Some(peer) = self.s.sharing.peers.get(&j) else {
                continue;
            };
            let increments = self
                .s
                .sharing
                .log
                .range(peer.acked + 1..)
                .take(INCREMENTS_PER_SHARE)
                .map(|(&seq, payload)| Increment {
                    seq,
                    payload: payload.clone(),
                })
                .collect();
            let msg = ShareMsg {
                from: k,
                increments,
                ack_through: peer.through,
                plan: plan.clone(),
                drifters: drifters.clone(),
            };
            out.send(
                AgentId::Env,
                Body::Transmit {
                    to: AgentId::Planner(j),
                    msg: Radio::Share(Box::new(msg)),
                },
            );
        }
        let last = self.s.sharing.log.keys().next_back().copied().unwrap_or(0);
        let unacked = self.s.sharing.peers.values().any(|p| p.acked < last);
        self.s.sharing.wake = unacked.then_some(t_s + self.cfg.comms.retry_s);
        self.tell_synced(out);
    }

    /// An increment of `fresh` samples as whichever is the fewer bytes on the radio: the
    /// samples, or their statistics on the spectral basis (docs/fleet.md: the statistics
    /// pay from a few thousand samples; either way the receiver rebuilds its posterior).
    fn fewer_bytes(&self, fresh: Vec<SharedSample>) -> Payload {
        let batch: Vec<Sample> = fresh.iter().map(|x| x.sample.sample()).collect();
        let samples = Payload::Samples(fresh);
        // Every sum of the statistics takes at least a byte: below that many bytes the
        // samples win without the statistics being made (with any path observation among
        // them, always: the path Gram alone is m(m+1)/2 sums).
        let Some(floor) = self.s.gp.information().map(|i| i.sums_for(&batch)) else {
            return samples;
        };
        if samples.wire_bytes() <= floor {
            return samples;
        }
        match self.s.gp.statistics_of(&batch) {
            Ok(Some(st)) => {
                let statistics = Payload::Statistics(Box::new(st));
                if statistics.wire_bytes() < samples.wire_bytes() {
                    statistics
                } else {
                    samples
                }
            }
            // A sample the statistics cannot hold travels as it is (the receiver's model
            // refuses it as this one's did).
            _ => samples,
        }
    }

    /// On board: the cells the other vehicles have announced they will drive and the
    /// drops they are on the way to, from planners heard within the silence limit (one
    /// not heard for longer is planned as if its vehicle were not there).
    fn peer_claims(&self, t_s: f64) -> (Vec<Cell>, Vec<KnownDrifter>) {
        let mut cells = Vec::new();
        let mut drops = Vec::new();
        for p in self.s.sharing.peers.values() {
            let (Some(heard), Some(plan)) = (p.heard_s, &p.plan) else {
                continue;
            };
            if plan.done || t_s - heard > self.cfg.comms.silence_s {
                continue;
            }
            cells.extend(plan.cells.iter().map(|&c| cell(c)));
            drops.extend(plan.drop.map(|c| self.planned_drop(cell(c))));
        }
        (cells, drops)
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
        let mut new = Vec::new();
        for s in samples {
            if s.seq <= d.through || !d.beyond.insert(s.seq) {
                continue;
            }
            while d.beyond.remove(&(d.through + 1)) {
                d.through += 1;
            }
            d.received += 1;
            self.s.drifter_pending.insert((*drifter, s.seq), s.sample.sample());
            new.push(s.sample);
        }
        for m in new {
            self.own_sample(t_s, SampleSource::Drifter(*drifter), m, out);
        }
        self.tell_synced(out);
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
            if self.own.is_some() {
                self.s.sharing.fresh.push(SharedSample {
                    source: SampleSource::Asv(asv),
                    sample: *m,
                });
            }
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
        self.s.sharing.wake = None;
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
        batch.extend(std::mem::take(&mut self.s.sharing.pending));
        for st in std::mem::take(&mut self.s.sharing.pending_statistics) {
            if let Err(e) = self.s.gp.merge_statistics(&st) {
                return self.fail(format!("statistics another planner shared: {e}"), out);
            }
        }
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
            if self.own.is_some() {
                let (cells, drops) = self.peer_claims(t_s);
                claimed.extend(cells);
                known.extend(drops);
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
            self.share(t_s, true, out);
        } else {
            self.share(t_s, true, out);
            if all_done && !self.s.ended {
                // The ASVs have stopped; drifters sample on until the run ends.
                self.s.wake = Some(t_s + cfg.tail_update_s);
            }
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
        self.s.sharing.wake = None;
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
            statistics_digest: self.s.gp.information().map(|i| i.digest()),
            increments_added: self.s.sharing.added,
            increments_repeated: self.s.sharing.repeated,
            increments_as_statistics: self.s.sharing.as_statistics,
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
        self.me
    }

    fn rejoin(&mut self, t_s: f64, out: &mut Outbox) {
        // The run is under way: no start manoeuvre; the state comes back from the ASV
        // (its samples, plan and drops, then its report, which is answered with a plan)
        // and from what the drifters still hold.
        self.s.start_legs.clear();
        self.s.rejoined_s = Some(t_s);
        let asvs: Vec<u32> = self.s.vehicles.keys().copied().collect();
        for n in asvs {
            self.ask_resync(AgentId::Asv(n), out);
        }
        if self.cfg.comms.store_and_forward {
            for n in self.cfg.drifter_ids() {
                if self.cfg.planner_of_drifter(n) != self.me {
                    continue;
                }
                self.s.resyncing.insert(n);
                self.ask_resync(AgentId::Drifter(n), out);
            }
        }
    }

    fn start(&mut self, out: &mut Outbox) {
        let mut plan_now = false;
        let asvs: Vec<u32> = self.s.vehicles.keys().copied().collect();
        for n in asvs {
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
                    self.own_sample(t_s, SampleSource::Asv(*n), *m, out);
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
                (AgentId::Planner(_), Radio::Share(share)) => self.receive_share(t_s, share, out),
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

    fn wake(&mut self, t_s: f64, out: &mut Outbox) {
        if self.s.wake.is_some_and(|w| w <= t_s) {
            self.s.wake = None;
            self.s.update_due = true;
            out.settle();
        }
        if self.s.sharing.wake.is_some_and(|w| w <= t_s) {
            // Say again what a peer has not acknowledged.
            self.s.sharing.wake = None;
            self.s.sharing.due = true;
            out.settle();
        }
    }

    fn settle(&mut self, t_s: f64, out: &mut Outbox) {
        if self.s.over || self.s.failed {
            return;
        }
        // The end of the run right after an update at the same instant, with nothing new
        // since, adds no update of its own.
        let nothing_new = self.s.last_update_s == Some(t_s)
            && self.s.asv_pending.is_empty()
            && self.s.drifter_pending.is_empty()
            && self.s.sharing.pending.is_empty()
            && self.s.sharing.pending_statistics.is_empty();
        if self.s.update_due && !(self.s.ended && nothing_new) {
            self.s.update_due = false;
            self.update(t_s, out);
        } else if self.s.ended {
            self.s.update_due = false;
            let post = self.s.gp.posterior();
            self.report(t_s, &post, out);
        } else if self.s.sharing.due {
            self.share(t_s, false, out);
        }
    }

    fn next_wake(&self) -> Option<f64> {
        match (self.s.wake, self.s.sharing.wake) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        }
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
