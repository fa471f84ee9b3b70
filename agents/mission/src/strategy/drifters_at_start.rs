//! Drifters at the start: every drifter a vehicle carries dropped at even spacing along
//! its start manoeuvre, then adaptive paths.

use driftfleet_ocean::Grid;

use super::adaptive::Adaptive;
use super::{Strategy, StrategyInfo, Survey, leg, start_cells, start_leg};
use crate::{MissionConfig, MissionError, Vehicle};

pub const INFO: StrategyInfo = StrategyInfo {
    name: "drifters-at-start",
    carries_drifters: true,
    summary: "every drifter dropped at even spacing along the start manoeuvre, then adaptive",
    default: Strategy::DriftersAtStart,
    build,
};

fn build(grid: &Grid, water: &[bool], _cfg: &MissionConfig, v: &Vehicle) -> Result<Box<dyn Survey>, MissionError> {
    let drifters = v.drifters as usize;
    if drifters == 0 {
        return Ok(Box::new(Adaptive {
            start: start_leg(grid, water, v)?,
        }));
    }
    let start = start_cells(grid, water, v)?;
    let every = (start.len() / drifters).max(1);
    let mut legs: Vec<_> = start
        .chunks(every)
        .enumerate()
        .map(|(k, chunk)| leg(chunk, k < drifters))
        .collect();
    // A start shorter than the drifters: the rest go where it ends.
    let dropped = start.chunks(every).count().min(drifters);
    legs.extend((dropped..drifters).map(|_| leg(&[], true)));
    Ok(Box::new(Adaptive { start: legs }))
}
