//! The fleet's vehicles: each ASV's settings resolved from the mission's defaults and its
//! own overrides ([`VehicleSettings`]), its share of the region (a band of columns, the
//! lawnmower's strip and the start manoeuvre's target), its start cell and the ids of the
//! drifters it carries. Every agent that needs a vehicle's settings takes them from
//! [`MissionConfig::vehicle`], so the ASV, the environment and the planner cannot disagree.

use std::ops::Range;

use driftfleet_ocean::Grid;
use driftfleet_plan::Cell;

use driftfleet_estimate::Gp;
use driftfleet_ocean::FlowField;

use crate::{MissionConfig, MissionError, MissionResult, PlannerSite, Planning, Rmse};
use driftfleet_wire::AgentId;

/// The most ASVs a fleet may have: beyond it the start edge has fewer than a cell per
/// vehicle on the smallest grids the scenarios use, and every lockstep step waits for each.
pub const MAX_ASVS: usize = 64;

/// What one vehicle sets apart from the fleet's defaults (`[[fleet.asv]]`); None keeps the
/// default.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VehicleSettings {
    /// Its start cell (column, row); None: its strip's first column on row 0.
    pub start_cell: Option<(usize, usize)>,
    pub speed_mps: Option<f64>,
    pub time_s: Option<f64>,
    /// Drifters it carries (strategies that carry them).
    pub drifters: Option<usize>,
}

/// One ASV, every setting resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Vehicle {
    pub index: u32,
    pub start: Cell,
    /// Its share of the region: the columns of its lawnmower strip (the whole width for
    /// one vehicle).
    pub strip: Range<usize>,
    pub speed_mps: f64,
    pub time_s: f64,
    /// The drifters it carries, `first_drifter … first_drifter + drifters − 1`, dropped in
    /// that order.
    pub drifters: u32,
    pub first_drifter: u32,
}

/// Vehicle `k` of `n`'s band of columns: `cols` split as evenly as whole columns allow.
pub fn strip(cols: usize, n: usize, k: usize) -> Range<usize> {
    let n = n.max(1);
    (k * cols / n)..((k + 1) * cols / n)
}

impl MissionConfig {
    /// ASV `index`'s settings on `grid` (the defaults for an index beyond the fleet).
    pub fn vehicle(&self, grid: &Grid, index: u32) -> Vehicle {
        let k = index as usize;
        let own = self.vehicles.get(k).copied().unwrap_or_default();
        let strip = strip(grid.cols, self.asvs, k);
        Vehicle {
            index,
            start: own.start_cell.unwrap_or((strip.start, 0)),
            strip,
            speed_mps: own.speed_mps.unwrap_or(self.asv_speed_mps),
            time_s: own.time_s.unwrap_or(self.asv_time_s),
            drifters: self.carried(k),
            first_drifter: (0..k).map(|j| self.carried(j)).sum(),
        }
    }

    /// Every ASV of the fleet, by index.
    pub fn vehicles_on(&self, grid: &Grid) -> Vec<Vehicle> {
        self.asv_ids().map(|n| self.vehicle(grid, n)).collect()
    }

    /// The drifters vehicle `k` carries.
    fn carried(&self, k: usize) -> u32 {
        if !self.strategy.carries_drifters() {
            return 0;
        }
        self.vehicles.get(k).and_then(|v| v.drifters).unwrap_or(self.drifters) as u32
    }

    /// The drifters the fleet carries, all vehicles together.
    pub fn carried_drifters(&self) -> u32 {
        (0..self.asvs).map(|k| self.carried(k)).sum()
    }

    /// Every planner of the run: the fleet's one, or one on board each ASV.
    pub fn planner_ids(&self) -> Vec<AgentId> {
        match self.comms.planning {
            Planning::Fleet => vec![AgentId::Planner(0)],
            Planning::OnBoard => self.asv_ids().map(AgentId::Planner).collect(),
        }
    }

    /// The planner ASV `k` reports to.
    pub fn planner_of_asv(&self, k: u32) -> AgentId {
        match self.comms.planning {
            Planning::Fleet => AgentId::Planner(0),
            Planning::OnBoard => AgentId::Planner(k),
        }
    }

    /// Whether ASV `k` and its planner share a wire (the planner rides it) rather than a
    /// radio link.
    pub fn wired(&self, k: u32) -> bool {
        match self.comms.planning {
            Planning::Fleet => k == 0 && self.comms.planner_site == PlannerSite::Asv,
            Planning::OnBoard => true,
        }
    }

    /// The planner drifter `n` reports to: the fleet's, or the one on board the vehicle
    /// that dropped it (planner 0 for a real drifter no vehicle carries).
    pub fn planner_of_drifter(&self, n: u32) -> AgentId {
        match self.comms.planning {
            Planning::Fleet => AgentId::Planner(0),
            Planning::OnBoard => AgentId::Planner(self.carrier(n).unwrap_or(0)),
        }
    }

    /// The vehicle that carries drifter `n` before its release (None for a real drifter
    /// that is not carried).
    pub fn carrier(&self, n: u32) -> Option<u32> {
        let mut first = 0;
        for k in 0..self.asvs {
            let carried = self.carried(k);
            if (first..first + carried).contains(&n) {
                return Some(k as u32);
            }
            first += carried;
        }
        None
    }

    /// The fleet's own settings: its size, each override's index and values, each start
    /// cell in the grid and on water.
    pub(crate) fn validate_fleet(&self, grid: &Grid) -> Result<(), MissionError> {
        if self.asvs == 0 || self.asvs > MAX_ASVS {
            return Err(crate::setting(
                "fleet.asvs",
                self.asvs,
                format!("1 to {MAX_ASVS} vehicles"),
            ));
        }
        if self.vehicles.len() > self.asvs {
            return Err(crate::setting(
                "fleet.asv",
                format!("{} vehicle tables", self.vehicles.len()),
                format!(
                    "at most fleet.asvs = {} (one table per vehicle, in index order)",
                    self.asvs
                ),
            ));
        }
        for (k, v) in self.vehicles.iter().enumerate() {
            let field = |what: &str| format!("fleet.asv[{k}].{what}");
            if let Some(s) = v.speed_mps
                && !(s.is_finite() && s > 0.0)
            {
                return Err(crate::setting(field("speed_mps"), s, "a positive speed in m/s"));
            }
            if let Some(t) = v.time_s
                && !(t.is_finite() && (0.0..=crate::MAX_DURATION_S).contains(&t))
            {
                return Err(crate::setting(field("time"), t, "a duration from 0 to 7 days"));
            }
            if let Some((i, j)) = v.start_cell
                && (i >= grid.cols || j >= grid.rows)
            {
                return Err(crate::setting(
                    field("start_cell"),
                    format!("[{i}, {j}]"),
                    format!("a cell of the {} × {} grid", grid.cols, grid.rows),
                ));
            }
        }
        Ok(())
    }
}

/// The fleet's model over time: one GP fed every sample delivered to any planner, in the
/// order they arrived, scored against `truth` at each of planner 0's updates: what every
/// planner's model would be had the links between vehicles been perfect. (t_s, RMSE,
/// samples) per update.
pub fn fleet_model_scores(
    truth: &FlowField,
    cfg: &MissionConfig,
    r: &MissionResult,
) -> Result<Vec<(f64, Rmse, u64)>, MissionError> {
    let mut gp = Gp::new(*truth.grid(), truth.water().to_vec(), cfg.gp)?;
    let mut next = 0;
    let mut scores = Vec::with_capacity(r.updates.len());
    for u in &r.updates {
        let upto = r.delivered[next..].partition_point(|d| d.t_s <= u.t_s) + next;
        let batch: Vec<_> = r.delivered[next..upto].iter().map(|d| d.sample).collect();
        gp.add(&batch)?;
        next = upto;
        scores.push((u.t_s, crate::rmse(truth, &gp.posterior()), gp.samples() as u64));
    }
    Ok(scores)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Strategy;
    use driftfleet_ocean::Point;

    #[test]
    fn strips_split_the_columns_and_default_starts_lie_on_their_first_column() {
        let g = Grid::new(100, 50, 10.0, Point::default()).unwrap();
        let mut cfg = MissionConfig::paper(Strategy::DriftersAtStart, 10.0);
        cfg.asvs = 4;
        cfg.drifters = 25;
        cfg.vehicles = vec![
            VehicleSettings::default(),
            VehicleSettings {
                drifters: Some(3),
                start_cell: Some((40, 10)),
                ..VehicleSettings::default()
            },
        ];
        let v = cfg.vehicles_on(&g);
        let strips: Vec<_> = v.iter().map(|v| v.strip.clone()).collect();
        assert_eq!(strips, vec![0..25, 25..50, 50..75, 75..100]);
        assert_eq!(v[0].start, (0, 0));
        assert_eq!(v[1].start, (40, 10));
        assert_eq!(v[2].start, (50, 0));
        let carried: Vec<_> = v.iter().map(|v| (v.first_drifter, v.drifters)).collect();
        assert_eq!(carried, vec![(0, 25), (25, 3), (28, 25), (53, 25)]);
        assert_eq!(cfg.carried_drifters(), 78);
        assert_eq!(cfg.carrier(27), Some(1));
        assert_eq!(cfg.carrier(28), Some(2));
        assert_eq!(cfg.carrier(78), None);
        // One vehicle: the whole width from (0, 0), as the paper's.
        cfg.asvs = 1;
        cfg.vehicles.clear();
        let one = cfg.vehicle(&g, 0);
        assert_eq!((one.start, one.strip), ((0, 0), 0..100));
    }

    #[test]
    fn a_bad_vehicle_setting_is_named_with_its_index() {
        let g = Grid::new(20, 10, 10.0, Point::default()).unwrap();
        let mut cfg = MissionConfig::paper(Strategy::Adaptive, 10.0);
        cfg.asvs = 2;
        cfg.vehicles = vec![
            VehicleSettings::default(),
            VehicleSettings {
                start_cell: Some((20, 0)),
                ..VehicleSettings::default()
            },
        ];
        let e = cfg.validate(&g).unwrap_err().to_string();
        assert!(e.contains("fleet.asv[1].start_cell") && e.contains("20 × 10"), "{e}");
        cfg.vehicles[1].start_cell = None;
        cfg.vehicles[1].speed_mps = Some(-1.0);
        let e = cfg.validate(&g).unwrap_err().to_string();
        assert!(e.contains("fleet.asv[1].speed_mps"), "{e}");
        cfg.asvs = 0;
        assert!(cfg.validate(&g).unwrap_err().to_string().contains("fleet.asvs"));
    }
}
