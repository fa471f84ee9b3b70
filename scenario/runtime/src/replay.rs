//! `driftfleet replay`: a lockstep recording's envelopes and clock orders handed again to
//! fresh agents built from its scenario, and every answer (each envelope an agent sent,
//! each report to the clock) checked against the recording. An agent's state is a
//! function of what it was told: this checks it from outside, on any recording, without
//! running the transport. (`driftfleet rerun` runs a recording's mission again instead.)

use std::collections::BTreeMap;

use driftfleet_mission::agent::{Agent, Host, Round};
use driftfleet_mission::msg::{Body, Envelope};
use driftfleet_mission::report::Report;
use driftfleet_wire::AgentId;
use serde_json::Value;

use crate::RuntimeError;
use crate::protocol;
use crate::record::Replay;

/// What a replay checked.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Checked {
    pub agents: usize,
    pub steps: u64,
    /// Envelopes the agents sent again, each equal to the recorded one.
    pub envelopes: u64,
}

/// An envelope as compared: everything but the planner's stage wall times (which no run
/// repeats), in its estimates and in the environment's record of them.
fn comparable(e: &Envelope) -> Result<Value, RuntimeError> {
    let mut e = e.clone();
    match &mut e.body {
        Body::Estimate(m) => m.wall = [None; 4],
        Body::Report(r) => {
            if let Report::Env { updates, .. } = r.as_mut() {
                for u in updates {
                    u.wall = Default::default();
                }
            }
        }
        _ => {}
    }
    serde_json::to_value(&e).map_err(|x| RuntimeError::Replay(format!("envelope {} of {}: {x}", e.seq, e.from)))
}

/// Where two values first differ: the path to it and both values there (a whole report is
/// too long to read for the one number that moved).
fn first_difference(ours: &Value, recorded: &Value, path: &str) -> Option<String> {
    match (ours, recorded) {
        (Value::Object(a), Value::Object(b)) => {
            let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            keys.into_iter().find_map(|k| {
                let at = format!("{path}.{k}");
                match (a.get(k), b.get(k)) {
                    (Some(x), Some(y)) => first_difference(x, y, &at),
                    (x, y) => {
                        let shown = |v: Option<&Value>| v.map_or("absent".to_string(), Value::to_string);
                        Some(format!("{at} is {}, recorded {}", shown(x), shown(y)))
                    }
                }
            })
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => a
            .iter()
            .zip(b)
            .enumerate()
            .find_map(|(i, (x, y))| first_difference(x, y, &format!("{path}[{i}]"))),
        (Value::Array(a), Value::Array(b)) => Some(format!("{path} has {} entries, recorded {}", a.len(), b.len())),
        (a, b) if a != b => Some(format!("{path} is {a}, recorded {b}")),
        _ => None,
    }
}

/// Hands each of `agents` the envelopes `recording` holds for it and steps it as the clock
/// ordered; every agent whose answers differ from the recording is named in the error, with
/// its first difference (an agent handed what another answered otherwise answers otherwise
/// too: the environment scoring a forged estimate).
pub fn check_answers(recording: &Replay, agents: Vec<Box<dyn Agent>>) -> Result<Checked, RuntimeError> {
    if recording.orders.is_empty() {
        return Err(RuntimeError::Replay(
            "the recording holds no lockstep orders (a realtime run's answers depend on when messages arrived): `driftfleet rerun` runs its mission again".into(),
        ));
    }
    let mut mismatches = Vec::new();
    let mut recorded: BTreeMap<AgentId, Vec<&Envelope>> = BTreeMap::new();
    for e in &recording.envelopes {
        recorded.entry(e.from).or_default().push(e);
    }
    let mut checked = Checked {
        agents: 0,
        steps: 0,
        envelopes: 0,
    };
    for agent in agents {
        let id = agent.id();
        match check_one(recording, agent, recorded.remove(&id).unwrap_or_default(), &mut checked)? {
            None => checked.agents += 1,
            Some(what) => mismatches.push(format!("{id} answered otherwise: {what}")),
        }
    }
    if !mismatches.is_empty() {
        return Err(RuntimeError::Replay(mismatches.join("; ")));
    }
    if let Some((id, _)) = recorded.iter().find(|(id, _)| **id != AgentId::Driver) {
        return Err(RuntimeError::Replay(format!(
            "the recording holds envelopes from {id}, which the scenario does not build"
        )));
    }
    Ok(checked)
}

/// One agent handed its recorded inputs: its first answer that differs, if any.
fn check_one(
    recording: &Replay,
    agent: Box<dyn Agent>,
    mut theirs: Vec<&Envelope>,
    checked: &mut Checked,
) -> Result<Option<String>, RuntimeError> {
    let id = agent.id();
    let mut host = Host::new(agent);
    for e in recording.envelopes.iter().filter(|e| e.to == id) {
        host.deliver(e.clone());
    }
    let mut sent = Vec::new();
    let reports = recording.reports.get(&id).map_or(&[][..], Vec::as_slice);
    for (k, (n, step)) in recording.orders.get(&id).into_iter().flatten().enumerate() {
        let r = host.step(step.t_s, step.phase, Round::Lockstep(*n));
        let answer = protocol::Report::Stepped {
            n: *n,
            deliveries: r.deliveries(),
            next_wake: r.next_wake,
            settle: r.settle,
        };
        match reports.get(k) {
            Some(rec) if *rec == answer => {}
            Some(rec) => return Ok(Some(format!("step {n}: reported {answer:?}, recorded {rec:?}"))),
            None => return Ok(Some(format!("step {n}: reported {answer:?}, none recorded"))),
        }
        sent.extend(r.sent);
        checked.steps += 1;
    }
    theirs.sort_by_key(|e| e.seq);
    if sent.len() != theirs.len() {
        return Ok(Some(format!(
            "sent {} envelopes, {} recorded",
            sent.len(),
            theirs.len()
        )));
    }
    for (ours, rec) in sent.iter().zip(theirs) {
        let (a, b) = (comparable(ours)?, comparable(rec)?);
        if let Some(d) = first_difference(&a, &b, "") {
            return Ok(Some(format!(
                "envelope {} differs: {}",
                ours.seq,
                d.trim_start_matches('.')
            )));
        }
        checked.envelopes += 1;
    }
    Ok(None)
}
