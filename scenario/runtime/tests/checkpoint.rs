//! A checkpoint holds an agent's whole state: every agent of a lossy mission, saved to
//! bytes every few steps and taken up by agents built afresh from the settings, runs to
//! the results of the mission that was never interrupted, bit for bit. What the runtime
//! does for one process started again, done here to all of them, many times, in memory.

mod common;

use std::collections::BTreeMap;
use std::sync::Arc;

use driftfleet_bus::Blob;
use driftfleet_mission::agent::{Host, HostSaved, Round, Scheduler};
use driftfleet_mission::in_memory::build_agents;
use driftfleet_mission::{LinkConfig, MissionConfig, MissionResult, assemble, run_mission_with};
use driftfleet_ocean::FlowField;
use driftfleet_wire::AgentId;

fn lossy_mission() -> (Arc<FlowField>, MissionConfig) {
    let (truth, mut cfg) = common::short_mission(45.0, 15.0, 3);
    cfg.comms.link = LinkConfig::LOSSY;
    (truth, cfg)
}

/// Every host saved to bytes and loaded into hosts built afresh.
fn reload_all(hosts: &mut BTreeMap<AgentId, Host>, truth: &Arc<FlowField>, cfg: &MissionConfig) {
    let mut saved = BTreeMap::new();
    for (&id, h) in hosts.iter() {
        saved.insert(id, Blob::encode(&h.save()).unwrap());
    }
    for agent in build_agents(truth.clone(), cfg, Box::new(|| 0.0)).unwrap() {
        let id = agent.id();
        let mut fresh = Host::new(agent);
        let state: HostSaved = saved[&id].decode().unwrap();
        fresh.load(state).unwrap();
        hosts.insert(id, fresh);
    }
}

/// The in-memory lockstep loop, every host reloaded from its checkpoint every `every` steps.
fn run_reloading(truth: &Arc<FlowField>, cfg: &MissionConfig, every: u64) -> (MissionResult, u64) {
    let agents = build_agents(truth.clone(), cfg, Box::new(|| 0.0)).unwrap();
    let mut hosts: BTreeMap<AgentId, Host> = agents.into_iter().map(|a| (a.id(), Host::new(a))).collect();
    let mut sched = Scheduler::new(hosts.keys().copied());
    let (mut n, mut reloads) = (0u64, 0u64);
    let mut to_driver = Vec::new();
    while let Some(step) = sched.next_step() {
        if n > 0 && n % every == 0 {
            reload_all(&mut hosts, truth, cfg);
            reloads += 1;
        }
        let mut sent = Vec::new();
        for &(id, _) in &step.agents {
            let r = hosts
                .get_mut(&id)
                .unwrap()
                .step(step.t_s, step.phase, Round::Lockstep(n));
            sched.report(id, &r.deliveries(), r.next_wake, r.settle);
            sent.extend(r.sent);
        }
        for e in sent {
            if e.to == AgentId::Driver {
                to_driver.push(e);
            } else {
                hosts.get_mut(&e.to).unwrap().deliver(e);
            }
        }
        n += 1;
    }
    (assemble(truth, cfg, to_driver).unwrap(), reloads)
}

#[test]
fn every_agent_reloaded_from_its_checkpoint_every_few_steps_gives_the_same_results() {
    let (truth, cfg) = lossy_mission();
    let whole = run_mission_with(truth.clone(), &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
    assert!(whole.drifters.len() >= 2 && whole.updates.len() > 5);
    let dropped: u64 = whole.links.iter().map(|l| l.counters.dropped()).sum();
    assert!(dropped > 0, "the lossy links dropped nothing");
    // 97 steps apart: reloads land at every phase of a step cycle, mid-leg and mid-update.
    let (reloaded, reloads) = run_reloading(&truth, &cfg, 97);
    assert!(reloads > 20, "{reloads} reloads");
    assert_eq!(whole.first_difference(&reloaded), None, "after {reloads} reloads");
}
