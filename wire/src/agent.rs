//! Who sends and receives.

use serde::{Deserialize, Serialize};

/// An agent of the run. The order is the canonical order of senders at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, schemars::JsonSchema)]
pub enum AgentId {
    /// The run's driver: the in-memory loop, or over the bus the clock. It orders the
    /// steps and is the sender of what no agent sends: the notices it injects (an agent's
    /// process gone or back) and the fixes that come from outside.
    Driver,
    Env,
    Planner,
    /// ASV n of the fleet (0 … asvs − 1).
    Asv(u32),
    Drifter(u32),
}

impl AgentId {
    /// The name used in keys and logs: `driver`, `env`, `planner`, `asv/0`, `drifter/3`.
    pub fn key(&self) -> String {
        match self {
            AgentId::Driver => "driver".into(),
            AgentId::Env => "env".into(),
            AgentId::Planner => "planner".into(),
            AgentId::Asv(n) => format!("asv/{n}"),
            AgentId::Drifter(n) => format!("drifter/{n}"),
        }
    }

    /// The inverse of [`AgentId::key`].
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "driver" => AgentId::Driver,
            "env" => AgentId::Env,
            "planner" => AgentId::Planner,
            _ => match s.split_once('/')? {
                ("asv", n) => AgentId::Asv(n.parse().ok()?),
                ("drifter", n) => AgentId::Drifter(n.parse().ok()?),
                _ => return None,
            },
        })
    }
}

impl std::fmt::Display for AgentId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.key())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_read_back() {
        for a in [
            AgentId::Driver,
            AgentId::Env,
            AgentId::Planner,
            AgentId::Asv(0),
            AgentId::Asv(2),
            AgentId::Drifter(7),
        ] {
            assert_eq!(AgentId::parse(&a.key()), Some(a));
        }
        assert_eq!(AgentId::parse("drifter/x"), None);
        assert_eq!(AgentId::parse("intruder"), None);
        assert_eq!(AgentId::parse("asv"), None);
        assert_eq!(AgentId::Asv(1).key(), "asv/1");
    }
}
