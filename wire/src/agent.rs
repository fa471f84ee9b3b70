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
    /// A planner: the fleet's (0), or, when every vehicle plans on board, ASV n's own (n).
    Planner(u32),
    /// ASV n of the fleet (0 … asvs − 1).
    Asv(u32),
    Drifter(u32),
}

impl AgentId {
    /// The name used in keys and logs: `driver`, `env`, `planner` (planner 0, the fleet's:
    /// a one-planner run's keys are those it always had), `planner/1`, `asv/0`,
    /// `drifter/3`.
    pub fn key(&self) -> String {
        match self {
            AgentId::Driver => "driver".into(),
            AgentId::Env => "env".into(),
            AgentId::Planner(0) => "planner".into(),
            AgentId::Planner(n) => format!("planner/{n}"),
            AgentId::Asv(n) => format!("asv/{n}"),
            AgentId::Drifter(n) => format!("drifter/{n}"),
        }
    }

    /// The inverse of [`AgentId::key`].
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "driver" => AgentId::Driver,
            "env" => AgentId::Env,
            "planner" => AgentId::Planner(0),
            _ => match s.split_once('/')? {
                ("asv", n) => AgentId::Asv(n.parse().ok()?),
                // planner/0 is `planner`, its one name.
                ("planner", n) => AgentId::Planner(n.parse().ok().filter(|&n| n > 0)?),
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
            AgentId::Planner(0),
            AgentId::Planner(3),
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
        assert_eq!(
            (AgentId::Planner(0).key(), AgentId::Planner(2).key()),
            ("planner".into(), "planner/2".into())
        );
        assert_eq!(AgentId::parse("planner/0"), None, "planner 0 has one name");
    }
}
