//! What a sample taken in a cell does to the reward map while a path is planned: the
//! stand-in for re-assimilating after every step (SPEC §6).
//!
//! * [`VisitModel::Negate`], the paper's: R at the cell entered becomes −|R| and nothing
//!   else changes.
//! * [`VisitModel::VarianceDrop`]: the GP's own variance drop from one more sample at the
//!   cell entered, over the disc its kernel reaches. A sample at x with noise σn² lowers the
//!   variance at every cell c by Σ(c, x)² / (U(x) + σn²); the stand-in takes the posterior
//!   covariance as Σ(c, x) ≈ ρ(c, x) √(U(c) U(x)), ρ the kernel's correlation, which is exact
//!   where nothing has been sampled yet (U = σ², Σ = K) and keeps the drop between 0 and
//!   U(c) elsewhere. Sampling next to a fresh sample is then worth little, as it is to the
//!   GP, instead of worth full reward one cell away.

use driftfleet_ocean::Grid;

use crate::{Cell, ValueIteration};

/// How entering a cell changes R during path planning.
#[derive(Debug, Clone)]
pub enum VisitModel {
    Negate,
    VarianceDrop(VarianceDrop),
}

impl VisitModel {
    /// Applies a sample taken at `c` to `vi`'s rewards (re-solving warm).
    pub fn visit(&mut self, vi: &mut ValueIteration, c: Cell) {
        match self {
            VisitModel::Negate => {
                let r = vi.reward(c);
                vi.set_reward(c, -r.abs());
            }
            VisitModel::VarianceDrop(d) => {
                let changes = d.sample_at(c, |cell| vi.reward(cell));
                vi.set_rewards(changes);
            }
        }
    }
}

/// The variance-drop stand-in's state: the variance as the planned samples lower it.
#[derive(Debug, Clone)]
pub struct VarianceDrop {
    grid: Grid,
    /// U per cell ((m/s)²; non-finite on land), lowered by each planned sample.
    variance: Vec<f64>,
    prior_var: f64,
    noise_var: f64,
    /// (di, dj, ρ²) over the disc of `radius_l` length scales.
    stencil: Vec<(isize, isize, f64)>,
}

impl VarianceDrop {
    /// From the posterior variance `variance` (row-major over `grid`), the kernel's prior
    /// variance σ² and length scale, the noise variance σn² of the samples the path will
    /// take, and the disc's radius in length scales (3 l: ρ² = 1.2e-4 at its edge).
    pub fn new(
        grid: Grid,
        variance: &[f64],
        prior_var: f64,
        length_scale_m: f64,
        noise_var: f64,
        radius_l: f64,
    ) -> Self {
        let l_cells = length_scale_m / grid.cell_size_m;
        let reach = (radius_l * l_cells).ceil() as isize;
        let mut stencil = Vec::new();
        for dj in -reach..=reach {
            for di in -reach..=reach {
                let d2 = (di * di + dj * dj) as f64;
                if d2 <= (radius_l * l_cells).powi(2) {
                    // ρ² = exp(−d²/l²).
                    stencil.push((di, dj, (-d2 / (l_cells * l_cells)).exp()));
                }
            }
        }
        Self {
            grid,
            variance: variance.to_vec(),
            prior_var,
            noise_var,
            stencil,
        }
    }

    /// The variance now, as lowered by the samples planned so far.
    pub fn variance(&self) -> &[f64] {
        &self.variance
    }

    /// Takes a sample at `x`: lowers U over the disc and returns each cell's new reward,
    /// `reward(c)` lowered by the drop / σ².
    pub fn sample_at(&mut self, x: Cell, reward: impl Fn(Cell) -> f64) -> Vec<(Cell, f64)> {
        let g = self.grid;
        let ux = self.variance[g.index(x.0, x.1)];
        if !(ux.is_finite() && ux > 0.0) {
            return Vec::new();
        }
        let gain = ux / (ux + self.noise_var);
        let mut changes = Vec::with_capacity(self.stencil.len());
        for &(di, dj, rho2) in &self.stencil {
            let (i, j) = (x.0 as isize + di, x.1 as isize + dj);
            if i < 0 || j < 0 || i >= g.cols as isize || j >= g.rows as isize {
                continue;
            }
            let c = (i as usize, j as usize);
            let k = g.index(c.0, c.1);
            let uc = self.variance[k];
            if !uc.is_finite() {
                continue;
            }
            // Σ(c, x)² / (U(x) + σn²) with Σ = ρ √(U(c) U(x)).
            let drop = rho2 * uc * gain;
            self.variance[k] = uc - drop;
            changes.push((c, reward(c) - drop / self.prior_var));
        }
        changes
    }
}
