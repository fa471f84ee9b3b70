//! The true drifter model: what a physical drifter does that the planner's predictions
//! do not know. Drifters are not point particles: they slip relative to the water and
//! are stirred by unresolved motion (horizontal diffusion as a random walk).

use rayon::prelude::*;

use crate::{Advection, FlowField, OceanError, Point, Track, Trajectory};

/// The random-walk seed of particle `n` in a run seeded `seed` (SplitMix64 of both), so
/// every particle has its own stream whatever order threads run them in.
pub fn particle_seed(seed: u64, n: u64) -> u64 {
    let mut z = seed
        ^ n.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Physics of a real drifter beyond pure advection.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DrifterPhysics {
    /// Drifter velocity = (1 + slip_factor) · water velocity + slip_velocity_mps.
    /// A drogued drifter lags the water slightly (a small negative factor).
    pub slip_factor: f64,
    /// A constant slip (e.g. wind-driven leeway), m/s in grid x and y.
    pub slip_velocity_mps: [f64; 2],
    /// Horizontal diffusivity K (m²/s) of the random walk; SPEC default 0.01.
    pub diffusivity_m2ps: f64,
}

impl Default for DrifterPhysics {
    fn default() -> Self {
        Self {
            slip_factor: 0.0,
            slip_velocity_mps: [0.0, 0.0],
            diffusivity_m2ps: 0.01,
        }
    }
}

impl DrifterPhysics {
    /// Pure advection: what the planner assumes.
    pub const NONE: DrifterPhysics = DrifterPhysics {
        slip_factor: 0.0,
        slip_velocity_mps: [0.0, 0.0],
        diffusivity_m2ps: 0.0,
    };

    pub fn validate(&self) -> Result<(), OceanError> {
        if !(self.diffusivity_m2ps.is_finite() && self.diffusivity_m2ps >= 0.0) {
            return Err(OceanError::Setting {
                name: "diffusivity_m2ps",
                value: self.diffusivity_m2ps.to_string(),
                expected: "a non-negative diffusivity in m²/s",
            });
        }
        if !(self.slip_factor.is_finite() && self.slip_velocity_mps.iter().all(|s| s.is_finite())) {
            return Err(OceanError::Setting {
                name: "slip",
                value: format!("{} / {:?}", self.slip_factor, self.slip_velocity_mps),
                expected: "finite slip factor and slip velocity",
            });
        }
        Ok(())
    }

    /// The whole true track of one drifter released at `start`, seeded by `seed`.
    pub fn drift(&self, field: &FlowField, start: Point, cfg: Advection, seed: u64) -> Trajectory {
        Track::drifter(field, start, cfg, self, seed).collect_trajectory()
    }

    /// True tracks of many drifters in parallel; particle n is seeded
    /// `particle_seed(seed, n)`; results in seed order.
    pub fn drift_batch_with<T, F>(
        &self,
        field: &FlowField,
        starts: &[Point],
        cfg: Advection,
        seed: u64,
        reduce: F,
    ) -> Vec<T>
    where
        T: Send,
        F: Fn(usize, Track<'_>) -> T + Sync,
    {
        starts
            .par_iter()
            .enumerate()
            .map(|(n, &s)| reduce(n, Track::drifter(field, s, cfg, self, particle_seed(seed, n as u64))))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Grid, Scheme, TrackEnd};

    #[test]
    fn same_seed_same_track_other_seed_other_track() {
        let f = crate::synthetic::double_gyre(&Grid::PAPER, 0.3).unwrap();
        let cfg = Advection::new(Scheme::Rk4, 5.0, 1800.0).unwrap();
        let phys = DrifterPhysics::default();
        let a = phys.drift(&f, Point::new(300.0, 200.0), cfg, 7);
        let b = phys.drift(&f, Point::new(300.0, 200.0), cfg, 7);
        let c = phys.drift(&f, Point::new(300.0, 200.0), cfg, 8);
        assert_eq!(a, b);
        assert_ne!(a.points.last(), c.points.last());
    }

    #[test]
    fn diffusion_spreads_like_a_random_walk() {
        // Still water: displacement variance per coordinate after T is 2·K·T.
        let g = Grid::new(200, 200, 5.0, Point::default()).unwrap();
        let f = FlowField::all_water(g, vec![0.0; g.len()], vec![0.0; g.len()]).unwrap();
        let phys = DrifterPhysics {
            diffusivity_m2ps: 0.05,
            ..DrifterPhysics::NONE
        };
        let cfg = Advection::new(Scheme::Euler, 5.0, 2000.0).unwrap();
        let start = Point::new(500.0, 500.0);
        let n = 2000;
        let var: f64 = (0..n)
            .map(|s| {
                let t = phys.drift(&f, start, cfg, s);
                assert_eq!(t.end, TrackEnd::Duration);
                (t.points.last().unwrap().p.x_m - start.x_m).powi(2)
            })
            .sum::<f64>()
            / n as f64;
        let expected = 2.0 * 0.05 * 2000.0;
        // Standard error of a variance estimate from n normal draws: sqrt(2/n) ≈ 3.2 %.
        assert!(
            (var / expected - 1.0).abs() < 0.1,
            "variance {var}, expected {expected}"
        );
    }

    #[test]
    fn slip_scales_and_offsets_the_velocity() {
        let g = Grid::new(100, 10, 5.0, Point::default()).unwrap();
        let f = FlowField::all_water(g, vec![0.2; g.len()], vec![0.0; g.len()]).unwrap();
        let phys = DrifterPhysics {
            slip_factor: -0.1,
            slip_velocity_mps: [0.0, 0.01],
            diffusivity_m2ps: 0.0,
        };
        let cfg = Advection::new(Scheme::Rk4, 5.0, 100.0).unwrap();
        let t = phys.drift(&f, Point::new(10.0, 10.0), cfg, 0);
        let last = t.points.last().unwrap().p;
        assert!((last.x_m - (10.0 + 0.18 * 100.0)).abs() < 1e-9);
        assert!((last.y_m - (10.0 + 0.01 * 100.0)).abs() < 1e-9);
    }
}
