//! Every message the agents exchange: plain serde structs with SI units, positions in the
//! run's local metric frame (m), times in seconds since the run's start.
//!
//! Three kinds travel differently:
//! * **physics** (the environment and the bodies it moves: ASV position and readings,
//!   releases, drifter positions) arrive at once and are never lost;
//! * **radio** ([`Radio`], between the drifters, the ASV and the planner) goes through the
//!   environment as the medium, which applies the link model (latency, loss, range) from
//!   the true positions at the send time (`crate::link`);
//! * **instrumentation** (estimates for the metrics, end-of-run reports) arrives at once,
//!   never lost, and is not part of the survey: a real deployment would log it.

use driftfleet_wire::AgentId;
use serde::{Deserialize, Serialize};

/// A message in flight: who to whom, the sender's sequence number (canonical order at one
/// instant), the scheduler step it was sent in (a lockstep agent handles only messages
/// from earlier steps, however early a transport brings the rest), when it was sent and
/// when it is delivered (simulated seconds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Envelope {
    pub from: AgentId,
    pub to: AgentId,
    pub seq: u64,
    pub step: u64,
    pub sent_s: f64,
    pub deliver_s: f64,
    pub body: Body,
}

/// A position (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Xy {
    pub x_m: f64,
    pub y_m: f64,
}

/// A flow sample as it travels: position, components, noise variance ((m/s)²), and for a
/// drifter's displacement the time between its two fixes (0 for the ASV's reading at a
/// point).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SampleMsg {
    pub x_m: f64,
    pub y_m: f64,
    pub u_mps: f64,
    pub v_mps: f64,
    pub noise_var: f64,
    pub dt_s: f64,
    /// When it became complete (the later fix, or the ASV's reading).
    pub t_s: f64,
}

impl SampleMsg {
    /// A sample as it travels, complete at `t_s` (the inverse of [`SampleMsg::sample`]).
    pub fn from_sample(s: &driftfleet_estimate::Sample, t_s: f64) -> Self {
        SampleMsg {
            x_m: s.p.x_m,
            y_m: s.p.y_m,
            u_mps: s.u_mps,
            v_mps: s.v_mps,
            noise_var: s.noise_var,
            dt_s: s.dt_s,
            t_s,
        }
    }

    /// The sample the GP takes.
    pub fn sample(&self) -> driftfleet_estimate::Sample {
        driftfleet_estimate::Sample::displacement(self.x_m, self.y_m, self.u_mps, self.v_mps, self.noise_var, self.dt_s)
    }
}

/// A real drifter's fix as its device gets it from the gate (`crate::external`): mission
/// time, position in the local frame, per-axis GPS error (m) when it reported one, and its
/// scalar measurements.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct FixMsg {
    pub t_s: f64,
    pub at: Xy,
    pub sd_m: Option<f64>,
    pub scalars: Vec<(String, f64)>,
}

/// A drifter's stored sample with its sequence number.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Stored {
    pub seq: u64,
    pub sample: SampleMsg,
}

/// One leg of a plan: the cells to drive, in order, and whether to deploy a drifter at the
/// last one (or where the ASV is, for a leg with no cells).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Leg {
    pub cells: Vec<(u32, u32)>,
    pub deploy: bool,
}

/// A drifter the ASV released: which, where and when.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Released {
    pub drifter: u32,
    pub at: Xy,
    pub t_s: f64,
}

/// What travels by radio.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum Radio {
    /// Drifter → planner: the samples it has not had acknowledged (store and forward),
    /// oldest first, its newest sample's sequence number (so the planner knows what it
    /// has not got), its latest fix and when it was released.
    DrifterSamples {
        drifter: u32,
        samples: Vec<Stored>,
        newest: u64,
        last_fix: Xy,
        fix_s: f64,
        released_s: f64,
    },
    /// Drifter → planner: its body has stopped (left the region, stranded, life over).
    DrifterEnded { drifter: u32, t_s: f64 },
    /// Planner → drifter: every sample up to `through` has arrived.
    Ack { drifter: u32, through: u64 },
    /// ASV → planner: the sample taken in the cell just entered.
    AsvSample { sample: SampleMsg },
    /// ASV → planner: plan `plan` is driven (or cut short by the ASV's time); `done` says
    /// its time is over. Re-sent until the next plan arrives, so a lost one costs a wait,
    /// not the run.
    LegDone {
        plan: u64,
        t_s: f64,
        cell: (u32, u32),
        on_board: u32,
        released: Vec<Released>,
        done: bool,
    },
    /// Planner → ASV: plan number `plan`, the legs to drive next; with no legs, wait
    /// `idle_s` and report again.
    Plan { plan: u64, legs: Vec<Leg>, idle_s: f64 },
    /// Planner → ASV and drifters, from a planner whose process started again mid-run
    /// (`incarnation_s` is when): send everything you hold again, acknowledged or not.
    Resync { incarnation_s: f64 },
    /// ASV → a planner that asked to resync: every sample it has taken, the plan it is on
    /// and every drifter it has dropped.
    AsvHistory {
        samples: Vec<SampleMsg>,
        plan: u64,
        released: Vec<Released>,
    },
    /// Planner on board ASV `from` → another (docs/fleet.md): the increments of its own
    /// samples the other has not acknowledged (store and forward, oldest first), the last
    /// of the other's increments it holds without a gap, the plan its vehicle drives now,
    /// and the drifters it hears.
    Share(Box<ShareMsg>),
}

/// What one planner on board shares with another.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ShareMsg {
    pub from: u32,
    pub increments: Vec<Increment>,
    pub ack_through: u64,
    pub plan: Announced,
    pub drifters: Vec<HeardDrifter>,
}

/// A planner's own samples assimilated at one update, numbered from 1 per planner: a
/// receiver adds each number once, whatever the radio repeats.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Increment {
    pub seq: u64,
    pub payload: Payload,
}

/// An increment's samples as they are, or as their statistics on the spectral basis:
/// whichever is the fewer bytes (docs/fleet.md gives the rule).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum Payload {
    Samples(Vec<SharedSample>),
    Statistics(Box<driftfleet_estimate::Statistics>),
}

impl Payload {
    /// Its size as the bus encodes it (postcard: an enum's variant and every integer as a
    /// varint, zigzag for signed ones, an f64 as 8 bytes), without encoding it; the
    /// runtime's tests check it against the encoding. It is how a planner chooses between
    /// samples and statistics while the science stays free of the codec.
    pub fn wire_bytes(&self) -> usize {
        match self {
            Payload::Samples(samples) => {
                let source = |s: &SharedSample| match s.source {
                    crate::SampleSource::Asv(k) => 1 + varint_bytes(u128::from(k)),
                    crate::SampleSource::Drifter(n) => 1 + varint_bytes(u128::from(n)),
                };
                1 + varint_bytes(samples.len() as u128) + samples.iter().map(|s| source(s) + 7 * 8).sum::<usize>()
            }
            Payload::Statistics(st) => {
                let signed = |v: &i128| varint_bytes(((v << 1) ^ (v >> 127)) as u128);
                let list = |vs: &[i128]| varint_bytes(vs.len() as u128) + vs.iter().map(signed).sum::<usize>();
                1 + varint_bytes(u128::from(st.functions))
                    + varint_bytes(u128::from(st.components))
                    + list(&st.table)
                    + list(&st.path_ones)
                    + list(&st.moments)
                    + list(&st.path_gram)
                    + st.sums.iter().map(signed).sum::<usize>()
                    + varint_bytes(u128::from(st.samples))
                    + varint_bytes(u128::from(st.paths))
            }
        }
    }
}

/// Bytes of `v` as a varint: 7 bits a byte.
fn varint_bytes(v: u128) -> usize {
    (128 - v.leading_zeros() as usize).div_ceil(7).max(1)
}

/// A sample and who made it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SharedSample {
    pub source: crate::SampleSource,
    pub sample: SampleMsg,
}

/// A vehicle's plan as its planner announces it: numbered (the newest counts), where the
/// vehicle was, the cells it has yet to drive, where it will drop a drifter, and whether
/// its time is over.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Announced {
    pub plan: u64,
    pub at: (u32, u32),
    pub cells: Vec<(u32, u32)>,
    pub drop: Option<(u32, u32)>,
    pub done: bool,
}

/// A drifter a planner hears: its release and its latest fix.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct HeardDrifter {
    pub drifter: u32,
    pub released_s: f64,
    pub fix_s: f64,
    pub at: Xy,
}

/// The estimate at an update, for the metrics (instrumentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct EstimateMsg {
    pub t_s: f64,
    /// Posterior mean at every cell, row-major (NaN on land).
    #[serde(with = "nan_as_null")]
    #[schemars(with = "Vec<Option<f64>>")]
    pub mean_u: Vec<f64>,
    #[serde(with = "nan_as_null")]
    #[schemars(with = "Vec<Option<f64>>")]
    pub mean_v: Vec<f64>,
    pub samples: u64,
    pub rows: u64,
    pub decision: String,
    /// Stage wall times (s): assimilate, reward, proposals, decision. Not part of the
    /// deterministic results.
    pub wall: [Option<f64>; 4],
}

/// Everything the messages carry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum Body {
    // Physics.
    /// ASV → env: it has entered this cell.
    Arrived { cell: (u32, u32) },
    /// Env → ASV: the true current in the cell it entered.
    Reading { cell: (u32, u32), u_mps: f64, v_mps: f64 },
    /// ASV → env: drifter `drifter` goes into the water here.
    Release { drifter: u32, at: Xy },
    /// ASV → env: its mission time is over; it drives no more.
    Stopped,
    /// Env → drifter: its true position now; `last` when its body stops after this fix.
    Position { at: Xy, last: bool },
    /// The driver → a real drifter's device: a GPS fix from outside that passed the gate.
    Fix(FixMsg),
    /// The driver → a real drifter's device: a fix from outside was refused (its class).
    FixRejected { kind: String },
    /// Env → a real drifter's device: the ASV has dropped it here (the crew or a release
    /// mechanism does it; its first fix says it is in the water).
    Deploy { at: Xy },
    // Radio, through the environment.
    /// Any agent → env: send `msg` to `to` by radio.
    Transmit { to: AgentId, msg: Radio },
    /// Env → the addressee: `msg` from `from`, as the link delivered it.
    Received { from: AgentId, msg: Radio },
    // Instrumentation.
    /// Planner → env.
    Estimate(Box<EstimateMsg>),
    /// Drifter → env: its body has stopped and it holds nothing unacknowledged (or keeps
    /// nothing: no store and forward), so the survey's end need not wait for it.
    Drained,
    /// Planner on board → env: whether everything it has made is in every other planner's
    /// hands (its vehicle's time is over, and every increment acknowledged); sent when
    /// that changes. The survey's end waits for every planner's (bounded by `DRAIN_S`).
    Synced { synced: bool },
    /// Env → everyone: the survey is over (the ASV has stopped, every drifter has ended
    /// and drained or had `DRAIN_S` to).
    EndRun,
    /// Agent → the driver at the end: what it alone knows, for the results.
    Report(Box<crate::report::Report>),
    /// Planner → env, after its report: it sends the environment nothing more, so the
    /// environment's record (every estimate scored) is complete.
    Reported,
    /// Agent → env: it cannot go on (the GP failed); the run ends with this error.
    Failed { reason: String },
    /// Clock → env: an agent's process is gone.
    AgentLost { agent: AgentId },
    /// Clock → env: a lost agent's process is back (the planner, started again).
    AgentBack { agent: AgentId },
}

/// Fields with NaN on land: JSON has no NaN, so a human-readable encoding (the recording's
/// JSON, the docs' examples) writes them as null and reads null back as NaN; postcard
/// keeps plain f64s. So a recorded envelope decodes to the envelope that was sent.
pub(crate) mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        if s.is_human_readable() {
            s.collect_seq(v.iter().map(|x| if x.is_nan() { None } else { Some(*x) }))
        } else {
            v.serialize(s)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        if d.is_human_readable() {
            Ok(Vec::<Option<f64>>::deserialize(d)?
                .into_iter()
                .map(|x| x.unwrap_or(f64::NAN))
                .collect())
        } else {
            Vec::<f64>::deserialize(d)
        }
    }
}
