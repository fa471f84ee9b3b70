//! `run --record FILE.mcap` then `replay FILE.mcap`: the recording holds every envelope
//! the run put on the bus, each channel with its JSON Schema and each message JSON (what
//! Foxglove needs), and the replay gives the run's results exactly.

use driftfleet_test_support::{Exe, deterministic_outputs};

const EXE: Exe = Exe(env!("CARGO_BIN_EXE_driftfleet"));

#[test]
fn a_recorded_run_replays_to_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let (live, again, rec) = (
        dir.path().join("live"),
        dir.path().join("again"),
        dir.path().join("run.mcap"),
    );
    let run: Vec<&std::ffi::OsStr> = ["run", "--field", "norkyst:3", "--asv-time", "15min", "--drifters", "2"]
        .into_iter()
        .chain(["--seed", "5", "--links", "latency=0.5,jitter=1,loss=0.2"])
        .map(|a| a.as_ref())
        .chain(["--record".as_ref(), rec.as_os_str(), "--out".as_ref(), live.as_os_str()])
        .collect();
    EXE.ok("run --record", run);
    EXE.ok(
        "replay",
        ["replay".as_ref(), rec.as_os_str(), "--out".as_ref(), again.as_os_str()],
    );
    assert_eq!(deterministic_outputs(&again), deterministic_outputs(&live));

    let bytes = std::fs::read(&rec).unwrap();
    let mut envelopes = 0u64;
    let mut topics = std::collections::BTreeSet::new();
    let mut schemas = std::collections::BTreeSet::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().expect("every channel has a schema");
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(m.channel.message_encoding, "json");
        let _: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        let _: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        if schema.name == "driftfleet.Envelope" {
            envelopes += 1;
        }
        topics.insert(m.channel.topic.clone());
        schemas.insert(schema.name.clone());
    }
    let bus = driftfleet_formats::run::read_bus(&live.join("bus.json")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(envelopes, bus.envelopes, "the recording missed envelopes");
    // The clock's orders to an agent, its report back, and envelopes between agents.
    for t in [
        "driftfleet/v1/default/scenario",
        "driftfleet/v1/default/asv/inbox/clock",
        "driftfleet/v1/default/clock/inbox/asv",
        "driftfleet/v1/default/planner/inbox/env",
    ] {
        assert!(topics.contains(t), "{t} not in {topics:?}");
    }
    for s in ["driftfleet.ClockMsg", "driftfleet.Report", "driftfleet.Envelope"] {
        assert!(schemas.contains(s), "{s} not in {schemas:?}");
    }
}
