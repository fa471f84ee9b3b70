//! What crosses a process or reaches a device outside the run, as types, and nothing
//! else: who talks ([`AgentId`]), on which key ([`KeySpace`] builds them, [`Key`] is one
//! parsed), and the plain-JSON messages outside devices exchange with a run
//! ([`ExternalFix`] from a real drifter, [`DeployOrder`] to the crew, [`EpochInfo`] from a
//! realtime clock). No transport, no encoding and no science: `driftfleet-bus` moves
//! these, `driftfleet-formats` reads tracks into them, the mission gates them.

mod agent;
mod external;
mod keys;

pub use agent::AgentId;
pub use external::{DeployOrder, EpochInfo, ExternalFix, FixTime, rfc3339};
pub use keys::{KEY_VERSION, Key, KeyError, KeySpace};
