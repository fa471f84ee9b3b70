//! The drifter agent: the device on a drifter's body. It takes a GPS fix whenever the
//! environment reports its body's position (one fix period apart), derives flow samples
//! from its fixes (`FixSampler`, the one place fixes become samples), keeps them in a
//! bounded store with sequence numbers, and sends the planner what the planner has not
//! acknowledged (store and forward) whenever it has a fix to report.
//!
//! A real drifter's device is the same agent: its fixes come from outside through the
//! gate (`crate::external`) instead of from a simulated body, already carrying their GPS
//! error and their own accuracy, and it is in the water from its first fix.

use std::collections::{BTreeMap, VecDeque};

use driftfleet_estimate::{Fix, FixSampler};
use driftfleet_ocean::Point;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::agent::{Agent, Outbox, Saved, Saving};
use crate::msg::{Body, Envelope, Radio, SampleMsg, Stored, Xy};
use crate::report::Report;
use crate::streams::Stream;
use crate::{CommsConfig, MissionConfig, normal};
use driftfleet_wire::AgentId;

pub struct DrifterAgent {
    id: u32,
    gps_noise: Option<Normal<f64>>,
    store_and_forward: bool,
    capacity: usize,
    max_batch: usize,
    fix_period_s: f64,
    /// Its fixes come from outside (a real drifter).
    external: bool,
    /// The planner it reports to.
    planner: AgentId,
    /// Everything else: what it was told made it so ([`Agent::save`] keeps it).
    s: DrifterState,
}

/// The drifter's state beyond its settings.
#[derive(Serialize, Deserialize)]
pub struct DrifterState {
    gps: ChaCha8Rng,
    sampler: FixSampler,
    /// Samples not yet acknowledged, oldest first.
    store: VecDeque<Stored>,
    /// Samples acknowledged, oldest first (as many as the store holds), sent again to a
    /// planner that starts again and asks.
    kept: VecDeque<Stored>,
    resynced_for: Option<f64>,
    made: u64,
    overflowed: u64,
    released_s: Option<f64>,
    last_fix: Option<(f64, Xy)>,
    ended: bool,
    /// It has told the environment that it is ended and holds nothing unacknowledged.
    drained: bool,
    over: bool,
    wake: Option<f64>,
    rejected: BTreeMap<String, u64>,
}

impl DrifterAgent {
    pub fn new(id: u32, cfg: &MissionConfig) -> Self {
        let c: &CommsConfig = &cfg.comms;
        Self {
            id,
            gps_noise: normal(cfg.gps_noise_m),
            store_and_forward: c.store_and_forward,
            capacity: c.store_capacity,
            max_batch: c.max_batch,
            fix_period_s: cfg.fix_period_s,
            external: cfg.is_external(id),
            planner: cfg.planner_of_drifter(id),
            s: DrifterState {
                gps: Stream::Gps(id).rng(cfg.seed),
                sampler: FixSampler::new(cfg.noise, cfg.sample_window()),
                store: VecDeque::new(),
                kept: VecDeque::new(),
                resynced_for: None,
                made: 0,
                overflowed: 0,
                released_s: None,
                last_fix: None,
                ended: false,
                drained: false,
                over: false,
                wake: None,
                rejected: BTreeMap::new(),
            },
        }
    }

    /// A fix at `t_s`: derive a sample when a window completes, keep it, report.
    fn take_fix(&mut self, t_s: f64, p: Point, sd_m: Option<f64>, out: &mut Outbox) {
        self.s.released_s.get_or_insert(t_s);
        self.s.last_fix = Some((t_s, Xy { x_m: p.x_m, y_m: p.y_m }));
        if let Some(d) = self.s.sampler.push(Fix { t_s, p, sd_m }) {
            self.keep(SampleMsg::from_sample(&d.sample, d.known_s));
        }
        self.transmit(out);
    }

    /// Sends the planner its unacknowledged samples (or, without store and forward, only
    /// those made since the last send) and its latest fix.
    fn transmit(&mut self, out: &mut Outbox) {
        let (Some((fix_s, last_fix)), Some(released_s)) = (self.s.last_fix, self.s.released_s) else {
            return;
        };
        let samples: Vec<Stored> = if self.store_and_forward {
            self.s.store.iter().take(self.max_batch).copied().collect()
        } else {
            // Fire and forget: what is lost on the way stays lost.
            self.s.store.drain(..).collect()
        };
        out.send(
            AgentId::Env,
            Body::Transmit {
                to: self.planner,
                msg: Radio::DrifterSamples {
                    drifter: self.id,
                    samples,
                    newest: self.s.made,
                    last_fix,
                    fix_s,
                    released_s,
                },
            },
        );
    }

    /// Tells the environment, once, that its body has stopped and nothing it made waits
    /// for an acknowledgement any more: the survey's end waits for this (bounded).
    fn tell_drained(&mut self, out: &mut Outbox) {
        if self.s.ended && !self.s.drained && (!self.store_and_forward || self.s.store.is_empty()) {
            self.s.drained = true;
            out.send(AgentId::Env, Body::Drained);
        }
    }

    fn keep(&mut self, sample: SampleMsg) {
        self.s.made += 1;
        if self.s.store.len() >= self.capacity {
            // The store is full: the oldest unacknowledged sample gives way.
            self.s.store.pop_front();
            self.s.overflowed += 1;
        }
        self.s.store.push_back(Stored {
            seq: self.s.made,
            sample,
        });
    }
}

impl Agent for DrifterAgent {
    fn id(&self) -> AgentId {
        AgentId::Drifter(self.id)
    }

    fn handle(&mut self, t_s: f64, msg: &Envelope, out: &mut Outbox) {
        if self.s.over {
            return;
        }
        match &msg.body {
            Body::Position { at, last } if !self.external => {
                let mut p = Point::new(at.x_m, at.y_m);
                if let Some(n) = &self.gps_noise {
                    p.x_m += n.sample(&mut self.s.gps);
                    p.y_m += n.sample(&mut self.s.gps);
                }
                self.take_fix(t_s, p, None, out);
                if *last {
                    self.s.ended = true;
                    out.send(
                        AgentId::Env,
                        Body::Transmit {
                            to: self.planner,
                            msg: Radio::DrifterEnded { drifter: self.id, t_s },
                        },
                    );
                }
                // Once its body has stopped there are no more fixes to carry the store;
                // it keeps trying on its own every fix period.
                self.s.wake = (self.s.ended && self.store_and_forward && !self.s.store.is_empty())
                    .then_some(t_s + self.fix_period_s);
                self.tell_drained(out);
            }
            Body::Fix(f) if self.external => {
                // The fix's own time, not the handling time: a real fix is stamped when taken.
                self.take_fix(f.t_s, Point::new(f.at.x_m, f.at.y_m), f.sd_m, out);
            }
            Body::FixRejected { kind } => *self.s.rejected.entry(kind.clone()).or_default() += 1,
            Body::Received {
                msg: Radio::Ack { through, .. },
                ..
            } => {
                while let Some(s) = self.s.store.front().copied().filter(|s| s.seq <= *through) {
                    self.s.store.pop_front();
                    if self.s.kept.len() >= self.capacity {
                        self.s.kept.pop_front();
                    }
                    self.s.kept.push_back(s);
                }
                if self.s.store.is_empty() {
                    self.s.wake = None;
                }
                self.tell_drained(out);
            }
            Body::Received {
                msg: Radio::Resync { incarnation_s },
                ..
            } => {
                if self.s.resynced_for == Some(*incarnation_s) || !self.store_and_forward {
                    return;
                }
                // A planner that started again has none of our samples: everything kept
                // goes back in front of what it has not had, and is sent again.
                self.s.resynced_for = Some(*incarnation_s);
                let mut all = std::mem::take(&mut self.s.kept);
                all.extend(self.s.store.drain(..));
                self.s.store = all;
                self.transmit(out);
                if self.s.ended && !self.s.store.is_empty() {
                    self.s.wake = Some(t_s + self.fix_period_s);
                }
            }
            Body::EndRun => {
                self.s.over = true;
                self.s.wake = None;
                out.send(
                    AgentId::Driver,
                    Body::Report(Box::new(Report::Drifter {
                        drifter: self.id,
                        made: self.s.made,
                        unacked: if self.store_and_forward {
                            self.s.store.len() as u64
                        } else {
                            0
                        },
                        overflowed: self.s.overflowed,
                        rejected: self.s.rejected.iter().map(|(k, n)| (k.clone(), *n)).collect(),
                    })),
                );
            }
            _ => {}
        }
    }

    fn wake(&mut self, t_s: f64, out: &mut Outbox) {
        self.transmit(out);
        self.s.wake = Some(t_s + self.fix_period_s);
    }

    fn next_wake(&self) -> Option<f64> {
        self.s.wake
    }

    fn finished(&self) -> bool {
        self.s.over
    }

    fn save(&self) -> Saving<'_> {
        Saving::Drifter(&self.s)
    }

    fn load(&mut self, saved: Saved) -> Result<(), crate::MissionError> {
        let Saved::Drifter(state) = saved else {
            return Err(saved.mismatch(self.id()));
        };
        self.s = *state;
        Ok(())
    }
}
