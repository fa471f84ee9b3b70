//! The survey strategies, one file each: what the ASV drives before the first update (its
//! start legs), what the planner does at each update, whether the ASV carries drifters,
//! and the strategy's name. [`ALL`] is the one list: the scenario's `strategy.name`, the
//! study's run matrix, the CLI (`driftfleet strategies`, `--strategy all`) and the scripts
//! all read it. Adding one: a variant of [`Strategy`], a file here with its
//! [`StrategyInfo`] and its [`Survey`], its entry in [`ALL`] and in [`Strategy::info`].

mod adaptive;
mod adaptive_drifters;
mod drifters_at_start;
mod lawnmower;
mod random_drifters;

use driftfleet_ocean::{FlowField, Grid};
use driftfleet_plan::reward::KnownDrifter;
use driftfleet_plan::routes::start_manoeuvre_in;
use driftfleet_plan::{Cell, ValueIteration, VisitModel};
use rand_chacha::ChaCha8Rng;

use crate::msg::Leg;
use crate::report::{DecisionReport, cell32};
use crate::{MissionConfig, MissionError, Stopwatch, Vehicle};

/// Which survey to fly (with its parameters): the value a scenario and the settings digest
/// carry. What it does is its [`Survey`], built from [`StrategyInfo::build`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Strategy {
    /// Boustrophedon lanes `lane_spacing_cells` apart, ASV only.
    Lawnmower { lane_spacing_cells: usize },
    /// Value-iteration paths, ASV only.
    Adaptive,
    /// Value-iteration paths and the deploy decision (the paper's method).
    AdaptiveDrifters,
    /// Adaptive, and at each update with drifters left a drifter goes, with probability ½,
    /// to a random buffered water cell.
    RandomDrifters,
    /// Adaptive, with every drifter dropped at even spacing along the start manoeuvre.
    DriftersAtStart,
}

/// A strategy as the rest of the system sees it.
pub struct StrategyInfo {
    /// Its name in scenarios, flags, results and studies.
    pub name: &'static str,
    /// Whether the ASV carries drifters (strategies without them never deploy one).
    pub carries_drifters: bool,
    /// One line for `driftfleet strategies`.
    pub summary: &'static str,
    /// The value its name parses to.
    pub default: Strategy,
    /// Its state for one vehicle.
    pub build: Build,
}

/// A strategy's state for one vehicle of the fleet, from the grid, its water mask, the
/// settings and the vehicle's own (its start, strip and drifters).
pub type Build = fn(&Grid, &[bool], &MissionConfig, &Vehicle) -> Result<Box<dyn Survey>, MissionError>;

/// Every strategy, in the order tables and `--strategy all` list them.
pub const ALL: [&StrategyInfo; 5] = [
    &lawnmower::INFO,
    &adaptive::INFO,
    &adaptive_drifters::INFO,
    &random_drifters::INFO,
    &drifters_at_start::INFO,
];

impl Strategy {
    pub fn info(&self) -> &'static StrategyInfo {
        match self {
            Strategy::Lawnmower { .. } => &lawnmower::INFO,
            Strategy::Adaptive => &adaptive::INFO,
            Strategy::AdaptiveDrifters => &adaptive_drifters::INFO,
            Strategy::RandomDrifters => &random_drifters::INFO,
            Strategy::DriftersAtStart => &drifters_at_start::INFO,
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        ALL.iter().find(|i| i.name == s).map(|i| i.default)
    }

    pub fn name(&self) -> &'static str {
        self.info().name
    }

    pub fn carries_drifters(&self) -> bool {
        self.info().carries_drifters
    }

    /// Every strategy's name, in [`ALL`]'s order.
    pub fn names() -> Vec<&'static str> {
        ALL.iter().map(|i| i.name).collect()
    }
}

/// What a strategy has to decide with at an update: the planner's view of the world then.
pub struct Update<'a> {
    pub cfg: &'a MissionConfig,
    pub grid: Grid,
    pub water: &'a [bool],
    pub t_s: f64,
    /// Where the ASV is, and the drifters it still carries.
    pub at: Cell,
    pub on_board: u32,
    pub estimate: &'a FlowField,
    pub reward: &'a [f64],
    pub known: &'a [KnownDrifter],
    pub vi: &'a mut ValueIteration,
    /// How a visit changes the reward for the legs driven, and for a decision's paths.
    pub visit: &'a VisitModel<'a>,
    pub stand_in: &'a VisitModel<'a>,
    /// The run's stream for proposals and random deployments.
    pub rng: &'a mut ChaCha8Rng,
    pub stopwatch: &'a Stopwatch,
    /// Wall time of the proposals and of the decision (metrics.csv's stage columns).
    pub proposals_s: Option<f64>,
    pub decision_s: Option<f64>,
    /// A deploy decision's state, for the decision figure.
    pub decisions: &'a mut Vec<DecisionReport>,
}

impl Update<'_> {
    /// The value-iteration path of F_n moves from the ASV: an adaptive leg. Planned on a
    /// copy: the planner applies the legs chosen to its own values, for the vehicles it
    /// plans next.
    pub fn adapt(&mut self) -> Vec<Cell> {
        self.vi
            .clone()
            .plan_path(self.at, self.cfg.f_n, &mut self.visit.clone())
            .0
    }
}

/// What a strategy chose at an update: the legs that start now, and the metrics row's
/// `decision` (lawnmower, adapt, deploy).
pub struct Choice {
    pub legs: Vec<Leg>,
    pub decision: &'static str,
}

/// One vehicle's strategy state (a planner keeps one per vehicle it plans for).
pub trait Survey: Send {
    /// The legs the ASV drives before the first update (empty: plan at once).
    fn start_legs(&self) -> Vec<Leg>;
    /// The legs that start at this update.
    fn at_update(&mut self, u: &mut Update<'_>) -> Choice;
    /// A planner whose process started again hears the ASV is at `at`: a strategy that
    /// follows a pattern takes it up from there.
    fn resume_at(&mut self, _at: Cell) {}
    /// What it holds that its build does not give again, for a checkpoint (JSON; empty
    /// for a strategy that holds nothing it changes).
    fn save(&self) -> String;
    /// Takes up what [`Survey::save`] gave, on a strategy fresh from the same settings.
    fn load(&mut self, saved: &str) -> Result<(), String>;
}

/// [`Survey::load`] for a strategy that changes nothing after its build (its `save` is
/// empty): only nothing is taken up.
fn load_nothing(saved: &str) -> Result<(), String> {
    if saved.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "this strategy keeps no state, and was given {} bytes",
            saved.len()
        ))
    }
}

/// A leg over `cells`, with a drop at its end when `deploy`.
pub fn leg(cells: &[Cell], deploy: bool) -> Leg {
    Leg {
        cells: cells.iter().map(|&c| cell32(c)).collect(),
        deploy,
    }
}

/// The start manoeuvre the adaptive strategies drive first: across the vehicle's strip.
fn start_cells(grid: &Grid, water: &[bool], v: &Vehicle) -> Result<Vec<Cell>, MissionError> {
    start_manoeuvre_in(grid, water, v.start, v.strip.clone()).ok_or(MissionError::Stuck {
        asv: v.index,
        cell: v.start,
    })
}

/// The start manoeuvre as one leg, no drop: what every adaptive strategy but drifters at
/// the start drives first.
fn start_leg(grid: &Grid, water: &[bool], v: &Vehicle) -> Result<Vec<Leg>, MissionError> {
    Ok(vec![leg(&start_cells(grid, water, v)?, false)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_strategy_is_listed_once_and_parses_to_itself() {
        let names = Strategy::names();
        let mut unique = names.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), names.len(), "{names:?}");
        for info in ALL {
            let s = Strategy::parse(info.name).unwrap();
            assert_eq!(s.name(), info.name);
            assert_eq!(s.info().name, info.name);
        }
        assert_eq!(Strategy::parse("zigzag"), None);
    }
}
