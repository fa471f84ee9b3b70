//! driftfleet's transport, and the only crate that knows Zenoh and postcard: the codec that frames a message with the schema version and the run's id
//! ([`codec`]: postcard between project agents, JSON accepted from external peers, told
//! apart by the Zenoh encoding), and a [`Node`] owning one Zenoh session opened from a
//! [`NodeConfig`] (plain TCP, or mutual TLS with a fleet's certificates, [`TlsFiles`]).
//! It knows no science: messages are any serde type.

pub mod codec;
pub mod node;

pub use codec::{Blob, CodecError, Format, SCHEMA_VERSION, decode, encode_json, encode_postcard};
pub use node::{BusError, Incoming, Mode, Node, NodeConfig, Presence, TlsFiles, TooLarge};

/// Zenoh's own log on stderr when `RUST_LOG` asks for it (e.g. `RUST_LOG=zenoh=debug`
/// to see sessions open, links come and go and routes form); silent otherwise. Stderr,
/// not stdout as zenoh's own initialiser: stdout carries the commands' output.
pub fn log_from_env() {
    if let Ok(filter) = tracing_subscriber::EnvFilter::try_from_default_env() {
        let _ = tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_writer(std::io::stderr)
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .try_init();
    }
}
