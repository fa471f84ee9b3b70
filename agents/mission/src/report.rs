//! What each agent alone knows at the end of a run, sent to the driver, which assembles
//! the run's results ([`crate::MissionResult`]) from them (`crate::assembly`): the
//! environment's record of the world and the medium, the planner's model and decisions,
//! each drifter's store.

use serde::{Deserialize, Serialize};

use driftfleet_wire::AgentId;

use crate::link::LinkReport;
use crate::msg::{SampleMsg, Xy};
use crate::{Outage, SampleSource, UpdateMetrics};

/// A proposal as it was scored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ProposalReport {
    pub cell: (u32, u32),
    pub likelihood: f64,
    pub score: f64,
    pub trajectory_cells: Vec<u64>,
}

/// The state at a deploy decision (the decision-state figure).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct DecisionReport {
    pub t_s: f64,
    pub asv: (u32, u32),
    #[serde(with = "crate::msg::nan_as_null")]
    #[schemars(with = "Vec<Option<f64>>")]
    pub estimate_u: Vec<f64>,
    #[serde(with = "crate::msg::nan_as_null")]
    #[schemars(with = "Vec<Option<f64>>")]
    pub estimate_v: Vec<f64>,
    #[serde(with = "crate::msg::nan_as_null")]
    #[schemars(with = "Vec<Option<f64>>")]
    pub reward: Vec<f64>,
    pub proposals: Vec<ProposalReport>,
    pub comparison_path: Vec<(u32, u32)>,
    pub chosen_path: Vec<(u32, u32)>,
    pub deployed_tracks: Vec<Vec<Xy>>,
}

/// What the planner knew of one drifter's samples at the end.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct DrifterTally {
    pub drifter: u32,
    /// Distinct samples received.
    pub received: u64,
    /// The newest sequence number the drifter announced (how many it had made).
    pub newest: u64,
}

/// A drifter in the water as the environment saw it: its release time and true fixes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct DrifterFixes {
    pub drifter: u32,
    pub released_s: f64,
    pub fixes: Vec<(f64, Xy)>,
}

/// One agent's report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum Report {
    /// What the environment observed of the world and the medium, once the survey is over
    /// and the planner's last estimate is scored.
    Env {
        /// Each drifter that was in the water (simulated, or real and heard from), by id.
        runs: Vec<DrifterFixes>,
        links: Vec<LinkReport>,
        /// Each ASV's true path, by index.
        asv_paths: Vec<Vec<Xy>>,
        /// Every estimate the planner made, scored against the truth.
        updates: Vec<UpdateMetrics>,
        /// The newest sample number each drifter put on the air (what is known of a
        /// drifter whose process was lost).
        announced: Vec<(u32, u64)>,
        /// Agents whose process was gone when the survey ended.
        lost: Vec<AgentId>,
        outages: Vec<Outage>,
        end_s: f64,
        /// The agent that could not go on, and why: the run's error.
        failure: Option<(AgentId, String)>,
        /// Every planner's estimates, scored, when each vehicle plans on board (empty
        /// with one planner for the fleet: `updates` are its scores).
        planner_scores: Vec<PlannerScore>,
    },
    Planner {
        /// Every sample the planner received, in order, with when and from whom.
        delivered: Vec<(f64, SampleSource, SampleMsg)>,
        decisions: Vec<DecisionReport>,
        /// The final posterior (row-major, NaN on land) and reward map.
        #[serde(with = "crate::msg::nan_as_null")]
        #[schemars(with = "Vec<Option<f64>>")]
        final_mean_u: Vec<f64>,
        #[serde(with = "crate::msg::nan_as_null")]
        #[schemars(with = "Vec<Option<f64>>")]
        final_mean_v: Vec<f64>,
        #[serde(with = "crate::msg::nan_as_null")]
        #[schemars(with = "Vec<Option<f64>>")]
        final_variance: Vec<f64>,
        #[serde(with = "crate::msg::nan_as_null")]
        #[schemars(with = "Vec<Option<f64>>")]
        final_reward: Vec<f64>,
        samples: u64,
        rows: u64,
        /// Each released drifter's track as the planner predicted it at release.
        predicted: Vec<(u32, Vec<Xy>)>,
        tallies: Vec<DrifterTally>,
        /// A digest of its model's sufficient statistics (spectral mode; None in exact):
        /// two planners with the same digest hold the same samples' statistics.
        statistics_digest: Option<u64>,
        /// Other planners' increments it added, and the repeats of ones it had (dropped).
        increments_added: u64,
        increments_repeated: u64,
        /// Of its own increments, those it sent as statistics (the fewer bytes).
        increments_as_statistics: u64,
    },
    Drifter {
        drifter: u32,
        /// Samples made; never acknowledged when the run ended; pushed out of a full store.
        made: u64,
        unacked: u64,
        overflowed: u64,
        /// A real drifter's fixes refused at the gate, by class.
        rejected: Vec<(String, u64)>,
    },
}

/// One planner's estimate at an update, scored against the truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct PlannerScore {
    pub planner: u32,
    pub t_s: f64,
    pub rmse: crate::Rmse,
    pub samples: u64,
}

pub(crate) fn xy(p: driftfleet_ocean::Point) -> Xy {
    Xy { x_m: p.x_m, y_m: p.y_m }
}

pub fn point(p: Xy) -> driftfleet_ocean::Point {
    driftfleet_ocean::Point::new(p.x_m, p.y_m)
}

pub(crate) fn cell32(c: (usize, usize)) -> (u32, u32) {
    (c.0 as u32, c.1 as u32)
}

pub fn cell(c: (u32, u32)) -> (usize, usize) {
    (c.0 as usize, c.1 as usize)
}
