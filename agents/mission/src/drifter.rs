//! The drifter agent: the device on a drifter's body. It takes a GPS fix whenever the
//! environment reports its body's position (one fix period apart), derives flow samples
//! from its fixes (`FixSampler`, the one place fixes become samples), keeps them in a
//! bounded store with sequence numbers, and sends the planner what the planner has not
//! acknowledged (store and forward) whenever it has a fix to report.

use std::collections::VecDeque;

use driftfleet_estimate::{Fix, FixSampler};
use driftfleet_ocean::Point;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::agent::{Agent, Outbox};
use crate::msg::{AgentId, Body, Envelope, Radio, SampleMsg, Stored, Xy};
use crate::report::Report;
use crate::{CommsConfig, MissionConfig, normal};

pub struct DrifterAgent {
    id: u32,
    gps: ChaCha8Rng,
    gps_noise: Option<Normal<f64>>,
    sampler: FixSampler,
    store_and_forward: bool,
    capacity: usize,
    max_batch: usize,
    fix_period_s: f64,
    /// Samples not yet acknowledged, oldest first.
    store: VecDeque<Stored>,
    made: u64,
    overflowed: u64,
    released_s: Option<f64>,
    last_fix: Option<(f64, Xy)>,
    ended: bool,
    over: bool,
    wake: Option<f64>,
}

impl DrifterAgent {
    pub fn new(id: u32, cfg: &MissionConfig) -> Self {
        let c: &CommsConfig = &cfg.comms;
        Self {
            id,
            // The same stream the reference loop drew a drifter's GPS noise from.
            gps: ChaCha8Rng::seed_from_u64(driftfleet_ocean::drifter::particle_seed(cfg.seed, 2000 + id as u64)),
            gps_noise: normal(cfg.gps_noise_m),
            sampler: FixSampler::new(cfg.noise, cfg.sample_window_s),
            store_and_forward: c.store_and_forward,
            capacity: c.store_capacity,
            max_batch: c.max_batch,
            fix_period_s: cfg.fix_period_s,
            store: VecDeque::new(),
            made: 0,
            overflowed: 0,
            released_s: None,
            last_fix: None,
            ended: false,
            over: false,
            wake: None,
        }
    }

    /// Sends the planner its unacknowledged samples (or, without store and forward, only
    /// those made since the last send) and its latest fix.
    fn transmit(&mut self, out: &mut Outbox) {
        let (Some((fix_s, last_fix)), Some(released_s)) = (self.last_fix, self.released_s) else {
            return;
        };
        let samples: Vec<Stored> = if self.store_and_forward {
            self.store.iter().take(self.max_batch).copied().collect()
        } else {
            // Fire and forget: what is lost on the way stays lost.
            self.store.drain(..).collect()
        };
        out.send(
            AgentId::Env,
            Body::Transmit {
                to: AgentId::Planner,
                msg: Radio::DrifterSamples {
                    drifter: self.id,
                    samples,
                    newest: self.made,
                    last_fix,
                    fix_s,
                    released_s,
                },
            },
        );
    }

    fn keep(&mut self, sample: SampleMsg) {
        self.made += 1;
        if self.store.len() >= self.capacity {
            // The store is full: the oldest unacknowledged sample gives way.
            self.store.pop_front();
            self.overflowed += 1;
        }
        self.store.push_back(Stored { seq: self.made, sample });
    }
}

impl Agent for DrifterAgent {
    fn id(&self) -> AgentId {
        AgentId::Drifter(self.id)
    }

    fn handle(&mut self, t_s: f64, msg: &Envelope, out: &mut Outbox) {
        if self.over {
            return;
        }
        match &msg.body {
            Body::Position { at, last } => {
                self.released_s.get_or_insert(t_s);
                let mut p = Point::new(at.x_m, at.y_m);
                if let Some(n) = &self.gps_noise {
                    p.x_m += n.sample(&mut self.gps);
                    p.y_m += n.sample(&mut self.gps);
                }
                self.last_fix = Some((t_s, Xy { x_m: p.x_m, y_m: p.y_m }));
                if let Some(d) = self.sampler.push(Fix::new(t_s, p)) {
                    let s = d.sample;
                    self.keep(SampleMsg {
                        x_m: s.p.x_m,
                        y_m: s.p.y_m,
                        u_mps: s.u_mps,
                        v_mps: s.v_mps,
                        noise_var: s.noise_var,
                        t_s: d.known_s,
                    });
                }
                self.transmit(out);
                if *last {
                    self.ended = true;
                    out.send(
                        AgentId::Env,
                        Body::Transmit {
                            to: AgentId::Planner,
                            msg: Radio::DrifterEnded { drifter: self.id, t_s },
                        },
                    );
                }
                // Once its body has stopped there are no more fixes to carry the store;
                // it keeps trying on its own every fix period.
                self.wake =
                    (self.ended && self.store_and_forward && !self.store.is_empty()).then_some(t_s + self.fix_period_s);
            }
            Body::Received {
                msg: Radio::Ack { through, .. },
                ..
            } => {
                while self.store.front().is_some_and(|s| s.seq <= *through) {
                    self.store.pop_front();
                }
                if self.store.is_empty() {
                    self.wake = None;
                }
            }
            Body::EndRun => {
                self.over = true;
                self.wake = None;
                out.send(
                    AgentId::Env,
                    Body::Report(Box::new(Report::Drifter {
                        drifter: self.id,
                        made: self.made,
                        unacked: if self.store_and_forward {
                            self.store.len() as u64
                        } else {
                            0
                        },
                        overflowed: self.overflowed,
                    })),
                );
            }
            _ => {}
        }
    }

    fn wake(&mut self, t_s: f64, out: &mut Outbox) {
        self.transmit(out);
        self.wake = Some(t_s + self.fix_period_s);
    }

    fn next_wake(&self) -> Option<f64> {
        self.wake
    }

    fn finished(&self) -> bool {
        self.over
    }

    fn as_any(&mut self) -> &mut dyn std::any::Any {
        self
    }
}
