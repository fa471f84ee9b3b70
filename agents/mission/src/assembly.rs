//! A mission's results, from what the environment observed of the world and the medium
//! (its [`Record`]) and what the agents reported at the end. A pure function: the
//! environment keeps the record and collects the reports; this owns how they make a
//! [`MissionResult`].

use std::collections::BTreeMap;

use driftfleet_estimate::Posterior;
use driftfleet_ocean::{Grid, Point};
use driftfleet_wire::AgentId;

use crate::link::LinkReport;
use crate::report::{Report, point};
use crate::{DeliveredSample, DrifterComms, DrifterRun, MissionError, MissionResult, Outage, UpdateMetrics};

/// What the environment observed over the run.
pub(crate) struct Record {
    pub strategy: &'static str,
    pub grid: Grid,
    pub water: Vec<bool>,
    /// Every drifter of the run, simulated or real.
    pub drifters: Vec<u32>,
    /// Each drifter that was in the water: its release time and true fixes.
    pub runs: BTreeMap<u32, (f64, Vec<(f64, Point)>)>,
    pub links: Vec<LinkReport>,
    pub asv_path: Vec<Point>,
    pub updates: Vec<UpdateMetrics>,
    /// The newest sample number each drifter put on the air (what is known of a drifter
    /// whose process was lost).
    pub announced: BTreeMap<u32, u64>,
    pub lost: Vec<AgentId>,
    pub outages: Vec<Outage>,
    pub end_s: f64,
}

/// The results of a run from its record, the planner's report (None: its process was lost)
/// and the drifters' reports by id (a lost drifter's is missing).
pub(crate) fn assemble(
    record: Record,
    planner: Option<Report>,
    drifter_reports: &BTreeMap<u32, Report>,
) -> Result<MissionResult, MissionError> {
    let Some(Report::Planner {
        delivered,
        decisions,
        final_mean_u,
        final_mean_v,
        final_variance,
        final_reward,
        samples,
        rows,
        predicted,
        tallies,
    }) = planner
    else {
        return Err(MissionError::Agent {
            agent: AgentId::Planner.key(),
            reason: "its process was lost before the end of the run".into(),
        });
    };
    let delivered = delivered
        .into_iter()
        .map(|(t_s, source, s)| DeliveredSample {
            t_s,
            source,
            sample: s.sample(),
        })
        .collect();
    let mut predicted: BTreeMap<u32, Vec<Point>> = predicted
        .into_iter()
        .map(|(n, t)| (n, t.into_iter().map(point).collect()))
        .collect();
    let drifters = record
        .runs
        .into_iter()
        .map(|(n, (released_s, fixes))| DrifterRun {
            drifter: n,
            released_s,
            fixes,
            predicted: predicted.remove(&n).unwrap_or_default(),
        })
        .collect();
    let drifter_comms = record
        .drifters
        .iter()
        .map(|&n| {
            let tally = tallies.iter().find(|t| t.drifter == n);
            let received = tally.map_or(0, |t| t.received);
            let lost = record.lost.contains(&AgentId::Drifter(n));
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
                    record
                        .announced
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
        strategy: record.strategy,
        updates: record.updates,
        asv_path: record.asv_path,
        delivered,
        drifters,
        decisions,
        final_posterior: Posterior {
            grid: record.grid,
            water: record.water,
            mean_u: final_mean_u,
            mean_v: final_mean_v,
            mean_scalar: None,
            variance: final_variance,
            samples: samples as usize,
            rows: rows as usize,
        },
        final_reward,
        end_s: record.end_s,
        links: record.links,
        drifter_comms,
        lost: record.lost.iter().map(|a| a.key()).collect(),
        outages: record.outages,
    })
}
