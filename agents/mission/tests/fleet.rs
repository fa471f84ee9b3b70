//! Fleets of ASVs: strips, drifters carried per vehicle, one planner planning its
//! vehicles around each other, and planners on board that share their samples over a
//! lossy link until their models are the same.

use std::collections::BTreeSet;

use driftfleet_estimate::Gp;
use driftfleet_mission::{
    LinkConfig, MissionConfig, MissionResult, Planning, SampleSource, Strategy, VehicleSettings, run_mission,
};
use driftfleet_ocean::{FlowField, embedded};
use driftfleet_wire::AgentId;

fn truth() -> FlowField {
    embedded::norkyst(3).unwrap()
}

fn fleet(strategy: Strategy, asvs: usize, minutes: f64) -> MissionConfig {
    let mut cfg = MissionConfig::paper(strategy, 5.0);
    cfg.asvs = asvs;
    cfg.asv_time_s = minutes * 60.0;
    cfg.drifter_life_s = 1.5 * minutes * 60.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    cfg.drifters = 2;
    cfg
}

fn run(cfg: &MissionConfig) -> MissionResult {
    run_mission(&truth(), cfg, Box::new(|| 0.0), &mut |_| {}).unwrap()
}

/// The cells a vehicle's path entered.
fn cells(truth: &FlowField, path: &[driftfleet_ocean::Point]) -> BTreeSet<(usize, usize)> {
    path.iter().filter_map(|p| truth.grid().cell_of(*p)).collect()
}

#[test]
fn each_vehicle_mows_its_own_strip_and_drops_the_drifters_it_carries() {
    let t = truth();
    let cols = t.grid().cols;
    let r = run(&fleet(Strategy::Lawnmower { lane_spacing_cells: 10 }, 2, 20.0));
    assert_eq!(r.asv_paths.len(), 2);
    for (k, path) in r.asv_paths.iter().enumerate() {
        let strip = (k * cols / 2)..((k + 1) * cols / 2);
        let c = cells(&t, path);
        assert!(c.len() > 100, "ASV {k} drove {} cells", c.len());
        assert!(
            c.iter().all(|(i, _)| strip.contains(i)),
            "ASV {k} left its strip {strip:?}"
        );
    }
    // Every sample is named by the vehicle that took it.
    for k in 0..2 {
        assert!(r.delivered.iter().any(|d| d.source == SampleSource::Asv(k)));
    }
    // Drifters at the start: ASV 0 drops 0 and 1, ASV 1 drops 2 and 3, each in its strip
    // (the start leg crosses the strip).
    let r = run(&fleet(Strategy::DriftersAtStart, 2, 20.0));
    assert_eq!(r.drifters.len(), 4);
    for d in &r.drifters {
        let k = d.drifter as usize / 2;
        let (i, _) = t.grid().cell_of(d.fixes[0].1).unwrap();
        let strip = (k * cols / 2)..((k + 1) * cols / 2);
        assert!(strip.contains(&i), "drifter {} released at column {i}", d.drifter);
    }
}

#[test]
fn one_planner_plans_its_vehicles_around_each_other() {
    let t = truth();
    // Two vehicles starting side by side in the middle, both adaptive: without the other's
    // plan in its reward map each would head for the same unknown water.
    let mut cfg = fleet(Strategy::Adaptive, 2, 30.0);
    let mid = t.grid().cols / 2;
    cfg.vehicles = vec![
        VehicleSettings {
            start_cell: Some((mid - 1, 0)),
            ..VehicleSettings::default()
        },
        VehicleSettings {
            start_cell: Some((mid + 1, 0)),
            ..VehicleSettings::default()
        },
    ];
    let r = run(&cfg);
    let (a, b) = (cells(&t, &r.asv_paths[0]), cells(&t, &r.asv_paths[1]));
    let shared = a.intersection(&b).count();
    println!("cells: {} and {}, {shared} in common", a.len(), b.len());
    assert!(a.len() > 300 && b.len() > 300);
    assert!(
        (shared as f64) < 0.05 * a.len().min(b.len()) as f64,
        "{shared} cells driven by both of {} and {}",
        a.len(),
        b.len()
    );
    // And the run is the same run again.
    assert_eq!(run(&cfg).first_difference(&r), None);
}

#[test]
fn planners_on_board_share_every_sample_once_and_end_with_the_fleets_model() {
    let t = truth();
    let mut cfg = fleet(Strategy::DriftersAtStart, 2, 20.0);
    cfg.comms.planning = Planning::OnBoard;
    // Half of everything between the vehicles is lost, in bursts of ten on average.
    cfg.comms.vehicle_link = Some(LinkConfig::parse("burst=0.1/0.1/0/1").unwrap());
    let r = run(&cfg);
    assert_eq!(r.planners.len(), 2);
    // Each sample reached its own vehicle's planner once (their union is the run's).
    let all: Vec<_> = r.delivered.iter().map(|d| d.sample).collect();
    let mut gp = Gp::new(*t.grid(), t.water().to_vec(), cfg.gp).unwrap();
    gp.add(&all).unwrap();
    let fleet_digest = gp.information().map(|i| i.digest());
    let repeats: u64 = r.planners.iter().map(|p| p.increments_repeated).sum();
    println!(
        "{} samples; increments added {:?}, repeats dropped {repeats}",
        all.len(),
        r.planners.iter().map(|p| p.increments_added).collect::<Vec<_>>()
    );
    assert!(repeats > 0, "the lossy link made the planners say things again");
    let between =
        |l: &&driftfleet_mission::LinkReport| matches!((l.from, l.to), (AgentId::Planner(_), AgentId::Planner(_)));
    let dropped: u64 = r.links.iter().filter(between).map(|l| l.counters.dropped()).sum();
    assert!(dropped > 10, "{dropped} shares lost");
    let fleet_rmse = driftfleet_mission::rmse(&t, &gp.posterior()).vector_mps;
    for p in &r.planners {
        // Once everything is delivered, the same statistics bit for bit: each increment
        // counted once, whatever the radio repeated.
        assert_eq!(p.samples as usize, all.len(), "planner {}", p.planner);
        assert_eq!(p.statistics_digest, fleet_digest, "planner {}", p.planner);
        let last = p.scores.last().unwrap().rmse.vector_mps;
        assert!(
            (last - fleet_rmse).abs() <= 0.01 * fleet_rmse,
            "planner {}: {last} against {fleet_rmse}",
            p.planner
        );
    }
    // While the link still held some back, the two models differed.
    let differ = r.planners[0]
        .scores
        .iter()
        .zip(&r.planners[1].scores)
        .any(|(a, b)| a.samples != b.samples);
    assert!(differ, "the planners' models differed along the way");
}

#[test]
fn updates_of_thousands_of_samples_travel_as_statistics_and_the_models_still_meet() {
    // Forty drifters a vehicle, all dropped at the start: the first updates assimilate
    // thousands of point samples, whose statistics are the fewer bytes; the later ones a
    // few hundred, which travel as they are.
    let t = truth();
    let mut cfg = fleet(Strategy::DriftersAtStart, 2, 15.0);
    cfg.drifters = 40;
    cfg.comms.planning = Planning::OnBoard;
    cfg.comms.vehicle_link = Some(LinkConfig::parse("burst=0.1/0.1/0/1").unwrap());
    let r = run(&cfg);
    let all: Vec<_> = r.delivered.iter().map(|d| d.sample).collect();
    let mut gp = Gp::new(*t.grid(), t.water().to_vec(), cfg.gp).unwrap();
    gp.add(&all).unwrap();
    let fleet_digest = gp.information().map(|i| i.digest());
    let as_statistics: u64 = r.planners.iter().map(|p| p.increments_as_statistics).sum();
    let added: u64 = r.planners.iter().map(|p| p.increments_added).sum();
    println!(
        "{} samples; {added} increments added, {as_statistics} made as statistics",
        all.len()
    );
    assert!(as_statistics > 0, "no update was large enough for statistics");
    assert!(added > as_statistics, "and the smaller ones went as samples");
    for p in &r.planners {
        assert_eq!(p.samples as usize, all.len(), "planner {}", p.planner);
        assert_eq!(p.statistics_digest, fleet_digest, "planner {}", p.planner);
    }
}
