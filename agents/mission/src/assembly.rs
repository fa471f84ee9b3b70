//! A mission's results from the reports the driver received at the end: the environment's
//! record of the world and the medium, the planner's model and decisions, each drifter's
//! store. A pure function: every driver (the in-memory loop, the clock over the bus)
//! collects the envelopes addressed to it and hands them here; no agent assembles.

use std::collections::BTreeMap;

use driftfleet_estimate::Posterior;
use driftfleet_ocean::{FlowField, Point};
use driftfleet_wire::AgentId;

use crate::msg::{Body, Envelope};
use crate::report::{PlannerScore, Report, point};
use crate::{
    DeliveredSample, DrifterComms, DrifterRun, MissionConfig, MissionError, MissionResult, Outage, PlannerSummary,
    Planning,
};

/// The results of a run on `truth` with `cfg` from what was sent to the driver: one report
/// from the environment, the planner and each drifter, each taken from its own sender (the
/// first of each, should a sender's process started again send its own again). A drifter
/// without a report was lost before it could send one: after the survey's end, or the
/// environment would have counted it; its outage starts at the end (the driver's notice of
/// the loss is not kept, and no sample is made after the end). A run without the
/// environment's or the planner's report has no results.
pub fn assemble(
    truth: &FlowField,
    cfg: &MissionConfig,
    to_driver: Vec<Envelope>,
) -> Result<MissionResult, MissionError> {
    let mut env = None;
    let mut planner_reports: BTreeMap<u32, Report> = BTreeMap::new();
    let mut drifter_reports: BTreeMap<u32, Report> = BTreeMap::new();
    for e in to_driver {
        let Body::Report(r) = e.body else { continue };
        match (e.from, *r) {
            (AgentId::Env, r @ Report::Env { .. }) => {
                env.get_or_insert(r);
            }
            (AgentId::Planner(k), r @ Report::Planner { .. }) => {
                planner_reports.entry(k).or_insert(r);
            }
            (AgentId::Drifter(n), r @ Report::Drifter { drifter, .. }) if n == drifter => {
                drifter_reports.entry(drifter).or_insert(r);
            }
            // Another agent's kind of report: not this sender's to give.
            _ => {}
        }
    }
    let Some(Report::Env {
        runs,
        links,
        asv_paths,
        updates,
        announced,
        mut lost,
        mut outages,
        end_s,
        failure,
        planner_scores,
    }) = env
    else {
        return Err(MissionError::Agent {
            agent: AgentId::Env.key(),
            reason: "the run stopped before the environment had reported".into(),
        });
    };
    if let Some((agent, reason)) = failure {
        return Err(MissionError::Agent {
            agent: agent.key(),
            reason,
        });
    }
    let announced: BTreeMap<u32, u64> = announced.into_iter().collect();
    let drifter_ids = cfg.drifter_ids();
    // Gone after the survey ended, before reporting.
    for &n in &drifter_ids {
        let a = AgentId::Drifter(n);
        if !drifter_reports.contains_key(&n) && !lost.contains(&a) {
            lost.push(a);
            outages.push(Outage {
                agent: a.key(),
                lost_s: end_s,
                back_s: None,
            });
        }
    }
    // Every planner's report (one for the fleet, or one per ASV on board); planner 0's
    // model is the run's final estimate.
    for p in cfg.planner_ids() {
        let AgentId::Planner(k) = p else { continue };
        if !planner_reports.contains_key(&k) {
            return Err(MissionError::Agent {
                agent: p.key(),
                reason: "its report never reached the driver: its process was lost".into(),
            });
        }
    }
    let mut delivered = Vec::new();
    let mut decisions = Vec::new();
    let mut predicted: BTreeMap<u32, Vec<Point>> = BTreeMap::new();
    let mut tallies = Vec::new();
    let mut planners = Vec::new();
    let mut finals = None;
    for (k, r) in planner_reports {
        let Report::Planner {
            delivered: d,
            decisions: ds,
            final_mean_u,
            final_mean_v,
            final_variance,
            final_reward,
            samples,
            rows,
            predicted: p,
            tallies: t,
            statistics_digest,
            increments_added,
            increments_repeated,
            increments_as_statistics,
        } = r
        else {
            continue;
        };
        delivered.extend(d);
        decisions.extend(ds);
        predicted.extend(p.into_iter().map(|(n, t)| (n, t.into_iter().map(point).collect())));
        tallies.extend(t);
        let scores = if cfg.comms.planning == Planning::OnBoard {
            planner_scores.iter().filter(|s| s.planner == k).copied().collect()
        } else {
            updates
                .iter()
                .map(|u| PlannerScore {
                    planner: k,
                    t_s: u.t_s,
                    rmse: u.rmse,
                    samples: u.samples as u64,
                })
                .collect()
        };
        planners.push(PlannerSummary {
            planner: k,
            samples,
            statistics_digest,
            increments_added,
            increments_repeated,
            increments_as_statistics,
            scores,
        });
        if k == 0 {
            finals = Some((final_mean_u, final_mean_v, final_variance, final_reward, samples, rows));
        }
    }
    let Some((final_mean_u, final_mean_v, final_variance, final_reward, samples, rows)) = finals else {
        return Err(MissionError::Agent {
            agent: AgentId::Planner(0).key(),
            reason: "its report never reached the driver: its process was lost".into(),
        });
    };
    // In the order they reached a planner (one planner's are in order already).
    delivered.sort_by(|a, b| a.0.total_cmp(&b.0));
    decisions.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let delivered = delivered
        .into_iter()
        .map(|(t_s, source, s)| DeliveredSample {
            t_s,
            source,
            sample: s.sample(),
        })
        .collect();
    let drifters = runs
        .into_iter()
        .map(|r| DrifterRun {
            drifter: r.drifter,
            released_s: r.released_s,
            fixes: r.fixes.into_iter().map(|(t, p)| (t, point(p))).collect(),
            predicted: predicted.remove(&r.drifter).unwrap_or_default(),
        })
        .collect();
    let drifter_comms = drifter_ids
        .iter()
        .map(|&n| {
            let tally = tallies.iter().find(|t| t.drifter == n);
            let received = tally.map_or(0, |t| t.received);
            let lost = lost.contains(&AgentId::Drifter(n));
            let (made, overflowed, rejected) = match drifter_reports.get(&n) {
                Some(Report::Drifter {
                    made,
                    overflowed,
                    rejected,
                    ..
                }) => (*made, *overflowed, rejected.clone()),
                // Its process is gone: what it put on the air is all that is known
                // (samples made after its last transmission are known to nobody).
                _ => (
                    announced
                        .get(&n)
                        .copied()
                        .unwrap_or(0)
                        .max(tally.map_or(0, |t| t.newest)),
                    0,
                    Vec::new(),
                ),
            };
            DrifterComms {
                drifter: n,
                made,
                received,
                unsent: made.saturating_sub(received),
                overflowed,
                lost,
                rejected,
            }
        })
        .collect();
    Ok(MissionResult {
        strategy: cfg.strategy.name(),
        updates,
        asv_paths: asv_paths
            .into_iter()
            .map(|p| p.into_iter().map(point).collect())
            .collect(),
        delivered,
        drifters,
        decisions,
        final_posterior: Posterior {
            grid: *truth.grid(),
            water: truth.water().to_vec(),
            mean_u: final_mean_u,
            mean_v: final_mean_v,
            mean_scalar: None,
            variance: final_variance,
            samples: samples as usize,
            rows: rows as usize,
        },
        final_reward,
        end_s,
        links,
        drifter_comms,
        lost: lost.iter().map(|a| a.key()).collect(),
        outages,
        planners,
    })
}
