//! Who sends and receives.

use serde::{Deserialize, Serialize};

/// An agent of the run. The order is the canonical order of senders at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize, schemars::JsonSchema)]
pub enum AgentId {
    /// The driver itself, for the notices it injects (an agent's process has died).
    Clock,
    Env,
    Planner,
    Asv,
    Drifter(u32),
}

impl AgentId {
    /// The name used in keys and logs: `env`, `planner`, `asv`, `drifter/3`.
    pub fn key(&self) -> String {
        match self {
            AgentId::Clock => "clock".into(),
            AgentId::Env => "env".into(),
            AgentId::Planner => "planner".into(),
            AgentId::Asv => "asv".into(),
            AgentId::Drifter(n) => format!("drifter/{n}"),
        }
    }

    /// The inverse of [`AgentId::key`].
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "clock" => AgentId::Clock,
            "env" => AgentId::Env,
            "planner" => AgentId::Planner,
            "asv" => AgentId::Asv,
            _ => AgentId::Drifter(s.strip_prefix("drifter/")?.parse().ok()?),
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
            AgentId::Clock,
            AgentId::Env,
            AgentId::Planner,
            AgentId::Asv,
            AgentId::Drifter(7),
        ] {
            assert_eq!(AgentId::parse(&a.key()), Some(a));
        }
        assert_eq!(AgentId::parse("drifter/x"), None);
        assert_eq!(AgentId::parse("intruder"), None);
    }
}
