//! The lawnmower: boustrophedon lanes over the domain (in a fleet, over each vehicle's
//! strip of columns), F_n cells of them at each update, starting again when covered. No
//! drifters.

use driftfleet_ocean::Grid;
use driftfleet_plan::Cell;
use driftfleet_plan::routes::lawnmower_in;

use super::{Choice, Strategy, StrategyInfo, Survey, Update, leg};
use crate::msg::Leg;
use crate::{MissionConfig, MissionError, Vehicle};

pub const INFO: StrategyInfo = StrategyInfo {
    name: "lawnmower",
    carries_drifters: false,
    summary: "boustrophedon lanes 10 cells apart, ASV only",
    default: Strategy::Lawnmower {
        lane_spacing_cells: LANE_SPACING_CELLS,
    },
    build,
};

/// The lanes' spacing a scenario's `lawnmower` flies.
const LANE_SPACING_CELLS: usize = 10;

struct Lawnmower {
    lanes: Vec<Cell>,
    /// The next lane cell to drive.
    next: usize,
    resumed: bool,
}

fn build(grid: &Grid, water: &[bool], cfg: &MissionConfig, v: &Vehicle) -> Result<Box<dyn Survey>, MissionError> {
    let spacing = match cfg.strategy {
        Strategy::Lawnmower { lane_spacing_cells } => lane_spacing_cells,
        _ => LANE_SPACING_CELLS,
    };
    Ok(Box::new(Lawnmower {
        lanes: lawnmower_in(grid, water, v.start, v.strip.clone(), spacing),
        next: 0,
        resumed: false,
    }))
}

impl Survey for Lawnmower {
    fn start_legs(&self) -> Vec<Leg> {
        // The lawnmower plans from the start cell's sample, at once.
        Vec::new()
    }

    fn at_update(&mut self, u: &mut Update<'_>) -> Choice {
        let end = (self.next + u.cfg.f_n).min(self.lanes.len());
        let cells = self.lanes[self.next..end].to_vec();
        self.next = end;
        if cells.is_empty() {
            // Covered: start the pattern again.
            self.next = 0;
        }
        Choice {
            legs: vec![leg(&cells, false)],
            decision: "lawnmower",
        }
    }

    fn save(&self) -> String {
        serde_json::to_string(&(self.next, self.resumed)).expect("two plain values serialise")
    }

    fn load(&mut self, saved: &str) -> Result<(), String> {
        (self.next, self.resumed) = serde_json::from_str(saved).map_err(|e| e.to_string())?;
        Ok(())
    }

    fn resume_at(&mut self, at: Cell) {
        if self.resumed || self.lanes.is_empty() {
            return;
        }
        // Take the pattern up again from the lane cell nearest the ASV.
        self.resumed = true;
        let d = |c: &Cell| c.0.abs_diff(at.0) + c.1.abs_diff(at.1);
        if let Some(k) = (0..self.lanes.len()).min_by_key(|&k| d(&self.lanes[k])) {
            self.next = k + 1;
        }
    }
}
