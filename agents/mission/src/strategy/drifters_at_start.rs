//! Drifters at the start: every drifter dropped at even spacing along the start
//! manoeuvre, then adaptive paths.

use driftfleet_ocean::Grid;

use super::adaptive::Adaptive;
use super::{Strategy, StrategyInfo, Survey, leg, start_cells, start_leg};
use crate::{MissionConfig, MissionError};

pub const INFO: StrategyInfo = StrategyInfo {
    name: "drifters-at-start",
    carries_drifters: true,
    summary: "every drifter dropped at even spacing along the start manoeuvre, then adaptive",
    default: Strategy::DriftersAtStart,
    build,
};

fn build(grid: &Grid, water: &[bool], cfg: &MissionConfig) -> Result<Box<dyn Survey>, MissionError> {
    if cfg.drifters == 0 {
        return Ok(Box::new(Adaptive {
            start: start_leg(grid, water)?,
        }));
    }
    let start = start_cells(grid, water)?;
    let every = (start.len() / cfg.drifters).max(1);
    let mut legs: Vec<_> = start
        .chunks(every)
        .enumerate()
        .map(|(k, chunk)| leg(chunk, k < cfg.drifters))
        .collect();
    // A start shorter than the drifters: the rest go where it ends.
    let dropped = start.chunks(every).count().min(cfg.drifters);
    legs.extend((dropped..cfg.drifters).map(|_| leg(&[], true)));
    Ok(Box::new(Adaptive { start: legs }))
}
