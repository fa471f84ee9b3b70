//! Every JSON example in docs/bus.md decodes as the payload it shows, and every message
//! kind has one: the kinds are read from the messages' own JSON Schemas, so a new variant
//! without an example fails this test.

use std::collections::BTreeSet;

use driftfleet_bus::{Format, decode};
use driftfleet_mission::msg::{Body, Radio};
use driftfleet_runtime::{ClockMsg, Payload, Report};

/// The variant names of an externally tagged enum, from its JSON Schema.
fn variants<T: schemars::JsonSchema>() -> BTreeSet<String> {
    let schema = serde_json::to_value(schemars::schema_for!(T)).unwrap();
    let mut names = BTreeSet::new();
    for alt in schema["oneOf"].as_array().into_iter().flatten() {
        if let Some(unit) = alt["enum"].as_array() {
            names.extend(unit.iter().filter_map(|v| v.as_str().map(String::from)));
        } else if let Some(c) = alt["const"].as_str() {
            names.insert(c.to_string());
        } else if let Some(r) = alt["required"].as_array() {
            names.extend(r.iter().filter_map(|v| v.as_str().map(String::from)));
        }
    }
    assert!(!names.is_empty(), "no variants in {schema}");
    names
}

/// A value's variant name, as serde writes it.
fn name_of<T: serde::Serialize>(v: &T) -> String {
    match serde_json::to_value(v).unwrap() {
        serde_json::Value::String(s) => s,
        serde_json::Value::Object(m) => m.keys().next().unwrap().clone(),
        other => panic!("not an enum: {other}"),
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
    let mut seen: BTreeSet<(&str, String)> = BTreeSet::new();
    for b in &blocks {
        let p = match decode::<Payload>("default", Format::Json, b.as_bytes()) {
            Ok(p) => p,
            Err(e) => panic!("this example decodes as no payload ({e}):\n{b}"),
        };
        seen.insert(("Payload", name_of(&p)));
        match &p {
            Payload::Envelopes(batch) => {
                for e in batch {
                    seen.insert(("Body", name_of(&e.body)));
                    if let Body::Transmit { msg, .. } | Body::Received { msg, .. } = &e.body {
                        seen.insert(("Radio", name_of(msg)));
                    }
                }
            }
            Payload::Clock(m) => {
                seen.insert(("ClockMsg", name_of(m)));
            }
            Payload::Report(r) => {
                seen.insert(("Report", name_of(r)));
            }
        }
    }
    let mut missing = Vec::new();
    for (kind, all) in [
        ("Payload", variants::<Payload>()),
        ("Body", variants::<Body>()),
        ("Radio", variants::<Radio>()),
        ("ClockMsg", variants::<ClockMsg>()),
        ("Report", variants::<Report>()),
    ] {
        for v in all {
            if !seen.contains(&(kind, v.clone())) {
                missing.push(format!("{kind}::{v}"));
            }
        }
    }
    assert!(missing.is_empty(), "docs/bus.md has no example of {missing:?}");
}
