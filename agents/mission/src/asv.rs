//! The ASV agent: drives the legs the planner sends, one cell at a time at its speed,
//! reads its current sensor in every cell it enters (the environment gives the true
//! current; the sensor adds its noise), carries the drifters and drops one where a leg
//! says, taking D_p to do it, and reports each finished plan. Its time ends at T wherever
//! it is.

use std::collections::VecDeque;

use driftfleet_ocean::Grid;
use driftfleet_plan::Cell;
use driftfleet_plan::value_iteration::travel_time_s;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::agent::{Agent, Outbox, Saved, Saving};
use crate::msg::{Body, Envelope, Leg, Radio, Released, SampleMsg, Xy};
use crate::streams::Stream;
use crate::{MissionConfig, normal};
use driftfleet_wire::AgentId;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum State {
    /// Entered `at`; the reading is on its way.
    Reading,
    /// On the way to a cell, arriving at the wake-up.
    Moving(Cell),
    /// Putting a drifter in the water, done at the wake-up.
    Deploying,
    /// An empty plan: waiting until the wake-up.
    Idle,
    /// Plan done, waiting for the next (re-reporting at the wake-up when the planner is
    /// ashore).
    Waiting,
    /// Its next move would end after T: it stops at T.
    Stopping,
    Stopped,
}

pub struct AsvAgent {
    index: u32,
    grid: Grid,
    speed_mps: f64,
    time_s: f64,
    deploy_time_s: f64,
    retry_s: Option<f64>,
    /// The planner it reports to.
    planner: AgentId,
    /// The drifters it carries: ids `first_drifter …`, dropped in order.
    drifters: u32,
    first_drifter: u32,
    start: Cell,
    sensor_noise: Option<Normal<f64>>,
    noise_var: f64,
    /// Everything else: what it was told made it so ([`Agent::save`] keeps it).
    s: AsvState,
}

/// The ASV's state beyond its settings.
#[derive(Serialize, Deserialize)]
pub struct AsvState {
    on_board: u32,
    sensor: ChaCha8Rng,
    at: Cell,
    legs: VecDeque<Leg>,
    /// The next cell of the front leg.
    next_cell: usize,
    state: State,
    /// The plan being driven (0 before the first).
    plan: u64,
    /// Drifters dropped since the last plan arrived (reported until the next one does).
    released: Vec<Released>,
    last_report: Option<Radio>,
    wake: Option<f64>,
    /// The run is over.
    ended: bool,
    /// Every sample taken and every drifter dropped, for a planner that starts again.
    history: Vec<SampleMsg>,
    all_released: Vec<Released>,
    resynced_for: Option<f64>,
}

impl AsvAgent {
    /// ASV `index` of the fleet.
    pub fn new(index: u32, grid: Grid, cfg: &MissionConfig) -> Self {
        let v = cfg.vehicle(&grid, index);
        Self {
            index,
            grid,
            speed_mps: v.speed_mps,
            time_s: v.time_s,
            deploy_time_s: cfg.deploy_time_s,
            // A planner it carries is on a wire; any other is reached by radio, which may
            // lose a report, so it is said again.
            retry_s: (!cfg.wired(index)).then_some(cfg.comms.retry_s),
            planner: cfg.planner_of_asv(index),
            drifters: v.drifters,
            first_drifter: v.first_drifter,
            start: v.start,
            sensor_noise: normal(cfg.asv_noise_mps),
            noise_var: cfg.noise.asv_var(),
            s: AsvState {
                on_board: v.drifters,
                sensor: Stream::Sensor(index).rng(cfg.seed),
                at: v.start,
                legs: VecDeque::new(),
                next_cell: 0,
                state: State::Reading,
                plan: 0,
                released: Vec::new(),
                last_report: None,
                wake: None,
                ended: false,
                history: Vec::new(),
                all_released: Vec::new(),
                resynced_for: None,
            },
        }
    }

    fn centre(&self, c: Cell) -> Xy {
        let p = self.grid.cell_centre(c.0, c.1);
        Xy { x_m: p.x_m, y_m: p.y_m }
    }

    fn to_planner(&self, msg: Radio, out: &mut Outbox) {
        match self.retry_s {
            // On board: a wire, not a radio.
            None => out.send(
                self.planner,
                Body::Received {
                    from: AgentId::Asv(self.index),
                    msg,
                },
            ),
            Some(_) => out.send(AgentId::Env, Body::Transmit { to: self.planner, msg }),
        }
    }

    fn report(&mut self, t_s: f64, done: bool, out: &mut Outbox) {
        let msg = Radio::LegDone {
            plan: self.s.plan,
            t_s,
            cell: (self.s.at.0 as u32, self.s.at.1 as u32),
            on_board: self.s.on_board,
            released: self.s.released.clone(),
            done,
        };
        self.s.last_report = Some(msg.clone());
        self.to_planner(msg, out);
    }

    fn stop(&mut self, t_s: f64, out: &mut Outbox) {
        self.s.state = State::Stopped;
        self.s.wake = None;
        self.s.legs.clear();
        out.send(AgentId::Env, Body::Stopped);
        self.report(t_s, true, out);
    }

    /// Takes the next thing the plan asks for at `t_s`.
    fn advance(&mut self, t_s: f64, out: &mut Outbox) {
        if t_s >= self.time_s {
            return self.stop(t_s, out);
        }
        while let Some(leg) = self.s.legs.front() {
            if let Some(&(i, j)) = leg.cells.get(self.s.next_cell) {
                let c = (i as usize, j as usize);
                let dt = travel_time_s(&self.grid, self.s.at, &[c], self.speed_mps);
                if t_s + dt > self.time_s {
                    self.s.state = State::Stopping;
                    self.s.wake = Some(self.time_s);
                } else {
                    self.s.state = State::Moving(c);
                    self.s.wake = Some(t_s + dt);
                }
                return;
            }
            if leg.deploy && self.s.on_board > 0 {
                self.s.state = State::Deploying;
                self.s.wake = Some((t_s + self.deploy_time_s).min(self.time_s));
                return;
            }
            self.s.legs.pop_front();
            self.s.next_cell = 0;
        }
        if self.s.plan == 0 {
            // Nothing planned yet: the first plan comes unasked.
            self.s.state = State::Waiting;
            self.s.wake = Some(self.time_s);
            return;
        }
        self.report(t_s, false, out);
        self.s.state = State::Waiting;
        self.s.wake = Some(self.retry_s.map_or(self.time_s, |r| (t_s + r).min(self.time_s)));
    }
}

impl Agent for AsvAgent {
    fn id(&self) -> AgentId {
        AgentId::Asv(self.index)
    }

    fn start(&mut self, out: &mut Outbox) {
        let (i, j) = self.start;
        out.send(
            AgentId::Env,
            Body::Arrived {
                cell: (i as u32, j as u32),
            },
        );
    }

    fn handle(&mut self, t_s: f64, msg: &Envelope, out: &mut Outbox) {
        match &msg.body {
            Body::Reading { cell, u_mps, v_mps } if self.s.state == State::Reading => {
                let (mut u, mut v) = (*u_mps, *v_mps);
                if let Some(n) = &self.sensor_noise {
                    u += n.sample(&mut self.s.sensor);
                    v += n.sample(&mut self.s.sensor);
                }
                let c = self.centre((cell.0 as usize, cell.1 as usize));
                let sample = SampleMsg {
                    x_m: c.x_m,
                    y_m: c.y_m,
                    u_mps: u,
                    v_mps: v,
                    noise_var: self.noise_var,
                    dt_s: 0.0,
                    t_s,
                };
                self.s.history.push(sample);
                self.to_planner(Radio::AsvSample { sample }, out);
                self.advance(t_s, out);
            }
            Body::Received {
                msg: Radio::Plan { plan, legs, idle_s },
                ..
            } => {
                // A plan re-sent for a repeated report is one already being driven.
                if *plan <= self.s.plan || self.s.state == State::Stopped {
                    return;
                }
                self.s.plan = *plan;
                self.s.released.clear();
                self.s.legs = legs.iter().cloned().collect();
                self.s.next_cell = 0;
                if legs.is_empty() {
                    self.s.state = State::Idle;
                    self.s.wake = Some((t_s + idle_s).min(self.time_s));
                } else if matches!(self.s.state, State::Waiting) {
                    self.advance(t_s, out);
                }
            }
            Body::Received {
                msg: Radio::Resync { incarnation_s },
                ..
            } => {
                if self.s.resynced_for == Some(*incarnation_s) {
                    return;
                }
                self.s.resynced_for = Some(*incarnation_s);
                self.to_planner(
                    Radio::AsvHistory {
                        samples: self.s.history.clone(),
                        plan: self.s.plan,
                        released: self.s.all_released.clone(),
                    },
                    out,
                );
                // Waiting for a plan (or done): the report the new planner answers.
                // Driving, it reports when the leg is done, as always.
                if matches!(self.s.state, State::Waiting | State::Stopped) {
                    match self.s.last_report.clone() {
                        Some(r) => self.to_planner(r, out),
                        None => self.report(t_s, self.s.state == State::Stopped, out),
                    }
                }
            }
            Body::EndRun => {
                self.s.state = State::Stopped;
                self.s.wake = None;
                self.s.ended = true;
            }
            _ => {}
        }
    }

    fn wake(&mut self, t_s: f64, out: &mut Outbox) {
        match self.s.state {
            State::Moving(c) => {
                self.s.at = c;
                self.s.next_cell += 1;
                self.s.state = State::Reading;
                self.s.wake = None;
                out.send(
                    AgentId::Env,
                    Body::Arrived {
                        cell: (c.0 as u32, c.1 as u32),
                    },
                );
            }
            State::Deploying => {
                let drifter = self.first_drifter + self.drifters - self.s.on_board;
                self.s.on_board -= 1;
                let at = self.centre(self.s.at);
                self.s.released.push(Released { drifter, at, t_s });
                self.s.all_released.push(Released { drifter, at, t_s });
                out.send(AgentId::Env, Body::Release { drifter, at });
                self.s.legs.pop_front();
                self.s.next_cell = 0;
                self.advance(t_s, out);
            }
            State::Idle => {
                if t_s >= self.time_s {
                    return self.stop(t_s, out);
                }
                self.report(t_s, false, out);
                self.s.state = State::Waiting;
                self.s.wake = Some(self.retry_s.map_or(self.time_s, |r| (t_s + r).min(self.time_s)));
            }
            State::Waiting => {
                if t_s >= self.time_s {
                    return self.stop(t_s, out);
                }
                // The planner ashore has not answered: say it again.
                if let Some(r) = self.s.last_report.clone() {
                    self.to_planner(r, out);
                }
                self.s.wake = Some(self.retry_s.map_or(self.time_s, |r| (t_s + r).min(self.time_s)));
            }
            State::Stopping => self.stop(t_s, out),
            State::Reading | State::Stopped => self.s.wake = None,
        }
    }

    fn next_wake(&self) -> Option<f64> {
        self.s.wake
    }

    fn finished(&self) -> bool {
        self.s.state == State::Stopped && self.s.wake.is_none() && self.s.ended
    }

    fn save(&self) -> Saving<'_> {
        Saving::Asv(&self.s)
    }

    fn load(&mut self, saved: Saved) -> Result<(), crate::MissionError> {
        let Saved::Asv(state) = saved else {
            return Err(saved.mismatch(self.id()));
        };
        self.s = *state;
        Ok(())
    }
}
