//! The reward map R (SPEC §5, §7.1): posterior variance scaled to [0, 1], minus the
//! predicted future coverage of drifters already deployed, 0 on land.

use std::collections::HashSet;

use driftfleet_ocean::advect::advect_batch_into;
use driftfleet_ocean::{Advection, FlowField, Point, Scheme, TrackEnd, TrackPoint, TrackSink};

/// How deployed drifters' futures are predicted.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CoverageParams {
    /// Seeds per drifter (n_f).
    pub seeds: usize,
    /// Radius of the seed ring around the last known position (m).
    pub radius_m: f64,
    /// Sample period of the prediction (s): one 1/n_f subtraction per predicted fix.
    pub dt_s: f64,
}

impl Default for CoverageParams {
    fn default() -> Self {
        Self {
            seeds: 5,
            radius_m: 2.0,
            dt_s: 5.0,
        }
    }
}

/// A deployed drifter as the planner knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnownDrifter {
    pub last_fix: Point,
    /// Sampling life it has left (s).
    pub remaining_life_s: f64,
}

/// The n_f seeds around a position: the position itself and the rest evenly on a circle
/// of `radius_m` (deterministic, so the reward map needs no RNG).
pub fn seed_ring(p: Point, params: &CoverageParams) -> Vec<Point> {
    let n = params.seeds.max(1);
    let mut seeds = vec![p];
    for k in 1..n {
        let a = std::f64::consts::TAU * (k - 1) as f64 / (n - 1) as f64;
        seeds.push(Point::new(
            p.x_m + params.radius_m * a.cos(),
            p.y_m + params.radius_m * a.sin(),
        ));
    }
    seeds
}

/// Collects the grid cells a predicted track's points fall in (afloat: the stop rule), each
/// cell once, in the order first visited: SPEC §7 counts a cell once however long a
/// predicted drifter lingers there.
struct Cells<'a> {
    field: &'a FlowField,
    cells: Vec<usize>,
    seen: HashSet<usize>,
}

impl TrackSink for Cells<'_> {
    type Output = Vec<usize>;

    fn point(&mut self, point: TrackPoint) {
        let g = self.field.grid();
        if point.afloat
            && let Some((i, j)) = g.cell_of(point.p)
        {
            let k = g.index(i, j);
            // A lingering track repeats its last cell: skip the set lookup then.
            if self.cells.last() != Some(&k) && self.seen.insert(k) {
                self.cells.push(k);
            }
        }
    }

    fn finish(self, _: TrackEnd) -> Vec<usize> {
        self.cells
    }
}

/// The distinct cells (first-visit order) that the predicted samples (every `dt_s`, under
/// the estimated field `estimate`, for `duration_s` or until the track leaves the domain)
/// of each start fall in.
pub fn predicted_cells(estimate: &FlowField, starts: &[Point], duration_s: f64, dt_s: f64) -> Vec<Vec<usize>> {
    let Ok(cfg) = Advection::new(Scheme::Rk4, dt_s, duration_s.max(0.0)) else {
        return vec![Vec::new(); starts.len()];
    };
    advect_batch_into(estimate, starts, cfg, |_| Cells {
        field: estimate,
        cells: Vec::new(),
        seen: HashSet::new(),
    })
}

/// R = variance / prior variance at water cells, minus 1/n_f for every cell a deployed
/// drifter's seed is predicted to visit (once per seed and cell), and 0 on land.
pub fn reward_map(
    estimate: &FlowField,
    variance: &[f64],
    prior_variance: f64,
    deployed: &[KnownDrifter],
    params: &CoverageParams,
) -> Vec<f64> {
    let water = estimate.water();
    let mut r: Vec<f64> = variance
        .iter()
        .zip(water)
        .map(|(v, &w)| if w && v.is_finite() { v / prior_variance } else { 0.0 })
        .collect();
    let per_seed = 1.0 / params.seeds.max(1) as f64;
    for d in deployed {
        if d.remaining_life_s <= 0.0 {
            continue;
        }
        for cells in predicted_cells(
            estimate,
            &seed_ring(d.last_fix, params),
            d.remaining_life_s,
            params.dt_s,
        ) {
            for k in cells {
                if water[k] {
                    r[k] -= per_seed;
                }
            }
        }
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use driftfleet_ocean::{Grid, synthetic};

    #[test]
    fn deployed_drifters_take_reward_along_their_predicted_track() {
        let g = Grid::new(40, 10, 5.0, Point::default()).unwrap();
        let f = synthetic::uniform(&g, 0.5, 0.0).unwrap();
        let var = vec![1.0; g.len()];
        let d = KnownDrifter {
            last_fix: Point::new(12.5, 25.0),
            remaining_life_s: 100.0,
        };
        let r = reward_map(&f, &var, 1.0, &[d], &CoverageParams::default());
        // 0.5 m/s for 100 s covers 50 m = 10 cells along row 5 (seeds within 2 m share it).
        let row: Vec<f64> = (0..40).map(|i| r[g.index(i, 5)]).collect();
        // Four of the five seeds run along row 5 (the fifth, 2 m south, along row 4), each
        // taking 1/5 from every cell it visits, once.
        assert!(row[2..13].iter().all(|&x| (x - 0.2).abs() < 1e-12), "{row:?}");
        assert!(row[13..].iter().all(|&x| x == 1.0) && row[0] == 1.0, "{row:?}");
        assert!(r[g.index(5, 0)] == 1.0);
        let total: f64 = r.iter().map(|x| 1.0 - x).sum();
        // 21 points 2.5 m apart cover 11 cells; each of the 5 seeds takes 1/5 from each
        // cell it visits, once (the ring's seeds 2 m off the axis stay in row 5).
        assert!((total - 11.0).abs() < 1e-9, "{total}");
    }

    #[test]
    fn a_lingering_drifter_covers_its_cell_once_per_seed() {
        // Still water: each seed's predicted track sits in its start cell for the whole
        // life (2,880 points), which counts once.
        let g = Grid::new(40, 10, 5.0, Point::default()).unwrap();
        let f = synthetic::uniform(&g, 0.0, 0.0).unwrap();
        let var = vec![1.0; g.len()];
        let d = KnownDrifter {
            last_fix: Point::new(102.5, 27.5),
            remaining_life_s: 4.0 * 3600.0,
        };
        let r = reward_map(&f, &var, 1.0, &[d], &CoverageParams::default());
        // Every seed within 2 m of the centre of cell (20, 5) stays in it.
        assert!((r[g.index(20, 5)] - 0.0).abs() < 1e-12, "{}", r[g.index(20, 5)]);
        let total: f64 = r.iter().map(|x| 1.0 - x).sum();
        assert!((total - 1.0).abs() < 1e-12, "{total}");
        // A track that loops back over a cell counts it once too.
        let cells = predicted_cells(
            &synthetic::double_gyre(&Grid::PAPER, 0.3).unwrap(),
            &[Point::new(200.0, 250.0)],
            4.0 * 3600.0,
            5.0,
        );
        let mut sorted = cells[0].clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), cells[0].len());
    }
}
