//! The key space: `driftfleet/v1/{run}/{entity}/{subject}`, where an entity is an agent
//! (`env`, `planner`, `asv`, `clock`, `drifter/{id}`), so that one router can carry many
//! runs side by side and a subscriber sees only its own run. docs/bus.md lists every key;
//! [`KeySpace::parse`] is the one place a key is read back.

use thiserror::Error;

use crate::AgentId;

/// The version in every key; it changes when a message's meaning does.
pub const KEY_VERSION: &str = "v1";

#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum KeyError {
    #[error(
        "run name `{0}` is not usable in a key: expected 1 to 64 characters from letters, digits, `-`, `_` and `.`"
    )]
    RunName(String),
}

/// One run's keys.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeySpace {
    run: String,
    /// `driftfleet/v1/{run}`, made once: every frame's key is read against it.
    prefix: String,
}

/// A key of one run, read back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key<'k> {
    /// A frame for `to`'s inbox, put by `from` as the key names it (anyone can put on a
    /// key: a stranger's name is kept for the refusal's log line).
    Inbox { to: AgentId, from: &'k str },
    /// An agent's liveliness token.
    Alive(AgentId),
    /// A real drifter's fix (JSON).
    Fix(u32),
    /// The order to put real drifter `id` in the water (JSON).
    Deploy(u32),
    /// A real drifter device's own token.
    Peer(u32),
    /// The realtime clock's epoch (JSON).
    Epoch,
    /// A recording's scenario channel.
    Scenario,
}

impl KeySpace {
    pub fn new(run: &str) -> Result<Self, KeyError> {
        let ok = !run.is_empty()
            && run.len() <= 64
            && run
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
            && run != "."
            && run != "..";
        if !ok {
            return Err(KeyError::RunName(run.to_string()));
        }
        Ok(Self {
            run: run.to_string(),
            prefix: format!("driftfleet/{KEY_VERSION}/{run}"),
        })
    }

    pub fn run(&self) -> &str {
        &self.run
    }

    /// `driftfleet/v1/{run}`.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Where `from` puts a message for `to`: `…/{to}/inbox/{from}`.
    pub fn inbox(&self, to: AgentId, from: AgentId) -> String {
        format!("{}/{to}/inbox/{from}", self.prefix())
    }

    /// Everything sent to `to`.
    pub fn inbox_all(&self, to: AgentId) -> String {
        format!("{}/{to}/inbox/**", self.prefix())
    }

    /// An agent's liveliness token: present while its process is up.
    pub fn alive(&self, entity: AgentId) -> String {
        format!("{}/{entity}/alive", self.prefix())
    }

    pub fn alive_all(&self) -> String {
        format!("{}/**/alive", self.prefix())
    }

    /// Where real drifter `id` (a GPS peer, a replay) puts its fixes, as JSON.
    pub fn fix(&self, id: u32) -> String {
        format!("{}/drifter/{id}/fix", self.prefix())
    }

    /// Where the run puts the order to put real drifter `id` in the water, as JSON.
    pub fn deploy(&self, id: u32) -> String {
        format!("{}/drifter/{id}/deploy", self.prefix())
    }

    /// Real drifter `id`'s own liveliness token (its device, not the run's agent for it).
    pub fn peer(&self, id: u32) -> String {
        format!("{}/drifter/{id}/peer", self.prefix())
    }

    /// Served by a realtime clock: the UTC second mission time 0 is and the speed, as JSON.
    pub fn epoch(&self) -> String {
        format!("{}/clock/epoch", self.prefix())
    }

    /// Where a recording keeps the run's scenario.
    pub fn scenario(&self) -> String {
        format!("{}/scenario", self.prefix())
    }

    /// What `key` is, if it is one of this run's.
    pub fn parse<'k>(&self, key: &'k str) -> Option<Key<'k>> {
        let rest = key.strip_prefix(self.prefix.as_str())?.strip_prefix('/')?;
        if rest == "scenario" {
            return Some(Key::Scenario);
        }
        if rest == "clock/epoch" {
            return Some(Key::Epoch);
        }
        if let Some((to, from)) = rest.split_once("/inbox/") {
            return Some(Key::Inbox {
                to: AgentId::parse(to)?,
                from,
            });
        }
        let (entity, subject) = rest.rsplit_once('/')?;
        let drifter = || entity.strip_prefix("drifter/")?.parse::<u32>().ok();
        match subject {
            "alive" => AgentId::parse(entity).map(Key::Alive),
            "fix" => drifter().map(Key::Fix),
            "deploy" => drifter().map(Key::Deploy),
            "peer" => drifter().map(Key::Peer),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_reads_back_as_what_it_is() {
        let k = KeySpace::new("study-3.a").unwrap();
        let d2 = AgentId::Drifter(2);
        assert_eq!(k.inbox(d2, AgentId::Env), "driftfleet/v1/study-3.a/drifter/2/inbox/env");
        assert_eq!(
            k.parse(&k.inbox(d2, AgentId::Planner(0))),
            Some(Key::Inbox {
                to: d2,
                from: "planner"
            })
        );
        assert_eq!(
            k.parse("driftfleet/v1/study-3.a/env/inbox/intruder"),
            Some(Key::Inbox {
                to: AgentId::Env,
                from: "intruder"
            })
        );
        assert_eq!(
            k.parse(&k.alive(AgentId::Drifter(7))),
            Some(Key::Alive(AgentId::Drifter(7)))
        );
        assert_eq!(k.parse(&k.alive(AgentId::Env)), Some(Key::Alive(AgentId::Env)));
        assert_eq!(k.parse(&k.fix(7)), Some(Key::Fix(7)));
        assert_eq!(k.parse(&k.deploy(7)), Some(Key::Deploy(7)));
        assert_eq!(k.parse(&k.peer(7)), Some(Key::Peer(7)));
        assert_eq!(k.parse(&k.epoch()), Some(Key::Epoch));
        assert_eq!(k.parse(&k.scenario()), Some(Key::Scenario));
        for other in [
            "driftfleet/v1/other/env/alive",
            "driftfleet/v1/study-3.a/drifter/x/fix",
            "driftfleet/v1/study-3.a/boat/alive",
            "driftfleet/v1/study-3.a/drifter/7/fix/unparsed",
            "driftfleet/v1/study-3.a",
        ] {
            assert_eq!(k.parse(other), None, "{other}");
        }
    }

    #[test]
    fn run_names_that_would_break_a_key_are_refused() {
        for bad in ["", "a/b", "a*", "**", "$x", "a b", "..", &"x".repeat(65)] {
            let e = KeySpace::new(bad).unwrap_err().to_string();
            assert!(e.contains("expected 1 to 64 characters"), "{bad}: {e}");
        }
    }
}
