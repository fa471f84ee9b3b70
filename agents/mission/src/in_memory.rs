//! The in-memory discrete-event driver: every agent in one thread, messages routed by
//! hand, time advanced by the shared [`Scheduler`]. The fast reference the Zenoh runtime
//! must reproduce, and what `driftfleet mission` runs.

use std::collections::BTreeMap;
use std::sync::Arc;

use driftfleet_ocean::FlowField;

use crate::agent::{Agent, Host, Round, Scheduler};
use crate::asv::AsvAgent;
use crate::drifter::DrifterAgent;
use crate::env::EnvAgent;
use crate::msg::{Body, Envelope};
use crate::planner::{PlannerAgent, Stopwatch};
use crate::{MissionConfig, MissionError, MissionResult};
use driftfleet_wire::AgentId;

/// Checks the config against the field: what every way of building agents does first.
fn check(truth: &FlowField, cfg: &MissionConfig) -> Result<(), MissionError> {
    let g = *truth.grid();
    cfg.validate(&g)?;
    for v in cfg.vehicles_on(&g) {
        if !truth.water()[g.index(v.start.0, v.start.1)] {
            return Err(MissionError::Stuck {
                asv: v.index,
                cell: v.start,
            });
        }
    }
    Ok(())
}

/// Every agent of a mission on `truth`, by id, after checking the config (nothing is
/// built: a process that runs one agent, or the clock, needs only the list).
pub fn agent_ids(truth: &FlowField, cfg: &MissionConfig) -> Result<Vec<AgentId>, MissionError> {
    check(truth, cfg)?;
    let mut ids = vec![AgentId::Env];
    ids.extend(cfg.planner_ids());
    ids.extend(cfg.asv_ids().map(AgentId::Asv));
    ids.extend(cfg.drifter_ids().into_iter().map(AgentId::Drifter));
    Ok(ids)
}

/// One agent of the mission, unchecked (the callers check first).
fn build(
    truth: &Arc<FlowField>,
    cfg: &MissionConfig,
    id: AgentId,
    stopwatch: Stopwatch,
) -> Result<Box<dyn Agent>, MissionError> {
    let g = *truth.grid();
    Ok(match id {
        AgentId::Env => Box::new(EnvAgent::new(truth.clone(), cfg)),
        AgentId::Planner(k) => Box::new(PlannerAgent::new(k, g, truth.water().to_vec(), cfg, stopwatch)?),
        AgentId::Asv(n) => Box::new(AsvAgent::new(n, g, cfg)),
        AgentId::Drifter(n) => Box::new(DrifterAgent::new(n, cfg)),
        AgentId::Driver => {
            return Err(MissionError::Config {
                name: "agent".into(),
                value: id.key(),
                expected: "an agent, not the driver".into(),
            });
        }
    })
}

/// Every agent of a mission on `truth`, after checking the config: the environment, the
/// planner, each ASV and one per drifter the strategy carries.
pub fn build_agents(
    truth: Arc<FlowField>,
    cfg: &MissionConfig,
    stopwatch: Stopwatch,
) -> Result<Vec<Box<dyn Agent>>, MissionError> {
    let mut stopwatch = Some(stopwatch);
    agent_ids(&truth, cfg)?
        .into_iter()
        .map(|id| {
            // Only planner 0 reads the stopwatch: the metrics' stage times are its.
            let watch = match id {
                AgentId::Planner(0) => stopwatch.take().expect("one planner"),
                _ => Box::new(|| 0.0),
            };
            build(&truth, cfg, id, watch)
        })
        .collect()
}

/// One agent by id, for a process that runs only it (the others are not built).
pub fn build_agent(
    truth: Arc<FlowField>,
    cfg: &MissionConfig,
    id: AgentId,
    stopwatch: Stopwatch,
) -> Result<Box<dyn Agent>, MissionError> {
    if !agent_ids(&truth, cfg)?.contains(&id) {
        let drifters = cfg.carried_drifters();
        return Err(MissionError::Config {
            name: "agent".into(),
            value: id.key(),
            expected: format!(
                "env, planner, asv/0 … asv/{}, or drifter/0 … drifter/{} (this run has {} ASVs carrying {drifters} drifters)",
                cfg.asvs.saturating_sub(1),
                drifters.saturating_sub(1),
                cfg.asvs,
            ),
        });
    }
    build(&truth, cfg, id, stopwatch)
}

/// Kills an agent at a simulated time (for studies of what losing one does).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kill {
    pub agent: AgentId,
    pub at_s: f64,
}

/// Starts a fresh agent mid-run in the place of one killed before (the planner's process
/// started again): it rejoins at the first step at or after `at_s`.
pub struct Restart {
    pub agent: Box<dyn Agent>,
    pub at_s: f64,
}

/// Runs `agents` to the end in memory and returns what they sent the driver (their
/// reports: [`crate::assemble`] makes the results of them). `kills` and `restarts` are
/// process faults at simulated times; `feed` are messages from outside the run (a recorded
/// real drifter's fixes, `external::track_feed`), delivered at their times; `progress(t_s)`
/// is called as simulated time moves.
pub fn run_agents(
    agents: Vec<Box<dyn Agent>>,
    kills: &[Kill],
    restarts: Vec<Restart>,
    feed: Vec<Envelope>,
    progress: &mut dyn FnMut(f64),
) -> Vec<Envelope> {
    let mut hosts: BTreeMap<AgentId, Host> = agents.into_iter().map(|a| (a.id(), Host::new(a))).collect();
    let mut sched = Scheduler::new(hosts.keys().copied());
    for e in feed {
        if let Some(h) = hosts.get_mut(&e.to) {
            sched.report(AgentId::Driver, &[(e.to, e.deliver_s)], None, false);
            h.deliver(e);
        }
    }
    let mut kills: Vec<Kill> = kills.to_vec();
    kills.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    let mut restarts = restarts;
    restarts.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
    let mut clock_seq = 0;
    let mut last_progress = f64::NEG_INFINITY;
    let mut n = 0u64;
    let mut to_driver = Vec::new();
    // The driver tells the environment, as the Zenoh runtime's clock does when a
    // liveliness token goes or comes back.
    let mut notify = |sched: &mut Scheduler, hosts: &mut BTreeMap<AgentId, Host>, n: u64, body: Body| {
        clock_seq += 1;
        let notice = Envelope {
            from: AgentId::Driver,
            to: AgentId::Env,
            seq: clock_seq,
            step: n,
            sent_s: sched.t_s(),
            deliver_s: sched.t_s(),
            body,
        };
        sched.report(AgentId::Driver, &[(AgentId::Env, notice.deliver_s)], None, false);
        if let Some(env) = hosts.get_mut(&AgentId::Env) {
            env.deliver(notice);
        }
    };
    loop {
        // A restart due joins between steps, so nothing sent before is counted for it; at
        // its own time when that falls in idle time.
        if let Some(r) = restarts.first()
            && !hosts.contains_key(&r.agent.id())
        {
            sched.skip_to(r.at_s);
        }
        if let Some(r) = restarts.first()
            && r.at_s <= sched.t_s()
            && !hosts.contains_key(&r.agent.id())
        {
            let r = restarts.remove(0);
            let id = r.agent.id();
            hosts.insert(id, Host::new(r.agent));
            sched.rejoin(id);
            notify(&mut sched, &mut hosts, n, Body::AgentBack { agent: id });
        }
        let Some(step) = sched.next_step() else { break };
        while let Some(k) = kills.first().copied()
            && k.at_s <= step.t_s
        {
            kills.remove(0);
            sched.remove(k.agent);
            hosts.remove(&k.agent);
            notify(&mut sched, &mut hosts, n, Body::AgentLost { agent: k.agent });
        }
        let mut sent = Vec::new();
        for &(id, expected) in &step.agents {
            let Some(host) = hosts.get_mut(&id) else { continue };
            debug_assert_eq!(host.received(), expected, "{id} has not received every message");
            let r = host.step(step.t_s, step.phase, Round::Lockstep(n));
            sched.report(id, &r.deliveries(), r.next_wake, r.settle);
            sent.extend(r.sent);
        }
        for e in sent {
            if e.to == AgentId::Driver {
                to_driver.push(e);
            } else if let Some(h) = hosts.get_mut(&e.to) {
                h.deliver(e);
            }
        }
        n += 1;
        if step.t_s >= last_progress + 60.0 {
            last_progress = step.t_s;
            progress(step.t_s);
        }
    }
    to_driver
}

/// Runs a whole mission on `truth` in memory with the config's links. `stopwatch()`
/// returns wall seconds (for stage times only); `progress(t_s)` is called as simulated
/// time moves.
pub fn run_mission_with(
    truth: Arc<FlowField>,
    cfg: &MissionConfig,
    stopwatch: Stopwatch,
    progress: &mut dyn FnMut(f64),
) -> Result<MissionResult, MissionError> {
    let agents = build_agents(truth.clone(), cfg, stopwatch)?;
    crate::assemble(&truth, cfg, run_agents(agents, &[], Vec::new(), Vec::new(), progress))
}

/// [`run_mission_with`] for a borrowed field.
pub fn run_mission(
    truth: &FlowField,
    cfg: &MissionConfig,
    stopwatch: Stopwatch,
    progress: &mut dyn FnMut(f64),
) -> Result<MissionResult, MissionError> {
    run_mission_with(Arc::new(truth.clone()), cfg, stopwatch, progress)
}
