//! What crosses a process between the runtime's parts: the reliability layer's
//! [`Frame`] (on `…/{to}/inbox/{from}`, the only key agents and the clock put on), and
//! what frames carry: envelopes between agents, the clock's orders, agents' reports.

use driftfleet_bus::Blob;
use driftfleet_mission::agent::Step;
use driftfleet_mission::msg::Envelope;
use driftfleet_wire::AgentId;
use serde::{Deserialize, Serialize};

/// One frame of the stream from `from` to `to`: its number on that stream (0: it carries
/// no payload, only the acknowledgement), the sender's cumulative acknowledgement of the
/// stream the other way (every frame up to `ack` has been taken), whether it asks for an
/// acknowledgement at once (a probe), how far the sender no longer keeps its own frames,
/// and the payload (a [`Payload`], postcard).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    pub from: AgentId,
    pub to: AgentId,
    pub seq: u64,
    pub ack: u64,
    pub ask: bool,
    /// Every frame up to this one was acknowledged and is no longer kept by the sender.
    pub base: u64,
    pub payload: Blob,
}

/// What a frame carries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum Payload {
    /// Envelopes between agents (and the clock's notices to the environment), one step's
    /// to one addressee.
    Envelopes(Vec<Envelope>),
    /// The clock's order.
    Clock(ClockMsg),
    /// An agent's report to the clock.
    Report(Report),
}

/// The clock's orders. `instance` names this run of the clock (a journal written for
/// another is refused); `digest` the settings every process must share.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum ClockMsg {
    /// Lockstep step number `n`.
    Step {
        n: u64,
        digest: u64,
        instance: u64,
        step: Step,
    },
    /// Realtime: simulated time is (wall − epoch) × speed.
    Start {
        digest: u64,
        instance: u64,
        epoch_unix_s: f64,
        speed: f64,
    },
    /// The run is over.
    Finish,
}

/// An agent's report to the clock.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum Report {
    /// Lockstep step `n` is done: where and when what it sent goes, its next wake-up, and
    /// whether it asks to settle.
    Stepped {
        n: u64,
        deliveries: Vec<(AgentId, f64)>,
        next_wake: Option<f64>,
        settle: bool,
    },
    /// It cannot take part (started with other settings).
    Refused { reason: String },
    /// Realtime: it has done its part and leaves.
    Finished,
}
