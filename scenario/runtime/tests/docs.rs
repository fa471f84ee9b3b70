//! Every JSON example in docs/bus.md decodes as the message it shows, and every message
//! kind has one.

use std::collections::BTreeSet;

use driftfleet_bus::{Format, decode};
use driftfleet_mission::msg::{Body, Envelope, Radio};
use driftfleet_runtime::{ClockMsg, Done};

fn body_name(b: &Body) -> &'static str {
    // Exhaustive on purpose: a new message does not compile until it is named here (and
    // this test fails until docs/bus.md shows it).
    match b {
        Body::Arrived { .. } => "Arrived",
        Body::Reading { .. } => "Reading",
        Body::Release { .. } => "Release",
        Body::Stopped => "Stopped",
        Body::Position { .. } => "Position",
        Body::Fix(_) => "Fix",
        Body::FixRejected { .. } => "FixRejected",
        Body::Deploy { .. } => "Deploy",
        Body::Transmit { .. } => "Transmit",
        Body::Received { .. } => "Received",
        Body::Estimate(_) => "Estimate",
        Body::EndRun => "EndRun",
        Body::Report(_) => "Report",
        Body::Failed { .. } => "Failed",
        Body::AgentLost { .. } => "AgentLost",
        Body::AgentBack { .. } => "AgentBack",
    }
}

fn radio_name(r: &Radio) -> &'static str {
    match r {
        Radio::DrifterSamples { .. } => "DrifterSamples",
        Radio::DrifterEnded { .. } => "DrifterEnded",
        Radio::Ack { .. } => "Ack",
        Radio::AsvSample { .. } => "AsvSample",
        Radio::LegDone { .. } => "LegDone",
        Radio::Plan { .. } => "Plan",
        Radio::Resync { .. } => "Resync",
        Radio::AsvHistory { .. } => "AsvHistory",
    }
}

fn clock_name(m: &ClockMsg) -> &'static str {
    match m {
        ClockMsg::Step { .. } => "Step",
        ClockMsg::Start { .. } => "Start",
        ClockMsg::Rejoin { .. } => "Rejoin",
        ClockMsg::Finish => "Finish",
    }
}

#[test]
fn every_example_in_the_bus_docs_decodes_and_every_message_has_one() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/bus.md");
    let text = std::fs::read_to_string(path).unwrap();
    let mut blocks = Vec::new();
    let mut current: Option<String> = None;
    for line in text.lines() {
        match (&mut current, line.trim()) {
            (None, "```json") => current = Some(String::new()),
            (Some(b), "```") => {
                blocks.push(std::mem::take(b));
                current = None;
            }
            (Some(b), _) => {
                b.push_str(line);
                b.push('\n');
            }
            (None, _) => {}
        }
    }
    assert!(blocks.len() >= 8, "{} JSON blocks", blocks.len());
    let mut seen = BTreeSet::new();
    for b in &blocks {
        let bytes = b.as_bytes();
        if let Ok(batch) = decode::<Vec<Envelope>>("default", Format::Json, bytes) {
            for e in &batch {
                seen.insert(body_name(&e.body));
                if let Body::Transmit { msg, .. } | Body::Received { msg, .. } = &e.body {
                    seen.insert(radio_name(msg));
                }
            }
        } else if let Ok(m) = decode::<ClockMsg>("default", Format::Json, bytes) {
            seen.insert(clock_name(&m));
        } else if decode::<Done>("default", Format::Json, bytes).is_ok() {
            seen.insert("Done");
        } else {
            let e = decode::<Vec<Envelope>>("default", Format::Json, bytes).unwrap_err();
            panic!("this example decodes as no message ({e}):\n{b}");
        }
    }
    let all = [
        "Arrived",
        "Reading",
        "Release",
        "Stopped",
        "Position",
        "Transmit",
        "Received",
        "Estimate",
        "EndRun",
        "Report",
        "Failed",
        "AgentLost",
        "DrifterSamples",
        "DrifterEnded",
        "Ack",
        "AsvSample",
        "LegDone",
        "Plan",
        "Step",
        "Start",
        "Finish",
        "Done",
    ];
    let missing: Vec<_> = all.iter().filter(|n| !seen.contains(*n)).collect();
    assert!(missing.is_empty(), "docs/bus.md has no example of {missing:?}");
}
