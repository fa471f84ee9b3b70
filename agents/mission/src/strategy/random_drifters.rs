//! Random drifters: adaptive paths, and at each update with drifters left, with
//! probability ½, a detour to a random buffered water cell (at most B_n moves away) to
//! drop one there. The baseline the paper's decision must beat.

use driftfleet_ocean::Grid;
use driftfleet_plan::proposals::safety_buffer;
use driftfleet_plan::routes::shortest_path;
use rand::Rng;

use super::{Choice, Strategy, StrategyInfo, Survey, Update, leg, load_nothing, start_leg};
use crate::msg::Leg;
use crate::{MissionConfig, MissionError, Vehicle};

pub const INFO: StrategyInfo = StrategyInfo {
    name: "random-drifters",
    carries_drifters: true,
    summary: "adaptive, and at each update with probability 1/2 a drifter to a random water cell",
    default: Strategy::RandomDrifters,
    build,
};

struct RandomDrifters {
    start: Vec<Leg>,
    /// Water cells at least the proposals' margin from land and the edge.
    buffered: Vec<usize>,
}

fn build(grid: &Grid, water: &[bool], cfg: &MissionConfig, v: &Vehicle) -> Result<Box<dyn Survey>, MissionError> {
    let buffer = safety_buffer(grid, water, cfg.proposals.margin_cells);
    Ok(Box::new(RandomDrifters {
        start: start_leg(grid, water, v)?,
        buffered: (0..grid.len()).filter(|&k| buffer[k]).collect(),
    }))
}

impl Survey for RandomDrifters {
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
        if u.on_board > 0 && u.rng.random::<f64>() < 0.5 && !self.buffered.is_empty() {
            let target = u.grid.cell(self.buffered[u.rng.random_range(0..self.buffered.len())]);
            if let Some(route) = shortest_path(&u.grid, u.water, u.at, target)
                && route.len() <= u.cfg.b_n
            {
                return Choice {
                    legs: vec![leg(&route, true)],
                    decision: "deploy",
                };
            }
        }
        Choice {
            legs: vec![leg(&u.adapt(), false)],
            decision: "adapt",
        }
    }
}
