//! Adaptive with drifters, the paper's method (SPEC §7–§8): at each update with drifters
//! on board, proposals where the current would carry a drifter through much unknown
//! water, and the deploy decision: detour (at most B_n moves) and drop one, or drive the
//! adaptive path.

use driftfleet_ocean::Grid;
use driftfleet_plan::decision::{Decision, decide};
use driftfleet_plan::proposals::propose;

use super::{Choice, Strategy, StrategyInfo, Survey, Update, leg, load_nothing, start_leg};
use crate::msg::Leg;
use crate::report::{DecisionReport, ProposalReport, cell32, xy};
use crate::{LookAhead, MissionConfig, MissionError, Vehicle, predicted_track};

pub const INFO: StrategyInfo = StrategyInfo {
    name: "adaptive-drifters",
    carries_drifters: true,
    summary: "adaptive, and the deploy decision at each update (the paper's method)",
    default: Strategy::AdaptiveDrifters,
    build,
};

struct AdaptiveDrifters {
    start: Vec<Leg>,
}

fn build(grid: &Grid, water: &[bool], _cfg: &MissionConfig, v: &Vehicle) -> Result<Box<dyn Survey>, MissionError> {
    Ok(Box::new(AdaptiveDrifters {
        start: start_leg(grid, water, v)?,
    }))
}

impl Survey for AdaptiveDrifters {
    fn save(&self) -> String {
        String::new()
    }

    fn load(&mut self, saved: &str) -> Result<(), String> {
        load_nothing(saved)
    }

    fn start_legs(&self) -> Vec<Leg> {
        self.start.clone()
    }

    fn at_update(&mut self, u: &mut Update<'_>) -> Choice {
        let cfg = u.cfg;
        let t2 = (u.stopwatch)();
        let proposals = if u.on_board > 0 {
            let p = propose(u.estimate, u.reward, &cfg.proposals, u.rng);
            u.proposals_s = Some((u.stopwatch)() - t2);
            p
        } else {
            Vec::new()
        };
        let t3 = (u.stopwatch)();
        // The exact drop plans only the legs driven: the comparison and candidate paths of
        // a decision (B_n moves, a path per proposal) keep the stand-in.
        let decision_visit = match cfg.planner {
            LookAhead::ExactDrop if !proposals.is_empty() => u.stand_in,
            _ => u.visit,
        };
        let d = decide(
            u.vi,
            u.at,
            &proposals,
            cfg.b_n,
            cfg.f_n,
            u.on_board as usize,
            decision_visit,
        );
        u.decision_s = Some((u.stopwatch)() - t3);
        match d {
            Decision::Deploy { path, comparison, .. } => {
                let deployed_tracks = u
                    .known
                    .iter()
                    .map(|d| {
                        predicted_track(u.estimate, d.last_fix, d.remaining_life_s, cfg.fix_period_s)
                            .into_iter()
                            .map(xy)
                            .collect()
                    })
                    .collect();
                u.decisions.push(DecisionReport {
                    t_s: u.t_s,
                    asv: cell32(u.at),
                    estimate_u: u.estimate.u_mps().to_vec(),
                    estimate_v: u.estimate.v_mps().to_vec(),
                    reward: u.reward.to_vec(),
                    proposals: proposals
                        .iter()
                        .map(|p| ProposalReport {
                            cell: cell32(p.cell),
                            likelihood: p.likelihood,
                            score: p.score,
                            trajectory_cells: p.trajectory_cells.iter().map(|&k| k as u64).collect(),
                        })
                        .collect(),
                    comparison_path: comparison.iter().map(|&c| cell32(c)).collect(),
                    chosen_path: path.iter().map(|&c| cell32(c)).collect(),
                    deployed_tracks,
                });
                Choice {
                    legs: vec![leg(&path, true)],
                    decision: "deploy",
                }
            }
            Decision::Adapt { path, .. } => Choice {
                legs: vec![leg(&path, false)],
                decision: "adapt",
            },
        }
    }
}
