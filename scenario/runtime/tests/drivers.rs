//! The Zenoh runtime gives the in-memory driver's results bit for bit.

use std::sync::Arc;

use driftfleet_mission::{GilbertElliott, LinkConfig, MissionConfig, RangeModel, Strategy, run_mission_with};
use driftfleet_ocean::embedded;
use driftfleet_runtime::{ClockOptions, Topology, run_in_process};

fn short_mission() -> (Arc<driftfleet_ocean::FlowField>, MissionConfig) {
    let truth = Arc::new(embedded::norkyst(0).unwrap());
    let mut cfg = MissionConfig::paper(Strategy::AdaptiveDrifters, truth.grid().cell_size_m);
    cfg.asv_time_s = 45.0 * 60.0;
    cfg.drifter_life_s = 15.0 * 60.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    cfg.drifters = 3;
    (truth, cfg)
}

fn lossy() -> LinkConfig {
    LinkConfig {
        latency_s: 0.5,
        jitter_s: 1.5,
        loss: 0.0,
        burst: Some(GilbertElliott {
            p_good_to_bad: 0.05,
            p_bad_to_good: 0.2,
            loss_good: 0.0,
            loss_bad: 1.0,
        }),
        range: Some(RangeModel {
            comms_range_m: 400.0,
            critical_range_m: 150.0,
        }),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_process_over_zenoh_equals_in_memory_with_ideal_and_lossy_links() {
    for (name, link) in [("ideal", LinkConfig::IDEAL), ("lossy", lossy())] {
        let (truth, mut cfg) = short_mission();
        cfg.comms.link = link;
        let memory = run_mission_with(truth.clone(), &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
        let zenoh = run_in_process(
            truth,
            &cfg,
            &format!("test-{name}"),
            &ClockOptions::default(),
            &Topology::Mesh,
            Box::new(|| 0.0),
        )
        .await
        .unwrap();
        assert_eq!(memory.first_difference(&zenoh.result), None, "{name}");
        assert!(
            memory.updates.len() > 5 && memory.drifters.len() >= 2,
            "{name}: {} updates, {} drifters",
            memory.updates.len(),
            memory.drifters.len()
        );
        if name == "lossy" {
            let dropped: u64 = memory.links.iter().map(|l| l.counters.dropped()).sum();
            assert!(dropped > 0, "the lossy links dropped nothing");
        }
        eprintln!("{name}: {} steps, {:?}", zenoh.steps, zenoh.stats);
    }
}
