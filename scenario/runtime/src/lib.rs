//! The Zenoh runtime: drives the mission's agents over the bus, each agent a tokio task
//! (or a process) with its own Zenoh session, exchanging the same envelopes the in-memory
//! driver routes by hand (docs/bus.md lists the keys and messages).
//!
//! * [`reliable`] + [`endpoint`]: the reliability layer every agent and the clock talk
//!   through: per pair of agents, numbered frames, cumulative acknowledgements, what the
//!   peer lacks sent again at the link's pace, duplicates dropped, and the peers' tokens
//!   in the same ordered stream as their messages.
//! * [`agent`]: one agent on its endpoint; [`journal`]: what it took, so that a process
//!   started again takes the run up where the old one was, bit for bit.
//! * [`clock`]: **lockstep** (the shared `Scheduler` over the bus: results are the
//!   in-memory driver's, bit for bit, however the transport interleaves messages) or
//!   **realtime** (simulated time is wall time since a shared epoch times a speed).
//! * [`protocol`]: what crosses a process; [`device`]: a real drifter's fixes and deploy
//!   orders; [`in_process`]: a whole run in one process; [`record`]: MCAP recordings; [`replay`]: a recording's answers checked;
//!   [`timers`]: every timer, with what it bounds.

use std::time::{Duration, Instant};

use driftfleet_bus::{CodecError, Node};
use driftfleet_mission::external::RunEpoch;
use driftfleet_mission::{MissionConfig, MissionError};
use driftfleet_ocean::GeoFrame;
use driftfleet_wire::AgentId;
use driftfleet_wire::KeySpace;
use thiserror::Error;

pub mod acl;
pub mod agent;
pub mod clock;
mod device;
pub mod digest;
pub mod endpoint;
pub mod in_process;
pub mod journal;
pub mod limits;
pub mod protocol;
pub mod record;
pub mod reliable;
pub mod replay;
pub mod stats;
pub mod timers;

pub use agent::{AgentOptions, AgentOutcome, CHECKPOINT_EVERY, run_agent, run_agent_observed};
pub use clock::{Clock, ClockOptions, ClockOutcome, run_clock};
pub use digest::digest;
pub use in_process::{InProcessOutcome, Topology, free_port, run_in_process};
pub use protocol::{ClockMsg, Frame, Payload, Report};
pub use stats::{BadMessages, BusStats};
pub use timers::LOST_AFTER;

/// Asks the run's realtime clock for its epoch, waiting up to `timeout` for it to start.
pub async fn fetch_epoch(node: &Node, keys: &KeySpace, timeout: Duration) -> Result<RunEpoch, RuntimeError> {
    let started = Instant::now();
    loop {
        for r in node.get(&keys.epoch(), timers::EPOCH_QUERY).await? {
            if let Ok(e) = serde_json::from_slice::<driftfleet_wire::EpochInfo>(&r.payload) {
                return Ok(RunEpoch {
                    epoch_unix_s: e.epoch_unix_s,
                    speed: e.speed,
                });
            }
        }
        if started.elapsed() >= timeout {
            return Err(RuntimeError::NoEpoch {
                key: keys.epoch(),
                waited_s: timeout.as_secs(),
            });
        }
        tokio::time::sleep(timers::EPOCH_POLL).await;
    }
}

#[derive(Debug, Error)]
pub enum RuntimeError {
    #[error(transparent)]
    Bus(#[from] driftfleet_bus::BusError),
    #[error(transparent)]
    Key(#[from] driftfleet_wire::KeyError),
    #[error(transparent)]
    Codec(#[from] CodecError),
    #[error(transparent)]
    Mission(#[from] MissionError),
    #[error("agents {missing:?} did not come up within {waited_s} s (up: {up:?})")]
    NotUp {
        missing: Vec<String>,
        up: Vec<String>,
        waited_s: u64,
    },
    #[error(
        "agent `{agent}` was started with other settings than the clock (digest {theirs:016x}, expected {ours:016x}); start every process with the same flags"
    )]
    Settings { agent: String, theirs: u64, ours: u64 },
    #[error("the environment's process was lost at t = {t_s} s; the run has no results")]
    EnvLost { t_s: f64 },
    #[error("the clock is gone (its process stopped before the run ended)")]
    ClockLost,
    #[error("the bus closed under agent `{0}`")]
    Closed(String),
    #[error(
        "no realtime run answered on `{key}` within {waited_s} s (is the run started with --clock realtime, on this run name?)"
    )]
    NoEpoch { key: String, waited_s: u64 },
    #[error("journal {path}: {reason}")]
    Journal { path: String, reason: String },
    #[error("recording: {0}")]
    Record(String),
    #[error("replay: {0}")]
    Replay(String),
    #[error("agent task failed: {0}")]
    Task(String),
}

/// The wall clock, in seconds since the Unix epoch (UTC).
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The frame a real drifter's agent places its device's fixes with; `None` for every
/// other agent. (What `run_agent` needs of the config beyond the agent itself.)
pub fn real_drifter_frame(cfg: &MissionConfig, id: AgentId) -> Option<GeoFrame> {
    match id {
        AgentId::Drifter(n) if cfg.is_external(n) => cfg.frame,
        _ => None,
    }
}
