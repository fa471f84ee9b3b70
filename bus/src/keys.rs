//! The key space: `driftfleet/v1/{run}/{entity}/{subject}`, where an entity is `env`,
//! `planner`, `asv`, `clock` or `drifter/{id}`, so that one router can carry many runs
//! side by side and a subscriber sees only its own run. docs/keys.md lists every key.

use thiserror::Error;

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
        Ok(Self { run: run.to_string() })
    }

    pub fn run(&self) -> &str {
        &self.run
    }

    /// `driftfleet/v1/{run}`.
    pub fn prefix(&self) -> String {
        format!("driftfleet/{KEY_VERSION}/{}", self.run)
    }

    /// Where `from` puts a message for `to`: `…/{to}/inbox/{from}`.
    pub fn inbox(&self, to: &str, from: &str) -> String {
        format!("{}/{to}/inbox/{from}", self.prefix())
    }

    /// Everything sent to `to`.
    pub fn inbox_all(&self, to: &str) -> String {
        format!("{}/{to}/inbox/**", self.prefix())
    }

    /// The sender named by an inbox key, if `key` is one of `to`'s.
    pub fn inbox_sender<'k>(&self, to: &str, key: &'k str) -> Option<&'k str> {
        let head = format!("{}/{to}/inbox/", self.prefix());
        key.strip_prefix(head.as_str())
    }

    /// An agent's liveliness token: present while its process is up.
    pub fn alive(&self, entity: &str) -> String {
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

    /// The entity named by a key under this run (`…/{entity}/{subject}`), if any.
    pub fn entity_of<'k>(&self, key: &'k str, subject: &str) -> Option<&'k str> {
        let rest = key.strip_prefix(self.prefix().as_str())?.strip_prefix('/')?;
        rest.strip_suffix(subject)?.strip_suffix('/')
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_name_the_run_the_entity_and_the_sender() {
        let k = KeySpace::new("study-3.a").unwrap();
        assert_eq!(
            k.inbox("drifter/2", "env"),
            "driftfleet/v1/study-3.a/drifter/2/inbox/env"
        );
        assert_eq!(
            k.inbox_sender("drifter/2", &k.inbox("drifter/2", "planner")),
            Some("planner")
        );
        assert_eq!(k.inbox_sender("asv", &k.inbox("drifter/2", "planner")), None);
        assert_eq!(k.entity_of(&k.alive("drifter/7"), "alive"), Some("drifter/7"));
        assert_eq!(k.entity_of(&k.alive("env"), "alive"), Some("env"));
        assert_eq!(k.entity_of("driftfleet/v1/other/env/alive", "alive"), None);
    }

    #[test]
    fn run_names_that_would_break_a_key_are_refused() {
        for bad in ["", "a/b", "a*", "**", "$x", "a b", "..", &"x".repeat(65)] {
            let e = KeySpace::new(bad).unwrap_err().to_string();
            assert!(e.contains("expected 1 to 64 characters"), "{bad}: {e}");
        }
    }
}
