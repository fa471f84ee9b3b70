//! Process faults in the in-memory driver (the Zenoh runtime's clock does the same when a
//! liveliness token goes and comes back: scenario/cli/tests/faults.rs): the planner's process
//! killed mid-run and a new one started takes the run up again from what the ASV and the
//! drifters still hold, while the ASV finishes the leg it was driving.

use std::sync::Arc;

use driftfleet_mission::in_memory::{Kill, Restart, build_agent, run_agents};
use driftfleet_mission::{MissionConfig, MissionResult, SampleSource, Strategy, assemble, build_agents};
use driftfleet_ocean::{FlowField, embedded};
use driftfleet_wire::AgentId;

fn truth() -> Arc<FlowField> {
    Arc::new(embedded::norkyst(0).unwrap())
}

fn config(strategy: Strategy) -> MissionConfig {
    let mut cfg = MissionConfig::paper(strategy, 15.0);
    cfg.asv_time_s = 40.0 * 60.0;
    cfg.drifter_life_s = 30.0 * 60.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    cfg.drifters = 3;
    cfg.seed = 5;
    cfg
}

fn run(cfg: &MissionConfig, kills: &[Kill], restarts: Vec<Restart>) -> MissionResult {
    let agents = build_agents(truth(), cfg, Box::new(|| 0.0)).unwrap();
    assemble(
        &truth(),
        cfg,
        run_agents(agents, kills, restarts, Vec::new(), &mut |_| {}),
    )
    .unwrap()
}

const LOST_S: f64 = 900.0;
const BACK_S: f64 = 1500.0;

fn faulted(cfg: &MissionConfig) -> MissionResult {
    let planner = build_agent(truth(), cfg, AgentId::Planner(0), Box::new(|| 0.0)).unwrap();
    run(
        cfg,
        &[Kill {
            agent: AgentId::Planner(0),
            at_s: LOST_S,
        }],
        vec![Restart {
            agent: planner,
            at_s: BACK_S,
        }],
    )
}

#[test]
fn a_planner_started_again_takes_the_run_up_from_what_the_asv_and_drifters_hold() {
    let cfg = config(Strategy::DriftersAtStart);
    let whole = run(&cfg, &[], Vec::new());
    let r = faulted(&cfg);
    // The results say how long it was gone, and it is not lost.
    assert!(r.lost.is_empty(), "{:?}", r.lost);
    assert_eq!(r.outages.len(), 1);
    let o = &r.outages[0];
    assert_eq!(o.agent, "planner");
    let back = o.back_s.expect("the planner came back");
    assert!((LOST_S..LOST_S + 10.0).contains(&o.lost_s), "{o:?}");
    assert!((BACK_S..BACK_S + 10.0).contains(&back), "{o:?}");
    assert!((o.gone_s(r.end_s) - (back - o.lost_s)).abs() < 1e-9);
    // No estimate while it was away; updates again after.
    assert!(!r.updates.iter().any(|u| u.t_s > o.lost_s && u.t_s < back));
    let after: Vec<_> = r.updates.iter().filter(|u| u.t_s >= back).collect();
    assert!(after.len() > 5, "{} updates after the restart", after.len());
    // The ASV finished the leg it was driving and waited: it moved while the planner was
    // away, by no more than one leg (F_n cells).
    let before = r.updates.iter().rfind(|u| u.t_s <= o.lost_s).unwrap();
    let moved = after[0].asv_distance_m - before.asv_distance_m;
    let leg_m = cfg.f_n as f64 * 5.0 * std::f64::consts::SQRT_2;
    assert!(moved > 0.0 && moved <= leg_m + 1e-9, "moved {moved} m while away");
    // Its state came back: every sample each drifter made reached the new planner (they
    // kept the acknowledged ones), and every ASV sample (from the ASV's history), once.
    for d in &r.drifter_comms {
        assert!(d.made > 50, "{d:?}");
        assert_eq!(d.received, d.made, "{d:?}");
    }
    let asv = r.delivered.iter().filter(|d| d.source == SampleSource::Asv(0)).count();
    assert_eq!(asv, r.asv_paths[0].len(), "one ASV sample per cell entered");
    let drifters = r.delivered.len() - asv;
    assert_eq!(drifters as u64, r.drifter_comms.iter().map(|d| d.made).sum::<u64>());
    assert_eq!(r.final_posterior.samples, r.delivered.len());
    // So the survey ends about where the one without a fault does (it lost 10 min of the
    // ASV's 40).
    let (a, b) = (
        whole.updates.last().unwrap().rmse.vector_mps,
        r.updates.last().unwrap().rmse.vector_mps,
    );
    assert!((b - a).abs() < 0.15 * a, "final RMSE {b} against {a} without the fault");
}

#[test]
fn a_lawnmower_planner_started_again_takes_the_pattern_up_near_the_asv() {
    let cfg = config(Strategy::Lawnmower { lane_spacing_cells: 4 });
    let whole = run(&cfg, &[], Vec::new());
    let r = faulted(&cfg);
    let back = r.outages[0].back_s.expect("the planner came back");
    // Picking the pattern up where the ASV is, not from its start: every leg after the
    // restart is one leg's length (no drive back to the corner), and the ASV covers the
    // distance of the run without the fault less what it waited (within a leg).
    let leg_m = cfg.f_n as f64 * 5.0;
    let after: Vec<f64> = r
        .updates
        .iter()
        .filter(|u| u.t_s >= back)
        .map(|u| u.asv_distance_m)
        .collect();
    assert!(after.len() > 5);
    for w in after.windows(2) {
        assert!(
            w[1] - w[0] <= leg_m * std::f64::consts::SQRT_2 + 1e-9,
            "a leg of {} m",
            w[1] - w[0]
        );
    }
    let waited = back - r.updates.iter().rfind(|u| u.t_s < back).unwrap().t_s;
    let (d_whole, d) = (
        whole.updates.last().unwrap().asv_distance_m,
        r.updates.last().unwrap().asv_distance_m,
    );
    assert!(
        (d_whole - waited * cfg.asv_speed_mps - d).abs() <= leg_m * 1.5,
        "{d} m against {d_whole} m, waited {waited} s"
    );
    let (a, b) = (
        whole.updates.last().unwrap().rmse.vector_mps,
        r.updates.last().unwrap().rmse.vector_mps,
    );
    assert!(b < 1.2 * a, "final RMSE {b} against {a}");
}

#[test]
fn a_planner_lost_for_good_leaves_the_run_without_results_and_says_so() {
    let cfg = config(Strategy::DriftersAtStart);
    let agents = build_agents(truth(), &cfg, Box::new(|| 0.0)).unwrap();
    let kill = Kill {
        agent: AgentId::Planner(0),
        at_s: LOST_S,
    };
    let sent = run_agents(agents, &[kill], Vec::new(), Vec::new(), &mut |_| {});
    let e = assemble(&truth(), &cfg, sent).unwrap_err();
    assert!(e.to_string().contains("planner"), "{e}");
}

#[test]
fn the_driver_makes_the_results_of_the_reports_it_received_and_says_what_is_missing() {
    use driftfleet_mission::msg::Body;
    use driftfleet_mission::report::Report;
    let cfg = config(Strategy::DriftersAtStart);
    let agents = build_agents(truth(), &cfg, Box::new(|| 0.0)).unwrap();
    let sent = run_agents(agents, &[], Vec::new(), Vec::new(), &mut |_| {});
    // One report each from the environment, the planner and every drifter, nothing else.
    let mut from: Vec<AgentId> = sent.iter().map(|e| e.from).collect();
    from.sort();
    let mut expected = vec![AgentId::Env, AgentId::Planner(0)];
    expected.extend((0..cfg.drifters as u32).map(AgentId::Drifter));
    expected.sort();
    assert_eq!(from, expected);
    assert!(sent.iter().all(|e| matches!(e.body, Body::Report(_))));
    let whole = assemble(&truth(), &cfg, sent.clone()).unwrap();
    assert!(whole.lost.is_empty() && whole.outages.is_empty());
    // The same reports in another order (a transport's), and each sent again with other
    // content after it (a sender's process started again): the first of each counts.
    let mut again = sent.clone();
    again.reverse();
    for e in &sent {
        let mut e = e.clone();
        if let Body::Report(r) = &mut e.body {
            match r.as_mut() {
                Report::Env { end_s, .. } => *end_s += 1.0,
                Report::Planner { samples, .. } => *samples += 1,
                Report::Drifter { made, .. } => *made += 1,
            }
        }
        again.push(e);
    }
    assert_eq!(assemble(&truth(), &cfg, again).unwrap().first_difference(&whole), None);
    // A report is its sender's own: drifter 2 cannot speak for drifter 1.
    let mut forged: Vec<_> = sent.iter().filter(|e| e.from != AgentId::Drifter(1)).cloned().collect();
    let mut as_other = sent.iter().find(|e| e.from == AgentId::Drifter(1)).unwrap().clone();
    as_other.from = AgentId::Drifter(2);
    forged.insert(0, as_other);
    let r = assemble(&truth(), &cfg, forged).unwrap();
    assert_eq!(r.lost, vec!["drifter/1".to_string()]);
    // A drifter whose report never came was lost after the end, before it could send one:
    // its samples are what it announced (all it made: it had drained), and its outage
    // starts at the end.
    let without = |gone: AgentId| -> Vec<_> { sent.iter().filter(|e| e.from != gone).cloned().collect() };
    let r = assemble(&truth(), &cfg, without(AgentId::Drifter(1))).unwrap();
    assert_eq!(r.lost, vec!["drifter/1".to_string()]);
    assert_eq!(r.outages.len(), 1);
    assert_eq!(r.outages[0].lost_s, r.end_s);
    let made = |r: &MissionResult| r.drifter_comms.iter().find(|d| d.drifter == 1).unwrap().clone();
    let d1 = made(&r);
    assert!(d1.lost, "{d1:?}");
    assert_eq!(d1.made, made(&whole).made);
    // Killed at the instant the survey ends, before the environment's end: the
    // environment counts it, and the results say when.
    let kill = Kill {
        agent: AgentId::Drifter(1),
        at_s: whole.end_s,
    };
    let r = run(&cfg, &[kill], Vec::new());
    assert_eq!(r.lost, vec!["drifter/1".to_string()]);
    assert_eq!(r.outages[0].lost_s, whole.end_s);
    // Without the environment's or the planner's report there are no results, and the
    // error names whose is missing.
    for gone in [AgentId::Env, AgentId::Planner(0)] {
        let e = assemble(&truth(), &cfg, without(gone)).unwrap_err().to_string();
        assert!(e.contains(&gone.key()), "{e}");
    }
    // The environment's report carries the run's failure: that is the error.
    let mut failed = sent.clone();
    for e in &mut failed {
        if let Body::Report(r) = &mut e.body
            && let Report::Env { failure, .. } = r.as_mut()
        {
            *failure = Some((AgentId::Planner(0), "the GP failed".into()));
        }
    }
    let e = assemble(&truth(), &cfg, failed).unwrap_err().to_string();
    assert!(e.contains("the GP failed"), "{e}");
}
