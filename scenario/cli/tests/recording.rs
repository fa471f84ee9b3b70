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
        "rerun",
        ["rerun".as_ref(), rec.as_os_str(), "--out".as_ref(), again.as_os_str()],
    );
    assert_eq!(deterministic_outputs(&again), deterministic_outputs(&live));
    // Fresh agents handed the recorded messages answer as recorded.
    let out = EXE.ok("replay", ["replay".as_ref(), rec.as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("every one as recorded"), "{text}");
    // And a recording whose planner said otherwise is caught: one estimate's sample count
    // changed.
    let forged = dir.path().join("forged.mcap");
    forge(&rec, &forged);
    let out = EXE.command().arg("replay").arg(&forged).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("planner answered otherwise"), "{err}");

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
    // The clock's (the driver's) orders to an agent, its report back, and envelopes between agents.
    for t in [
        "driftfleet/v1/default/scenario",
        "driftfleet/v1/default/asv/0/inbox/driver",
        "driftfleet/v1/default/driver/inbox/asv/0",
        "driftfleet/v1/default/planner/inbox/env",
    ] {
        assert!(topics.contains(t), "{t} not in {topics:?}");
    }
    for s in ["driftfleet.ClockMsg", "driftfleet.Report", "driftfleet.Envelope"] {
        assert!(schemas.contains(s), "{s} not in {schemas:?}");
    }
}

/// `from` with the first planner estimate's `samples` one more.
fn forge(from: &std::path::Path, to: &std::path::Path) {
    let bytes = std::fs::read(from).unwrap();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(to).unwrap())).unwrap();
    let mut done = false;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let mut m = m.unwrap();
        let is_envelope = m
            .channel
            .schema
            .as_ref()
            .is_some_and(|s| s.name == "driftfleet.Envelope");
        if is_envelope && !done {
            let mut v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            if v["from"] == serde_json::json!({"Planner": 0})
                && let Some(n) = v["body"]["Estimate"]["samples"].as_u64()
            {
                v["body"]["Estimate"]["samples"] = (n + 1).into();
                m.data = serde_json::to_vec(&v).unwrap().into();
                done = true;
            }
        }
        w.write(&m).unwrap();
    }
    w.finish().unwrap();
    assert!(done, "no planner estimate in the recording");
}
