//! Adaptive: the start manoeuvre, then at each update the value-iteration path of F_n
//! moves over the reward map. No drifters.

use driftfleet_ocean::Grid;

use super::{Choice, Strategy, StrategyInfo, Survey, Update, leg, load_nothing, start_leg};
use crate::msg::Leg;
use crate::{MissionConfig, MissionError, Vehicle};

pub const INFO: StrategyInfo = StrategyInfo {
    name: "adaptive",
    carries_drifters: false,
    summary: "value-iteration paths over the GP's uncertainty, ASV only",
    default: Strategy::Adaptive,
    build,
};

/// The adaptive ASV's state: the start leg it drives before the first update.
pub(super) struct Adaptive {
    pub(super) start: Vec<Leg>,
}

fn build(grid: &Grid, water: &[bool], _cfg: &MissionConfig, v: &Vehicle) -> Result<Box<dyn Survey>, MissionError> {
    Ok(Box::new(Adaptive {
        start: start_leg(grid, water, v)?,
    }))
}

impl Survey for Adaptive {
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
        Choice {
            legs: vec![leg(&u.adapt(), false)],
            decision: "adapt",
        }
    }
}
