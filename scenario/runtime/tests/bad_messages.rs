//! Bad messages on a run's keys (garbage bytes, a wrong schema version, another run's
//! id) are counted and logged once per sender, and change nothing.

mod common;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use driftfleet_bus::{Format, Node, NodeConfig, encode_postcard};
use driftfleet_mission::msg::{Body, Envelope};
use driftfleet_mission::run_mission_with;
use driftfleet_runtime::{ClockOptions, Topology, free_port, run_in_process};
use driftfleet_wire::AgentId;
use driftfleet_wire::KeySpace;

/// A well-formed batch of one envelope, as a drifter would send it.
fn batch() -> Vec<Envelope> {
    vec![Envelope {
        from: AgentId::Drifter(0),
        to: AgentId::Planner(0),
        seq: 1,
        step: 0,
        sent_s: 0.0,
        deliver_s: 0.0,
        body: Body::EndRun,
    }]
}

async fn inject(endpoint: String, run: String, stop: Arc<AtomicBool>) -> u64 {
    // The run's router opens after this task starts, and a client left to wait for it
    // retries with a growing backoff (1, 2, 4 s): a short run could end in between and
    // leave the open waiting for ever. Try every 50 ms instead, for at most 60 s.
    let config = NodeConfig {
        wait_for_router: false,
        ..NodeConfig::client(&endpoint)
    };
    let opened = tokio::time::timeout(Duration::from_secs(60), async {
        loop {
            match Node::open(&config).await {
                Ok(node) => break node,
                Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
            }
        }
    })
    .await;
    let Ok(node) = opened else { return 0 };
    let keys = KeySpace::new(&run).unwrap();
    let mut clock = node.presence(&keys.alive(AgentId::Driver)).await.unwrap();
    // Bounded, so that a run which ended before the injector saw it fails the test below
    // instead of hanging it.
    let seen = tokio::time::timeout(Duration::from_secs(30), async {
        while !clock.recv().await.is_some_and(|p| p.alive) {}
    })
    .await;
    if seen.is_err() {
        node.close().await;
        return 0;
    }
    let wrong_version = serde_json::to_vec(&serde_json::json!({
        "version": 2, "run": run, "body": []
    }))
    .unwrap();
    let foreign = encode_postcard("another-run", &batch()).unwrap();
    let mut rounds = 0;
    while !stop.load(Ordering::Relaxed) {
        let puts = [
            (
                keys.inbox(AgentId::Planner(0), AgentId::Drifter(0)),
                vec![0xff, 0x13, 0x37, 0x00],
                Format::Postcard,
            ),
            (
                keys.inbox(AgentId::Planner(0), AgentId::Drifter(0)),
                b"{not json".to_vec(),
                Format::Json,
            ),
            (
                format!("{}/env/inbox/intruder", keys.prefix()),
                wrong_version.clone(),
                Format::Json,
            ),
            (
                keys.inbox(AgentId::Planner(0), AgentId::Drifter(0)),
                foreign.clone(),
                Format::Postcard,
            ),
            (
                keys.inbox(AgentId::Asv(0), AgentId::Driver),
                vec![1, 2, 3],
                Format::Postcard,
            ),
            (
                keys.inbox(AgentId::Driver, AgentId::Drifter(1)),
                foreign.clone(),
                Format::Postcard,
            ),
        ];
        for (key, bytes, format) in puts {
            node.put(&key, bytes, format).await.unwrap();
        }
        rounds += 1;
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    node.close().await;
    rounds
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_messages_are_counted_logged_once_per_sender_and_change_nothing() {
    let (truth, cfg) = common::short_mission(20.0, 10.0, 2);
    let memory = run_mission_with(truth.clone(), &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();

    let endpoint = format!("tcp/127.0.0.1:{}", free_port().unwrap());
    let run = "bad-messages".to_string();
    let stop = Arc::new(AtomicBool::new(false));
    let injector = tokio::spawn(inject(endpoint.clone(), run.clone(), stop.clone()));
    let out = run_in_process(
        truth,
        &cfg,
        &run,
        &ClockOptions::default(),
        &Topology::Router(endpoint),
        Box::new(|| 0.0),
    )
    .await
    .unwrap();
    stop.store(true, Ordering::Relaxed);
    let rounds = injector.await.unwrap();
    assert!(rounds >= 3, "the injector ran {rounds} rounds");

    assert_eq!(memory.first_difference(&out.result), None);
    let count = |receiver: &str, sender: &str, kind: &str| {
        out.bad
            .iter()
            .filter(|b| b.receiver == receiver)
            .map(|b| {
                b.counts
                    .get(&(sender.to_string(), kind.to_string()))
                    .copied()
                    .unwrap_or(0)
            })
            .sum::<u64>()
    };
    for (receiver, sender, kind) in [
        ("planner", "drifter/0", "garbage"),
        ("planner", "drifter/0", "foreign-run"),
        ("env", "intruder", "version"),
        ("asv/0", "driver", "garbage"),
        ("driver", "drifter/1", "foreign-run"),
    ] {
        assert!(
            count(receiver, sender, kind) >= 2,
            "{receiver} counted {} {kind} messages from {sender}: {:?}",
            count(receiver, sender, kind),
            out.bad
        );
    }
    // One line per (receiver, sender), however many came.
    for b in &out.bad {
        let senders: std::collections::BTreeSet<&String> = b.counts.keys().map(|(s, _)| s).collect();
        assert_eq!(b.logged.len(), senders.len(), "{}: {:?}", b.receiver, b.logged);
    }
    let planner = out.bad.iter().find(|b| b.receiver == "planner").unwrap();
    let from_drifter = planner.logged.iter().filter(|l| l.contains("`drifter/0`")).count();
    assert_eq!(from_drifter, 1, "{:?}", planner.logged);
}
