//! Store and forward under 30 % bursty loss and a stretch out of range, in the in-memory
//! driver (the Zenoh drivers give the same results: scenario/runtime/tests/drivers.rs).
//!
//! The planner runs at a shore station beside the ASV's start corner; a uniform current
//! sets towards that corner, so drifters dropped along the start line begin out of range
//! and drift into it. With store and forward every sample of every drifter arrives; without
//! it what was sent out of range or into a burst is lost and counted.

use driftfleet_mission::link::{GilbertElliott, LinkConfig, PlannerSite, RangeModel};
use driftfleet_mission::{MissionConfig, MissionResult, Strategy, run_mission};
use driftfleet_ocean::{FlowField, catalog};
use driftfleet_wire::AgentId;

fn truth() -> FlowField {
    // Towards the start corner, along the start line (from (0, 0) to 3/4 of the grid).
    catalog::build("uniform:u=-0.126,v=-0.081").unwrap()
}

fn config(store_and_forward: bool) -> MissionConfig {
    let mut cfg = MissionConfig::paper(Strategy::DriftersAtStart, 15.0);
    cfg.asv_time_s = 40.0 * 60.0;
    cfg.drifter_life_s = 100.0 * 60.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    cfg.drifters = 4;
    cfg.seed = 3;
    cfg.comms.store_and_forward = store_and_forward;
    cfg.comms.planner_site = PlannerSite::Shore { x_m: 10.0, y_m: 10.0 };
    cfg.comms.link = LinkConfig {
        latency_s: 0.5,
        jitter_s: 1.0,
        loss: 0.0,
        // π_bad = 0.06 / (0.06 + 0.14) = 0.3, every message lost while bad.
        burst: Some(GilbertElliott {
            p_good_to_bad: 0.06,
            p_bad_to_good: 0.14,
            loss_good: 0.0,
            loss_bad: 1.0,
        }),
        range: Some(RangeModel {
            comms_range_m: 300.0,
            critical_range_m: 30.0,
        }),
    };
    cfg
}

fn run(cfg: &MissionConfig) -> MissionResult {
    run_mission(&truth(), cfg, Box::new(|| 0.0), &mut |_| {}).unwrap()
}

/// Messages from drifters to the planner: (sent, lost to bursts, lost to range).
fn drifter_uplink(r: &MissionResult) -> (u64, u64, u64) {
    r.links
        .iter()
        .filter(|l| matches!(l.from, AgentId::Drifter(_)) && l.to == AgentId::Planner(0))
        .fold((0, 0, 0), |(s, b, g), l| {
            (
                s + l.counters.sent,
                b + l.counters.dropped_burst,
                g + l.counters.dropped_range,
            )
        })
}

#[test]
fn store_and_forward_delivers_every_sample_through_bursts_and_out_of_range() {
    let cfg = config(true);
    assert!((cfg.comms.link.burst.unwrap().mean_loss() - 0.3).abs() < 1e-12);
    let r = run(&cfg);
    let (sent, burst, range) = drifter_uplink(&r);
    // The impairments happened: drifters spent a stretch out of range, and about 30 % of
    // what range let through went into bursts (the chain steps only on messages in range).
    assert!(range as f64 > 0.3 * sent as f64, "{range} of {sent} lost to range");
    let in_range = (sent - range) as f64;
    assert!(
        (burst as f64 - 0.3 * in_range).abs() < 0.08 * in_range,
        "{burst} of {in_range} lost to bursts"
    );
    assert_eq!(r.drifter_comms.len(), cfg.drifters);
    for d in &r.drifter_comms {
        assert!(d.made > 100, "drifter {} made {}", d.drifter, d.made);
        assert_eq!(d.received, d.made, "drifter {}: {d:?}", d.drifter);
        assert_eq!((d.unsent, d.overflowed, d.lost), (0, 0, false), "{d:?}");
    }
    // Every sample the drifters made reached the planner, once.
    let delivered = r
        .delivered
        .iter()
        .filter(|s| matches!(s.source, driftfleet_mission::SampleSource::Drifter(_)))
        .count() as u64;
    assert_eq!(delivered, r.drifter_comms.iter().map(|d| d.made).sum::<u64>());
}

#[test]
fn without_store_and_forward_the_losses_are_counted() {
    let r = run(&config(false));
    let (_, burst, range) = drifter_uplink(&r);
    assert!(burst > 0 && range > 0, "{burst} {range}");
    let unsent: u64 = r.drifter_comms.iter().map(|d| d.unsent).sum();
    let made: u64 = r.drifter_comms.iter().map(|d| d.made).sum();
    // Out of range at the start and a 30 % loss rate: well over a third never arrive.
    assert!(unsent as f64 > 0.3 * made as f64, "{unsent} of {made} unsent");
    for d in &r.drifter_comms {
        assert_eq!(d.received + d.unsent, d.made, "{d:?}");
        assert!(!d.lost, "{d:?}");
    }
    let delivered = r
        .delivered
        .iter()
        .filter(|s| matches!(s.source, driftfleet_mission::SampleSource::Drifter(_)))
        .count() as u64;
    assert_eq!(delivered, made - unsent);
}
