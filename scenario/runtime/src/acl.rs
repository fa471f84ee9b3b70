//! Who may say what on a run's keys: the identities of a fleet (the common names of its
//! TLS certificates) and the access-control rules and size filters a Zenoh router
//! enforces for them, generated from the run's agents so that they cannot drift from the
//! fleet. Deny by default; each identity is allowed what its role puts, declares and
//! asks (docs/security.md has the table). The rules are data (JSON, as a Zenoh router's
//! configuration takes them); only the bus opens a router with them.

use driftfleet_wire::{AgentId, KeySpace};
use serde_json::{Value, json};

/// A router's identity: `launch`'s, the shore station's and the ASV's
/// (deploy/zenoh/*.json5). Routers pass each other's traffic: every key of the run.
pub const ROUTERS: [&str; 3] = ["router", "router-shore", "router-asv"];
/// The crew's screen: reads deploy orders, tokens and the epoch (`driftfleet status`).
pub const CREW: &str = "crew";
/// `driftfleet run --record`'s session when it is a router's client: reads everything.
pub const RECORDER: &str = "recorder";

/// The identity of the process that runs `agent` (the clock for `None`):
/// `agent-{its key}` with `/` as `-` (`agent-asv-0`, `agent-planner`, `agent-clock`).
pub fn agent_identity(agent: Option<AgentId>) -> String {
    match agent {
        None | Some(AgentId::Driver) => "agent-clock".into(),
        Some(a) => format!("agent-{}", a.key().replace('/', "-")),
    }
}

/// Real drifter `id`'s device (its GPS peer, or `agent replay-drifter`): `drifter-{id}`,
/// apart from the run's agent for it (`agent-drifter-{id}`), which may say more.
pub fn device_identity(id: u32) -> String {
    format!("drifter-{id}")
}

/// Every identity a fleet's certificates are made for: the agents and the clock, each
/// real drifter's device, the routers, the crew and the recorder.
pub fn identities(agents: &[AgentId], real_drifters: &[u32]) -> Vec<String> {
    std::iter::once(agent_identity(None))
        .chain(agents.iter().map(|a| agent_identity(Some(*a))))
        .chain(real_drifters.iter().map(|&d| device_identity(d)))
        .chain(ROUTERS.iter().map(|s| s.to_string()))
        .chain([CREW.to_string(), RECORDER.to_string()])
        .collect()
}

/// What a router holds every identity to, for a run: `access_control` (deny by default)
/// and `low_pass_filter` (frames above `max_frame_bytes`, fixes, deploy orders and the
/// epoch above [`crate::limits::FIX_MAX_BYTES`], dropped at the router), as one
/// JSON5-readable object.
pub fn router_rules(keys: &KeySpace, agents: &[AgentId], real_drifters: &[u32], max_frame_bytes: usize) -> Value {
    let max_fix_bytes = crate::limits::FIX_MAX_BYTES;
    let p = keys.prefix();
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    // One policy per identity: its rules, in both flows as given.
    let mut grant = |id: &str, ingress: Vec<(&[&str], Vec<String>)>, egress: Vec<(&[&str], Vec<String>)>| {
        let mut names = Vec::new();
        for (flow, list) in [("ingress", ingress), ("egress", egress)] {
            for (k, (messages, key_exprs)) in list.into_iter().enumerate() {
                let rule = format!("{id}-{flow}-{k}");
                rules.push(json!({
                    "id": rule,
                    "messages": messages,
                    "flows": [flow],
                    "permission": "allow",
                    "key_exprs": key_exprs,
                }));
                names.push(rule);
            }
        }
        subjects.push(json!({ "id": id, "cert_common_names": [id] }));
        policies.push(json!({ "id": id, "rules": names, "subjects": [id] }));
    };
    const ALL: &[&str] = &[
        "put",
        "delete",
        "declare_subscriber",
        "query",
        "reply",
        "declare_queryable",
        "liveliness_token",
        "liveliness_query",
        "declare_liveliness_subscriber",
    ];
    let run_keys = || vec![format!("{p}/**")];
    let epoch = || vec![keys.epoch()];
    let alive_all = || vec![keys.alive_all()];
    for id in std::iter::once(None).chain(agents.iter().copied().map(Some)) {
        let me = id.unwrap_or(AgentId::Driver);
        let k = me.key();
        let mut ingress: Vec<(&[&str], Vec<String>)> = vec![
            // Its own frames, to anyone (the sender's name is the key's last part).
            (&["put"], vec![format!("{p}/**/inbox/{k}")]),
            (&["declare_subscriber"], vec![keys.inbox_all(me)]),
            (&["liveliness_token"], vec![keys.alive(me)]),
            (&["declare_liveliness_subscriber", "liveliness_query"], alive_all()),
            (&["query"], epoch()),
        ];
        match me {
            AgentId::Driver => ingress.push((&["declare_queryable", "reply"], epoch())),
            AgentId::Drifter(n) if real_drifters.contains(&n) => {
                ingress.push((&["declare_subscriber"], vec![keys.fix(n)]));
                ingress.push((
                    &["declare_liveliness_subscriber", "liveliness_query"],
                    vec![keys.peer(n)],
                ));
                ingress.push((&["put"], vec![keys.deploy(n)]));
            }
            _ => {}
        }
        // A member hears whatever it subscribed to of the run.
        grant(&agent_identity(id), ingress, vec![(ALL, run_keys())]);
    }
    for &n in real_drifters {
        grant(
            &device_identity(n),
            vec![
                (&["put"], vec![keys.fix(n)]),
                (&["liveliness_token"], vec![keys.peer(n)]),
                (&["query"], epoch()),
            ],
            // Whether anyone listens to its fixes, the clock's answer.
            vec![
                (&["declare_subscriber"], vec![keys.fix(n)]),
                (&["declare_queryable", "reply"], epoch()),
            ],
        );
    }
    for r in ROUTERS {
        grant(r, vec![(ALL, run_keys())], vec![(ALL, run_keys())]);
    }
    let deploys = || vec![format!("{p}/drifter/*/deploy")];
    grant(
        CREW,
        vec![
            (&["declare_subscriber"], deploys()),
            (&["declare_liveliness_subscriber", "liveliness_query"], run_keys()),
            (&["query"], epoch()),
        ],
        vec![
            (&["put"], deploys()),
            (&["liveliness_token"], run_keys()),
            (&["declare_queryable", "reply"], epoch()),
        ],
    );
    grant(
        RECORDER,
        vec![(&["declare_subscriber"], run_keys())],
        vec![(&["put"], run_keys())],
    );
    let size_filter = |id: &str, key_exprs: Vec<String>, size_limit: usize| {
        json!({
            "id": id,
            "flows": ["ingress"],
            "messages": ["put", "query", "reply"],
            "key_exprs": key_exprs,
            "size_limit": size_limit,
        })
    };
    json!({
        "access_control": {
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        },
        "low_pass_filter": [
            size_filter("frames", vec![format!("{p}/**/inbox/**")], max_frame_bytes),
            size_filter("fixes", vec![format!("{p}/drifter/*/fix")], max_fix_bytes),
            // Every other key of the run (deploy orders, the epoch) carries less than a fix.
            size_filter("others", vec![format!("{p}/drifter/*/deploy"), keys.epoch()], max_fix_bytes),
        ],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_identity_has_its_policy_and_a_device_may_put_only_its_own_fixes() {
        let keys = KeySpace::new("survey").unwrap();
        let agents = [AgentId::Env, AgentId::Planner(0), AgentId::Asv(0), AgentId::Drifter(3)];
        let ids = identities(&agents, &[3]);
        assert_eq!(
            ids,
            [
                "agent-clock",
                "agent-env",
                "agent-planner",
                "agent-asv-0",
                "agent-drifter-3",
                "drifter-3",
                "router",
                "router-shore",
                "router-asv",
                "crew",
                "recorder"
            ]
        );
        let r = router_rules(&keys, &agents, &[3], 1 << 20);
        let acl = &r["access_control"];
        assert_eq!(acl["default_permission"], "deny");
        let policies = acl["policies"].as_array().unwrap();
        assert_eq!(policies.len(), ids.len());
        let rules = acl["rules"].as_array().unwrap();
        let puts_of = |id: &str| -> Vec<String> {
            rules
                .iter()
                .filter(|r| {
                    r["id"].as_str().unwrap().starts_with(&format!("{id}-ingress"))
                        && r["messages"].as_array().unwrap().iter().any(|m| m == "put")
                })
                .flat_map(|r| {
                    r["key_exprs"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|k| k.as_str().unwrap().to_string())
                })
                .collect()
        };
        assert_eq!(puts_of("drifter-3"), ["driftfleet/v1/survey/drifter/3/fix"]);
        assert_eq!(puts_of("agent-planner"), ["driftfleet/v1/survey/**/inbox/planner"]);
        assert_eq!(
            puts_of("agent-drifter-3"),
            [
                "driftfleet/v1/survey/**/inbox/drifter/3",
                "driftfleet/v1/survey/drifter/3/deploy"
            ]
        );
        assert!(puts_of("crew").is_empty());
        assert_eq!(r["low_pass_filter"][0]["size_limit"], 1 << 20);
    }
}
