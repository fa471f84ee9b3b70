//! The assimilation engine: an incrementally grown Cholesky factor of K + D over the
//! observation rows and the whitened cross-covariance to every water cell.
//!
//! With L Lᵀ = K_XX + D, z = L⁻¹(y − μ) and W = L⁻¹ K_X*, the posterior at the cells is
//! mean = μ + Wᵀ z and variance = σ² − colsum(W ∘ W). Appending k rows with
//! C = K(X_old, X_new) and Z = L⁻¹ C gives L₂₁ = Zᵀ, L₂₂ = chol(K_new + D_new − ZᵀZ),
//! z_new = L₂₂⁻¹(y_new − μ − Zᵀ z_old) and W_new = L₂₂⁻¹(K_new,* − Zᵀ W_old): O(k·n·cells)
//! work, the same code path as a build from scratch (n = 0).

use std::collections::HashMap;

use driftfleet_ocean::{FlowField, Grid, Point};
use faer::linalg::cholesky::llt::factor::LltError;
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Accum, Mat, MatRef, Par, Side};
use thiserror::Error;

use crate::{Sample, SampleError, SquaredExponential};

/// The GP's prior mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PriorMean {
    /// Zero (the paper's GPy default).
    Zero,
    /// The mean of every sample received so far, per component (the default: the
    /// embedded fields' means reach 0.44 m/s, their tidal flow).
    SampleMean,
}

impl PriorMean {
    /// The names used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            PriorMean::Zero => "zero",
            PriorMean::SampleMean => "sample-mean",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        [PriorMean::Zero, PriorMean::SampleMean]
            .into_iter()
            .find(|p| p.name() == s)
    }
}

/// How the posterior is computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// One factor over every sample (bit-identical positions in a batch merged, which is
    /// exact). The reference.
    Exact,
    /// Square tiles of `tile_l` length scales, each an exact GP over the samples within
    /// `halo_l` length scales of it (`crate::tiled`). Not exact: samples beyond the halo are
    /// left out; its error is measured in `docs/assimilation.md`.
    Tiled { tile_l: f64, halo_l: f64 },
}

impl Mode {
    /// The default fast mode: tiles of 5 l with halos of 6 l (100 m and 120 m at l = 20 m).
    pub const TILED: Mode = Mode::Tiled {
        tile_l: 5.0,
        halo_l: 6.0,
    };
}

/// Assimilation settings. Observation noise is not here: every sample carries its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpConfig {
    pub kernel: SquaredExponential,
    pub prior_mean: PriorMean,
    pub mode: Mode,
    /// Also assimilate the scalar I.
    pub with_scalar: bool,
}

impl GpConfig {
    /// Every setting in range, named otherwise (`Gp::new` checks it; a mission checks it
    /// before it starts).
    pub fn validate(&self) -> Result<(), GpError> {
        let cfg = self;
        let positive = |name, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(GpError::Config {
                    name,
                    value,
                    expected: "a positive finite number",
                })
            }
        };
        positive("kernel.variance", cfg.kernel.variance)?;
        positive("kernel.length_scale_m", cfg.kernel.length_scale_m)?;
        if let Mode::Tiled { tile_l, halo_l } = cfg.mode {
            positive("tile_l", tile_l)?;
            if !(halo_l.is_finite() && halo_l >= 0.0) {
                return Err(GpError::Config {
                    name: "halo_l",
                    value: halo_l,
                    expected: "a finite number of length scales ≥ 0",
                });
            }
        }
        Ok(())
    }

    /// The project's defaults (`docs/assimilation.md`): σ² = 0.025 (m/s)², l = 4 cells, the
    /// sample-mean prior, exact mode. σ² is the embedded fields' component variance about
    /// their mean (median 0.0225, range 0.011–0.050 (m/s)², `driftfleet field stats`).
    pub fn new(cell_size_m: f64) -> Self {
        Self {
            kernel: SquaredExponential::new(cell_size_m),
            prior_mean: PriorMean::SampleMean,
            mode: Mode::Exact,
            with_scalar: false,
        }
    }
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum GpError {
    #[error(transparent)]
    Sample(#[from] SampleError),
    #[error("invalid GP setting `{name}` = {value}: expected {expected}")]
    Config {
        name: &'static str,
        value: f64,
        expected: &'static str,
    },
    #[error(
        "{rows} observation rows would need {:.1} GiB for the factor and cell covariances, over the limit of {:.0} GiB; use the fast mode or fewer samples",
        *bytes as f64 / (1u64 << 30) as f64,
        *limit as f64 / (1u64 << 30) as f64
    )]
    TooLarge { rows: usize, bytes: usize, limit: usize },
    #[error("water mask has {got} cells, the grid {expected}")]
    Mask { got: usize, expected: usize },
    #[error(
        "sample row {sample} makes the covariance not positive definite (observation row {row}): it is too close to earlier samples for its noise variance {noise_var}"
    )]
    NotPositiveDefinite {
        /// The offending sample: its index in the batch given to [`Gp::add`].
        sample: usize,
        row: usize,
        noise_var: f64,
    },
}

/// The posterior on the grid: NaN at land cells.
#[derive(Debug, Clone, PartialEq)]
pub struct Posterior {
    pub grid: Grid,
    pub water: Vec<bool>,
    pub mean_u: Vec<f64>,
    pub mean_v: Vec<f64>,
    pub mean_scalar: Option<Vec<f64>>,
    /// Shared by every component (same inputs, same kernel).
    pub variance: Vec<f64>,
    /// Samples and observation rows behind it.
    pub samples: usize,
    pub rows: usize,
}

impl Posterior {
    /// The posterior mean as a flow field (0 at land), e.g. for the planner to advect
    /// predicted drifters through.
    pub fn mean_field(&self) -> FlowField {
        let finite = |x: &f64| if x.is_finite() { *x } else { 0.0 };
        FlowField::new(
            self.grid,
            self.mean_u.iter().map(finite).collect(),
            self.mean_v.iter().map(finite).collect(),
            self.water.clone(),
        )
        .expect("a posterior's arrays match its grid")
    }
}

/// One observation row: a position, its noise and the mean of the samples merged into it.
#[derive(Debug, Clone, Copy)]
struct Row {
    p: Point,
    noise: f64,
    value: [f64; 3],
    /// Index in its batch of the first sample merged into it (for error messages).
    first_sample: usize,
}

/// One exact GP over its observation rows, predicting at a set of cells (every water cell,
/// or one tile's). [`crate::Gp`] owns one or many.
pub(crate) struct Engine {
    kernel: SquaredExponential,
    comps: usize,
    grid: Grid,
    par: Par,
    /// Grid index and centre of each cell it predicts, in row-major order.
    cells: Vec<(usize, Point)>,
    rows: Vec<Row>,
    /// Lower factor, `cap × cap` storage, leading `n × n` used.
    l: Mat<f64>,
    /// Wᵀ: water cells × rows (`cells × cap` storage).
    wt: Mat<f64>,
    /// L⁻¹ y (rows × comps) and L⁻¹ 1 (rows × 1), so any prior mean is applied late.
    zy: Mat<f64>,
    z1: Mat<f64>,
    /// colsum(W ∘ W) per cell.
    reduction: Vec<f64>,
}

impl Engine {
    /// An engine predicting at `cells` (grid indices), with `comps` components, running its
    /// linear algebra with `par`.
    pub(crate) fn new(grid: Grid, cells: &[usize], kernel: SquaredExponential, comps: usize, par: Par) -> Self {
        let cells: Vec<(usize, Point)> = cells
            .iter()
            .map(|&k| {
                let (i, j) = grid.cell(k);
                (k, grid.cell_centre(i, j))
            })
            .collect();
        Self {
            kernel,
            comps,
            grid,
            par,
            l: Mat::zeros(0, 0),
            wt: Mat::zeros(cells.len(), 0),
            zy: Mat::zeros(0, comps),
            z1: Mat::zeros(0, 1),
            reduction: vec![0.0; cells.len()],
            cells,
            rows: Vec::new(),
        }
    }

    /// Observation rows in the factor.
    pub(crate) fn rows(&self) -> usize {
        self.rows.len()
    }

    /// K + D over the engine's observation rows (after merging), the matrix it factors:
    /// for diagnostics such as its condition number.
    pub(crate) fn observation_covariance(&self) -> Mat<f64> {
        let kern = self.kernel;
        Mat::from_fn(self.rows.len(), self.rows.len(), |a, b| {
            let (ra, rb) = (&self.rows[a], &self.rows[b]);
            kern.of_distance2(d2(ra.p, rb.p)) + if a == b { ra.noise } else { 0.0 }
        })
    }

    /// Bytes held by the factor and the cross-covariance.
    pub(crate) fn memory_bytes(&self) -> usize {
        8 * (self.l.nrows() * self.l.ncols() + self.wt.nrows() * self.wt.ncols() + self.zy.nrows() * 4)
    }

    /// Groups a batch into observation rows: samples at bit-identical positions become one
    /// row by inverse-variance weights (w = 1/σ²): value Σwy/Σw, noise 1/Σw, exactly the
    /// information they carry.
    fn rows_of(&self, batch: &[Sample]) -> Vec<Row> {
        struct Acc {
            weight: f64,
            value: [f64; 3],
            first: usize,
        }
        let mut index: HashMap<(u64, u64), usize> = HashMap::new();
        let mut acc: Vec<Acc> = Vec::new();
        for (n, s) in batch.iter().enumerate() {
            let key = (s.p.x_m.to_bits(), s.p.y_m.to_bits());
            let k = *index.entry(key).or_insert_with(|| {
                acc.push(Acc {
                    weight: 0.0,
                    value: [0.0; 3],
                    first: n,
                });
                acc.len() - 1
            });
            let w = 1.0 / s.noise_var;
            let a = &mut acc[k];
            a.weight += w;
            for (sum, x) in a.value.iter_mut().zip([s.u_mps, s.v_mps, s.scalar.unwrap_or(0.0)]) {
                *sum += w * x;
            }
        }
        acc.into_iter()
            .map(|a| Row {
                p: batch[a.first].p,
                noise: 1.0 / a.weight,
                value: a.value.map(|v| v / a.weight),
                first_sample: a.first,
            })
            .collect()
    }

    /// Adds a batch of samples (validated by the caller). A not-positive-definite failure
    /// names the sample by its index in `batch`.
    pub(crate) fn add(&mut self, batch: &[Sample]) -> Result<(), GpError> {
        if batch.is_empty() {
            return Ok(());
        }
        let new = self.rows_of(batch);
        self.append(&new).map_err(|e| match e {
            // Name the sample's own noise rather than its merged row's.
            GpError::NotPositiveDefinite { sample, row, .. } => GpError::NotPositiveDefinite {
                sample,
                row,
                noise_var: batch[sample].noise_var,
            },
            e => e,
        })
    }

    /// The most memory the engine's state and one append's temporaries may take (16 GiB):
    /// the factor grows as rows², the cell covariances as cells × rows, and a request
    /// beyond this is refused with an error instead of aborting on allocation.
    pub const MEMORY_LIMIT_BYTES: usize = 16 << 30;

    /// Bytes held with `cap` rows of capacity while appending `k` rows to `n`.
    fn bytes_for(&self, cap: usize, n: usize, k: usize) -> Option<usize> {
        let cells = self.cells.len();
        let words = cap
            .checked_mul(cap)?
            .checked_add(cells.checked_mul(cap)?)?
            .checked_add(k.checked_mul(k + n + cells)?)?;
        words.checked_mul(8)
    }

    fn reserve(&mut self, need: usize, k: usize) -> Result<(), GpError> {
        let cap = self.l.nrows();
        let n = self.rows.len();
        let fits = |bytes: Option<usize>| bytes.is_some_and(|b| b <= Self::MEMORY_LIMIT_BYTES);
        if !fits(self.bytes_for(need.max(cap), n, k)) {
            return Err(GpError::TooLarge {
                rows: need,
                bytes: self.bytes_for(need, n, k).unwrap_or(usize::MAX),
                limit: Self::MEMORY_LIMIT_BYTES,
            });
        }
        if need <= cap {
            return Ok(());
        }
        // Grow by half again plus a margin: a mission appends ~100 rows per update, and each
        // growth copies the factor and the cell covariances. Near the limit, exactly.
        let mut new_cap = need.max(cap + cap / 2).max(need + 512);
        if !fits(self.bytes_for(new_cap, n, k)) {
            new_cap = need;
        }
        let n = self.rows.len();
        let mut l = Mat::zeros(new_cap, new_cap);
        l.as_mut()
            .submatrix_mut(0, 0, n, n)
            .copy_from(self.l.as_ref().submatrix(0, 0, n, n));
        let mut wt = Mat::zeros(self.cells.len(), new_cap);
        wt.as_mut()
            .submatrix_mut(0, 0, self.cells.len(), n)
            .copy_from(self.wt.as_ref().submatrix(0, 0, self.cells.len(), n));
        let mut zy = Mat::zeros(new_cap, self.comps);
        zy.as_mut()
            .submatrix_mut(0, 0, n, self.comps)
            .copy_from(self.zy.as_ref().submatrix(0, 0, n, self.comps));
        let mut z1 = Mat::zeros(new_cap, 1);
        z1.as_mut()
            .submatrix_mut(0, 0, n, 1)
            .copy_from(self.z1.as_ref().submatrix(0, 0, n, 1));
        (self.l, self.wt, self.zy, self.z1) = (l, wt, zy, z1);
        Ok(())
    }

    fn append(&mut self, new: &[Row]) -> Result<(), GpError> {
        let n = self.rows.len();
        let k = new.len();
        self.reserve(n + k, k)?;
        let kern = self.kernel;
        let cw = self.cells.len();
        // Z = L⁻¹ C, C = K(X_old, X_new).
        let mut z = Mat::from_fn(n, k, |a, b| kern.of_distance2(d2(self.rows[a].p, new[b].p)));
        if n > 0 {
            solve_lower_triangular_in_place(self.l.as_ref().submatrix(0, 0, n, n), z.as_mut(), self.par);
        }
        // S = K_new + D_new − ZᵀZ, then L₂₂ = chol(S).
        let mut s = Mat::from_fn(k, k, |a, b| {
            kern.of_distance2(d2(new[a].p, new[b].p)) + if a == b { new[a].noise } else { 0.0 }
        });
        if n > 0 {
            matmul(s.as_mut(), Accum::Add, z.transpose(), z.as_ref(), -1.0, self.par);
        }
        let l22 = s.llt(Side::Lower).map_err(|e| {
            let LltError::NonPositivePivot { index } = e;
            GpError::NotPositiveDefinite {
                sample: new[index].first_sample,
                row: n + index,
                noise_var: new[index].noise,
            }
        })?;
        let l22 = l22.L();
        self.l.as_mut().submatrix_mut(n, 0, k, n).copy_from(z.transpose());
        self.l.as_mut().submatrix_mut(n, n, k, k).copy_from(l22);
        // z_new = L₂₂⁻¹ (y_new − Zᵀ z_old), likewise for the ones vector.
        let comps = self.comps;
        let mut zy_new = Mat::from_fn(k, comps, |a, c| new[a].value[c]);
        let mut z1_new = Mat::from_fn(k, 1, |_, _| 1.0);
        if n > 0 {
            matmul(
                zy_new.as_mut(),
                Accum::Add,
                z.transpose(),
                self.zy.as_ref().submatrix(0, 0, n, comps),
                -1.0,
                self.par,
            );
            matmul(
                z1_new.as_mut(),
                Accum::Add,
                z.transpose(),
                self.z1.as_ref().submatrix(0, 0, n, 1),
                -1.0,
                self.par,
            );
        }
        solve_lower_triangular_in_place(l22, zy_new.as_mut(), self.par);
        solve_lower_triangular_in_place(l22, z1_new.as_mut(), self.par);
        self.zy.as_mut().submatrix_mut(n, 0, k, comps).copy_from(&zy_new);
        self.z1.as_mut().submatrix_mut(n, 0, k, 1).copy_from(&z1_new);
        // W_newᵀ = (K_*,new − W_oldᵀ Z) L₂₂⁻ᵀ, built separably: K = σ² f(dx) f(dy).
        let mut g = cross_covariance(&kern, &self.grid, &self.cells, new);
        if n > 0 {
            matmul(
                g.as_mut(),
                Accum::Add,
                self.wt.as_ref().submatrix(0, 0, cw, n),
                z.as_ref(),
                -1.0,
                self.par,
            );
        }
        // Solve L₂₂ X = Gᵀ for X = W_new (k × cells), in place on Gᵀ's view.
        solve_lower_triangular_in_place(l22, g.as_mut().transpose_mut(), self.par);
        add_column_squares(&mut self.reduction, g.as_ref());
        self.wt.as_mut().submatrix_mut(0, n, cw, k).copy_from(&g);
        self.rows.extend_from_slice(new);
        Ok(())
    }

    /// Grid indices of the cells it predicts, in the order of [`Engine::values`].
    pub(crate) fn cell_indices(&self) -> impl Iterator<Item = usize> + '_ {
        self.cells.iter().map(|&(k, _)| k)
    }

    /// The posterior at its cells for prior mean `mu` per component: per cell the mean of
    /// each component and the variance, `[u, v, scalar, variance]`.
    pub(crate) fn values(&self, mu: [f64; 3]) -> Vec<[f64; 4]> {
        let n = self.rows.len();
        let cw = self.cells.len();
        let zc = Mat::from_fn(n, self.comps, |r, c| self.zy[(r, c)] - mu[c] * self.z1[(r, 0)]);
        let mut mean = Mat::from_fn(cw, self.comps, |_, c| mu[c]);
        if n > 0 {
            matmul(
                mean.as_mut(),
                Accum::Add,
                self.wt.as_ref().submatrix(0, 0, cw, n),
                zc.as_ref(),
                1.0,
                self.par,
            );
        }
        (0..cw)
            .map(|c| {
                let scalar = if self.comps > 2 { mean[(c, 2)] } else { f64::NAN };
                // Rounding can push a fully determined cell a hair below zero.
                let var = (self.kernel.variance - self.reduction[c]).max(0.0);
                [mean[(c, 0)], mean[(c, 1)], scalar, var]
            })
            .collect()
    }
}

#[inline]
fn d2(a: Point, b: Point) -> f64 {
    (a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2)
}

/// K(cells, rows): σ² f(dx) f(dy), with f tabulated per grid column and row.
fn cross_covariance(kern: &SquaredExponential, grid: &Grid, cells: &[(usize, Point)], rows: &[Row]) -> Mat<f64> {
    let fx = Mat::from_fn(grid.cols, rows.len(), |i, r| {
        kern.axis_factor(grid.cell_centre(i, 0).x_m - rows[r].p.x_m)
    });
    let fy = Mat::from_fn(grid.rows, rows.len(), |j, r| {
        kern.axis_factor(grid.cell_centre(0, j).y_m - rows[r].p.y_m)
    });
    Mat::from_fn(cells.len(), rows.len(), |c, r| {
        let (i, j) = grid.cell(cells[c].0);
        kern.variance * fx[(i, r)] * fy[(j, r)]
    })
}

fn add_column_squares(acc: &mut [f64], w: MatRef<'_, f64>) {
    for r in 0..w.ncols() {
        let col = w.col(r);
        for (c, a) in acc.iter_mut().enumerate() {
            let x = col[c];
            *a += x * x;
        }
    }
}
