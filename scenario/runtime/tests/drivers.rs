//! The Zenoh runtime gives the in-memory driver's results bit for bit.

mod common;

use std::sync::Arc;

use driftfleet_mission::{LinkConfig, MissionConfig, Planning, Strategy, run_mission_with};
use driftfleet_runtime::{ClockOptions, Topology, run_in_process};

fn short_mission() -> (Arc<driftfleet_ocean::FlowField>, MissionConfig) {
    common::short_mission(45.0, 15.0, 3)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_process_over_zenoh_equals_in_memory_with_ideal_and_lossy_links() {
    // Sessions shared and sessions meshed over loopback sockets, each link kind once.
    let cases = [
        ("ideal", LinkConfig::IDEAL, Topology::Shared),
        ("lossy", LinkConfig::LOSSY, Topology::Mesh),
        ("lossy-shared", LinkConfig::LOSSY, Topology::Shared),
    ];
    for (name, link, topology) in cases {
        let (truth, mut cfg) = short_mission();
        cfg.comms.link = link;
        let memory = run_mission_with(truth.clone(), &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
        let zenoh = run_in_process(
            truth,
            &cfg,
            &format!("test-{name}"),
            &ClockOptions::default(),
            &topology,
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
        if link == LinkConfig::LOSSY {
            let dropped: u64 = memory.links.iter().map(|l| l.counters.dropped()).sum();
            assert!(dropped > 0, "the lossy links dropped nothing");
        }
        eprintln!("{name}: {} steps, {:?}", zenoh.steps, zenoh.stats);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fleet_over_zenoh_equals_in_memory_with_one_planner_and_with_planners_on_board() {
    // Three ASVs stepping in lockstep side by side (their messages race each other to the
    // environment), and planners on board sharing over a lossy vehicle link.
    for planning in [Planning::Fleet, Planning::OnBoard] {
        let (truth, mut cfg) = common::short_mission(15.0, 20.0, 2);
        cfg.strategy = Strategy::DriftersAtStart;
        cfg.asvs = 3;
        cfg.comms.planning = planning;
        cfg.comms.vehicle_link = Some(LinkConfig::parse("latency=0.5,jitter=1.5,burst=0.05/0.2/0/1").unwrap());
        let memory = run_mission_with(truth.clone(), &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
        let zenoh = run_in_process(
            truth,
            &cfg,
            &format!("test-fleet-{}", planning.name()),
            &ClockOptions::default(),
            &Topology::Shared,
            Box::new(|| 0.0),
        )
        .await
        .unwrap();
        assert_eq!(memory.first_difference(&zenoh.result), None, "{}", planning.name());
        assert_eq!((memory.asv_paths.len(), memory.drifters.len()), (3, 6));
        assert_eq!(memory.planners.len(), if planning == Planning::OnBoard { 3 } else { 1 });
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_realtime_clock_runs_the_mission_to_its_end() {
    let (truth, mut cfg) = short_mission();
    // Drifters in the water from the start whatever the decision would say in 20 min.
    cfg.strategy = Strategy::DriftersAtStart;
    cfg.asv_time_s = 20.0 * 60.0;
    cfg.drifter_life_s = 10.0 * 60.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    let memory = run_mission_with(truth.clone(), &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
    let opts = ClockOptions {
        clock: driftfleet_runtime::Clock::Realtime { speed: 100.0 },
        ..ClockOptions::default()
    };
    let started = std::time::Instant::now();
    let out = run_in_process(truth, &cfg, "test-realtime", &opts, &Topology::Mesh, Box::new(|| 0.0))
        .await
        .unwrap();
    let wall = started.elapsed().as_secs_f64();
    let r = &out.result;
    // 30 simulated minutes at 100× take 18 s of wall time, and no less.
    let end_s = r.updates.last().unwrap().t_s;
    assert!(wall >= 0.9 * end_s / 100.0, "{wall} s wall for {end_s} s");
    // Late is late (at 100× a 50 ms GP update is 5 simulated seconds, and a settle waits 10), so not the
    // lockstep numbers; but the same survey: drifters deployed with all their samples in,
    // and about as many ASV samples.
    eprintln!(
        "realtime: {wall:.1} s wall, {} updates, {} drifters, {:?}; lockstep {} updates, {} drifters",
        r.updates.len(),
        r.drifters.len(),
        r.drifter_comms,
        memory.updates.len(),
        memory.drifters.len()
    );
    assert!(!r.drifters.is_empty());
    assert!(r.lost.is_empty(), "{:?}", r.lost);
    for d in &r.drifter_comms {
        assert_eq!((d.received, d.unsent), (d.made, 0), "{d:?}");
    }
    let asv = |m: &driftfleet_mission::MissionResult| {
        m.delivered
            .iter()
            .filter(|s| matches!(s.source, driftfleet_mission::SampleSource::Asv(_)))
            .count() as f64
    };
    assert!(
        (asv(r) - asv(&memory)).abs() < 0.25 * asv(&memory),
        "{} vs {}",
        asv(r),
        asv(&memory)
    );
    assert!(r.updates.len() >= 3, "{} updates", r.updates.len());
}
