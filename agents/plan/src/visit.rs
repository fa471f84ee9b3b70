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
//! * [`VisitModel::Exact`]: the same drop from the GP's own posterior covariance
//!   ([`PosteriorCovariance`], which the planner's caller provides), each planned sample
//!   updating it for the next (rank one, over the disc). Each visit costs the GP one
//!   product with its covariance, so it suits short paths.

use std::collections::HashMap;

use driftfleet_ocean::Grid;

use crate::{Cell, ValueIteration};

/// How entering a cell changes R during path planning.
#[derive(Clone)]
pub enum VisitModel<'a> {
    Negate,
    VarianceDrop(VarianceDrop),
    Exact(ExactDrop<'a>),
}

impl std::fmt::Debug for VisitModel<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            VisitModel::Negate => write!(f, "Negate"),
            VisitModel::VarianceDrop(d) => d.fmt(f),
            VisitModel::Exact(d) => write!(f, "Exact({} planned)", d.planned.len()),
        }
    }
}

impl VisitModel<'_> {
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
            VisitModel::Exact(d) => {
                let changes = d.sample_at(c, |cell| vi.reward(cell));
                vi.set_rewards(changes);
            }
        }
    }
}

impl VisitModel<'_> {
    /// Applies a sample taken at `c` to a reward map itself (row-major over `grid`), before
    /// any values are solved for it: how a fleet's planner counts the samples the other
    /// vehicles have planned, with one solve after all of them instead of one per sample.
    pub fn visit_map(&mut self, grid: &Grid, reward: &mut [f64], c: Cell) {
        let changes = match self {
            VisitModel::Negate => vec![(c, -reward[grid.index(c.0, c.1)].abs())],
            VisitModel::VarianceDrop(d) => d.sample_at(c, |x| reward[grid.index(x.0, x.1)]),
            VisitModel::Exact(d) => d.sample_at(c, |x| reward[grid.index(x.0, x.1)]),
        };
        for (x, r) in changes {
            reward[grid.index(x.0, x.1)] = r;
        }
    }
}

/// The posterior covariance between grid cells, from the GP (this crate knows none).
pub trait PosteriorCovariance: Sync {
    /// Σ(c, x) for every c of `cells` (grid indices; x a grid index too).
    fn covariance(&self, x: usize, cells: &[usize]) -> Vec<f64>;
}

/// A planned sample: the covariance it had with its disc's cells when it was
/// taken (after the samples planned before it), and U(x) + σn² then.
#[derive(Clone)]
struct Planned {
    cov: HashMap<usize, f64>,
    s: f64,
}

/// The exact variance drop's state: the variance as the planned samples lower it, and the
/// planned samples (their covariance corrections).
#[derive(Clone)]
pub struct ExactDrop<'a> {
    grid: Grid,
    source: &'a dyn PosteriorCovariance,
    variance: Vec<f64>,
    prior_var: f64,
    noise_var: f64,
    disc: Vec<(isize, isize)>,
    planned: Vec<Planned>,
}

impl<'a> ExactDrop<'a> {
    /// From the posterior variance (row-major, non-finite on land), the GP's covariance,
    /// σ², the planned samples' noise variance and the disc (in length scales) over which
    /// a sample's drop is applied (next to near-noiseless samples the posterior covariance
    /// reaches further than the prior's: 5 l holds all but 4e-5 of σ² there).
    pub fn new(
        grid: Grid,
        variance: &[f64],
        source: &'a dyn PosteriorCovariance,
        prior_var: f64,
        length_scale_m: f64,
        noise_var: f64,
        radius_l: f64,
    ) -> Self {
        let l_cells = length_scale_m / grid.cell_size_m;
        let reach = (radius_l * l_cells).ceil() as isize;
        let disc = (-reach..=reach)
            .flat_map(|dj| (-reach..=reach).map(move |di| (di, dj)))
            .filter(|&(di, dj)| ((di * di + dj * dj) as f64) <= (radius_l * l_cells).powi(2))
            .collect();
        Self {
            grid,
            source,
            variance: variance.to_vec(),
            prior_var,
            noise_var,
            disc,
            planned: Vec::new(),
        }
    }

    /// The variance now, as lowered by the samples planned so far.
    pub fn variance(&self) -> &[f64] {
        &self.variance
    }

    /// Takes a sample at `x`: Σ(c, x) over the disc from the GP, less what the samples
    /// planned before took (Σ_j(c, x) = Σ(c, x) − Σ_{i<j} w_i(c) w_i(x) / s_i), lowers U by
    /// Σ_j(c, x)² / (U(x) + σn²) and returns each cell's new reward.
    pub fn sample_at(&mut self, x: Cell, reward: impl Fn(Cell) -> f64) -> Vec<(Cell, f64)> {
        let g = self.grid;
        let xk = g.index(x.0, x.1);
        let ux = self.variance[xk];
        if !(ux.is_finite() && ux > 0.0) {
            return Vec::new();
        }
        let cells: Vec<usize> = self
            .disc
            .iter()
            .filter_map(|&(di, dj)| {
                let (i, j) = (x.0 as isize + di, x.1 as isize + dj);
                (i >= 0 && j >= 0 && i < g.cols as isize && j < g.rows as isize)
                    .then(|| g.index(i as usize, j as usize))
                    .filter(|&k| self.variance[k].is_finite())
            })
            .collect();
        let mut cov = self.source.covariance(xk, &cells);
        for p in &self.planned {
            let Some(&wx) = p.cov.get(&xk) else { continue };
            for (c, v) in cells.iter().zip(cov.iter_mut()) {
                if let Some(&wc) = p.cov.get(c) {
                    *v -= wc * wx / p.s;
                }
            }
        }
        let s = ux + self.noise_var;
        let mut changes = Vec::with_capacity(cells.len());
        let mut kept = HashMap::with_capacity(cells.len());
        for (&k, &v) in cells.iter().zip(&cov) {
            // U(x) is the posterior's own (with what the basis leaves out); off x, the
            // covariance's square over U(x) + σn², at most the cell's variance.
            let v = if k == xk { ux } else { v };
            let drop = (v * v / s).min(self.variance[k]);
            self.variance[k] -= drop;
            kept.insert(k, v);
            let c = g.cell(k);
            changes.push((c, reward(c) - drop / self.prior_var));
        }
        self.planned.push(Planned { cov: kept, s });
        changes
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
