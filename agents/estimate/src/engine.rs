//! The assimilation engine: an incrementally grown Cholesky factor of K + D over the
//! observation rows and the whitened cross-covariance to every water cell.
//!
//! With L Lᵀ = K_XX + D, z = L⁻¹(y − μ) and W = L⁻¹ K_X*, the posterior at the cells is
//! mean = μ + Wᵀ z and variance = σ² − colsum(W ∘ W). Appending k rows with
//! C = K(X_old, X_new) and Z = L⁻¹ C gives L₂₁ = Zᵀ, L₂₂ = chol(K_new + D_new − ZᵀZ),
//! z_new = L₂₂⁻¹(y_new − μ − Zᵀ z_old) and W_new = L₂₂⁻¹(K_new,* − Zᵀ W_old): O(k·n·cells)
//! work, the same code path as a build from scratch (n = 0).
//!
//! A row is a point or, for a drifter sample whose path is long enough, the mean of the
//! field along its path; a path row's covariances are integrals along it, by composite
//! 4-point Gauss–Legendre on pieces of at most l/8 (exact to ≈1e-12 for the SE kernel, and
//! to the kernel's smoothness for Matérn: the reference the spectral path rows are tested
//! against).

use std::collections::HashMap;

use driftfleet_ocean::{FlowField, Grid, Point};
use faer::linalg::cholesky::llt::factor::LltError;
use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Accum, Mat, MatRef, Par, Side};
use rayon::prelude::*;
use thiserror::Error;

use crate::basis::Resolution;
use crate::information::{Support, support};
use crate::{Kernel, Sample, SampleError};

/// The GP's prior mean.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Mode {
    /// One factor over every sample (bit-identical point positions in a batch merged,
    /// which is exact). The reference.
    Exact,
    /// The reduced-rank spectral GP (the default, `crate::spectral`): within a measured
    /// bound of exact (`docs/assimilation.md`), its statistics additive.
    Spectral(Resolution),
}

impl Mode {
    /// The default: spectral at Ω l = 4.8, padding 2.25 l.
    pub const SPECTRAL: Mode = Mode::Spectral(Resolution::DEFAULT);
}

/// Assimilation settings. Observation noise is not here: every sample carries its own.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GpConfig {
    pub kernel: Kernel,
    pub prior_mean: PriorMean,
    pub mode: Mode,
    /// Also assimilate the scalar I.
    pub with_scalar: bool,
    /// A drifter sample whose path (its displacement over its window) is at least this
    /// many length scales long is an observation of the mean along the path; a shorter
    /// one is a point at its midpoint (the two differ by about (h/l)²/24 of the field's
    /// curvature: 3e-3 of σ at h = l/4).
    pub path_min_l: f64,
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
        if cfg.path_min_l.is_nan() || cfg.path_min_l < 0.0 {
            return Err(GpError::Config {
                name: "path_min_l",
                value: cfg.path_min_l,
                expected: "a number of length scales ≥ 0 (infinity: never)",
            });
        }
        if let Mode::Spectral(r) = cfg.mode {
            positive("omega_l", r.omega_l)?;
            if !(r.pad_l.is_finite() && r.pad_l >= 0.0) {
                return Err(GpError::Config {
                    name: "pad_l",
                    value: r.pad_l,
                    expected: "a finite number of length scales ≥ 0 (2.2 or more for the stated accuracy)",
                });
            }
        }
        Ok(())
    }

    /// The project's defaults (`docs/assimilation.md`): the SE kernel with σ² = 0.025
    /// (m/s)², l = 4 cells, the sample-mean prior, the spectral mode, path observations
    /// from l/4. σ² is the embedded fields' component variance about their mean (median
    /// 0.0225, range 0.011–0.050 (m/s)², `driftfleet field stats`).
    pub fn new(cell_size_m: f64) -> Self {
        Self {
            kernel: Kernel::new(cell_size_m),
            prior_mean: PriorMean::SampleMean,
            mode: Mode::SPECTRAL,
            with_scalar: false,
            path_min_l: 0.25,
        }
    }

    /// The shortest path observation (m).
    pub fn path_min_m(&self) -> f64 {
        self.path_min_l * self.kernel.length_scale_m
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
        "{rows} observation rows would need {:.1} GiB for the factor and cell covariances, over the limit of {:.0} GiB; use the spectral mode or fewer samples",
        *bytes as f64 / (1u64 << 30) as f64,
        *limit as f64 / (1u64 << 30) as f64
    )]
    TooLarge { rows: usize, bytes: usize, limit: usize },
    #[error(
        "a spectral basis of {functions} functions (omega_l {omega_l}) would need {:.1} GiB, over the limit of {:.0} GiB; lower omega_l",
        *bytes as f64 / (1u64 << 30) as f64,
        *limit as f64 / (1u64 << 30) as f64
    )]
    BasisTooLarge {
        functions: usize,
        omega_l: f64,
        bytes: usize,
        limit: usize,
    },
    #[error(
        "sample row {sample}: noise_var {noise_var:e} (m/s)² with its values is beyond the spectral statistics' exact sums (noise_var ≥ 1e-9 (m/s)² and |value|/noise_var, value²/noise_var below 2^30)"
    )]
    OutOfRange { sample: usize, noise_var: f64 },
    #[error(
        "the statistics are on another basis (grid, length scale, resolution or path rule) or have other components"
    )]
    BasisMismatch,
    #[error("spectral GP: {why}")]
    Spectral { why: &'static str },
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
    /// The fast criterion's three numbers against a reference posterior on the same grid
    /// (issue 18: max ≤ 5e-3 m/s, RMS ≤ 1e-3 m/s, variance ≤ 1e-3 σ²): max |Δmean| and
    /// RMS |Δmean| over u and v at every water cell, and max |ΔU| / `prior_var`.
    pub fn criterion_against(&self, exact: &Posterior, prior_var: f64) -> (f64, f64, f64) {
        let (mut max, mut sq, mut n, mut var) = (0.0f64, 0.0, 0usize, 0.0f64);
        for k in (0..exact.grid.len()).filter(|&k| exact.water[k]) {
            let (du, dv) = (self.mean_u[k] - exact.mean_u[k], self.mean_v[k] - exact.mean_v[k]);
            max = max.max(du.abs()).max(dv.abs());
            sq += du * du + dv * dv;
            n += 2;
            var = var.max((self.variance[k] - exact.variance[k]).abs() / prior_var);
        }
        (max, (sq / n.max(1) as f64).sqrt(), var)
    }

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

/// One observation row: a point or a path, its noise and the mean of the samples merged
/// into it.
#[derive(Debug, Clone)]
struct Row {
    p: Point,
    /// A path row's quadrature nodes and weights (None: a point).
    nodes: Option<Vec<(Point, f64)>>,
    noise: f64,
    value: [f64; 3],
    /// Index in its batch of the first sample merged into it (for error messages).
    first_sample: usize,
}

/// One exact GP over its observation rows, predicting at a set of cells (every water cell,
/// or one tile's). [`crate::Gp`] owns one or many.
#[derive(Clone)]
pub(crate) struct Engine {
    kernel: Kernel,
    path_min_m: f64,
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
    pub(crate) fn new(grid: Grid, cells: &[usize], kernel: Kernel, path_min_m: f64, comps: usize, par: Par) -> Self {
        let cells: Vec<(usize, Point)> = cells
            .iter()
            .map(|&k| {
                let (i, j) = grid.cell(k);
                (k, grid.cell_centre(i, j))
            })
            .collect();
        Self {
            kernel,
            path_min_m,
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
        Mat::from_fn(self.rows.len(), self.rows.len(), |a, b| {
            let (ra, rb) = (&self.rows[a], &self.rows[b]);
            self.cov(ra, rb) + if a == b { ra.noise } else { 0.0 }
        })
    }

    /// Bytes held by the factor and the cross-covariance.
    pub(crate) fn memory_bytes(&self) -> usize {
        8 * (self.l.nrows() * self.l.ncols() + self.wt.nrows() * self.wt.ncols() + self.zy.nrows() * 4)
    }

    /// Groups a batch into observation rows: point samples at bit-identical positions
    /// become one row by inverse-variance weights (w = 1/σ²): value Σwy/Σw, noise 1/Σw,
    /// exactly the information they carry. Path samples are rows of their own.
    fn rows_of(&self, batch: &[Sample]) -> Vec<Row> {
        struct Acc {
            weight: f64,
            value: [f64; 3],
            first: usize,
            nodes: Option<Vec<(Point, f64)>>,
        }
        let mut index: HashMap<(u64, u64), usize> = HashMap::new();
        let mut acc: Vec<Acc> = Vec::new();
        for (n, s) in batch.iter().enumerate() {
            let w = 1.0 / s.noise_var;
            let values = [s.u_mps, s.v_mps, s.scalar.unwrap_or(0.0)];
            let k = match support(s, self.path_min_m) {
                Support::Point(p) => *index.entry((p.x_m.to_bits(), p.y_m.to_bits())).or_insert_with(|| {
                    acc.push(Acc {
                        weight: 0.0,
                        value: [0.0; 3],
                        first: n,
                        nodes: None,
                    });
                    acc.len() - 1
                }),
                Support::Path(a, b) => {
                    acc.push(Acc {
                        weight: 0.0,
                        value: [0.0; 3],
                        first: n,
                        nodes: Some(path_nodes(a, b, self.kernel.length_scale_m)),
                    });
                    acc.len() - 1
                }
            };
            let a = &mut acc[k];
            a.weight += w;
            for (sum, x) in a.value.iter_mut().zip(values) {
                *sum += w * x;
            }
        }
        acc.into_iter()
            .map(|a| Row {
                p: batch[a.first].p,
                nodes: a.nodes,
                noise: 1.0 / a.weight,
                value: a.value.map(|v| v / a.weight),
                first_sample: a.first,
            })
            .collect()
    }

    /// Cov of two rows: the kernel, or its mean along one or both paths.
    fn cov(&self, a: &Row, b: &Row) -> f64 {
        let k = &self.kernel;
        match (&a.nodes, &b.nodes) {
            (None, None) => k.of_distance2(d2(a.p, b.p)),
            (Some(na), None) => na.iter().map(|&(p, w)| w * k.of_distance2(d2(p, b.p))).sum(),
            (None, Some(nb)) => nb.iter().map(|&(p, w)| w * k.of_distance2(d2(a.p, p))).sum(),
            (Some(na), Some(nb)) => na
                .iter()
                .map(|&(p, w)| w * nb.iter().map(|&(q, v)| v * k.of_distance2(d2(p, q))).sum::<f64>())
                .sum(),
        }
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
        let cw = self.cells.len();
        // Z = L⁻¹ C, C = K(X_old, X_new).
        let mut z = Mat::from_fn(n, k, |a, b| self.cov(&self.rows[a], &new[b]));
        if n > 0 {
            solve_lower_triangular_in_place(self.l.as_ref().submatrix(0, 0, n, n), z.as_mut(), self.par);
        }
        // S = K_new + D_new − ZᵀZ, then L₂₂ = chol(S).
        let mut s = Mat::from_fn(k, k, |a, b| {
            self.cov(&new[a], &new[b]) + if a == b { new[a].noise } else { 0.0 }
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
        // W_newᵀ = (K_*,new − W_oldᵀ Z) L₂₂⁻ᵀ.
        let mut g = self.cross_covariance(new);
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
        self.rows.extend(new.iter().cloned());
        Ok(())
    }

    /// The posterior covariance K(c, x) − w_cᵀ w_x between cell x and each of `cells` (grid
    /// indices of cells it predicts).
    pub(crate) fn covariance(&self, x: usize, cells: &[usize]) -> Vec<f64> {
        let n = self.rows.len();
        let row = |k: usize| self.cells.binary_search_by_key(&k, |&(g, _)| g).ok();
        let Some(rx) = row(x) else {
            return vec![0.0; cells.len()];
        };
        let px = self.cells[rx].1;
        cells
            .iter()
            .map(|&c| {
                let Some(rc) = row(c) else { return 0.0 };
                let reduction: f64 = (0..n).map(|r| self.wt[(rc, r)] * self.wt[(rx, r)]).sum();
                self.kernel.of_distance2(d2(self.cells[rc].1, px)) - reduction
            })
            .collect()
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

impl Engine {
    /// K(cells, rows): for SE point rows separably, σ² f(dx) f(dy) with f tabulated per grid
    /// column and row; otherwise cell by cell.
    fn cross_covariance(&self, rows: &[Row]) -> Mat<f64> {
        let (kern, grid, cells) = (&self.kernel, &self.grid, &self.cells);
        if kern.axis_factor(0.0).is_some() && rows.iter().all(|r| r.nodes.is_none()) {
            let f = |d: f64| kern.axis_factor(d).expect("SE");
            let fx = Mat::from_fn(grid.cols, rows.len(), |i, r| {
                f(grid.cell_centre(i, 0).x_m - rows[r].p.x_m)
            });
            let fy = Mat::from_fn(grid.rows, rows.len(), |j, r| {
                f(grid.cell_centre(0, j).y_m - rows[r].p.y_m)
            });
            return Mat::from_fn(cells.len(), rows.len(), |c, r| {
                let (i, j) = grid.cell(cells[c].0);
                kern.variance * fx[(i, r)] * fy[(j, r)]
            });
        }
        let mut out = Mat::<f64>::zeros(cells.len(), rows.len());
        out.par_col_chunks_mut(1).enumerate().for_each(|(r, mut col)| {
            let row = &rows[r];
            for (c, &(_, centre)) in cells.iter().enumerate() {
                col[(c, 0)] = match &row.nodes {
                    None => kern.of_distance2(d2(row.p, centre)),
                    Some(nodes) => nodes.iter().map(|&(p, w)| w * kern.of_distance2(d2(p, centre))).sum(),
                };
            }
        });
        out
    }
}

/// Quadrature of the mean along a straight path: composite 4-point Gauss–Legendre on
/// pieces of at most l/8, weights summing to 1.
fn path_nodes(a: Point, b: Point, length_scale_m: f64) -> Vec<(Point, f64)> {
    const X: [f64; 4] = [
        -0.861_136_311_594_052_6,
        -0.339_981_043_584_856_3,
        0.339_981_043_584_856_3,
        0.861_136_311_594_052_6,
    ];
    const W: [f64; 4] = [
        0.347_854_845_137_453_9,
        0.652_145_154_862_546_1,
        0.652_145_154_862_546_1,
        0.347_854_845_137_453_9,
    ];
    let len = ((b.x_m - a.x_m).powi(2) + (b.y_m - a.y_m).powi(2)).sqrt();
    let pieces = ((8.0 * len / length_scale_m).ceil() as usize).max(1);
    let mut out = Vec::with_capacity(4 * pieces);
    for k in 0..pieces {
        for (x, w) in X.iter().zip(W) {
            let f = (k as f64 + 0.5 * (1.0 + x)) / pieces as f64;
            out.push((
                Point::new(a.x_m + f * (b.x_m - a.x_m), a.y_m + f * (b.y_m - a.y_m)),
                0.5 * w / pieces as f64,
            ));
        }
    }
    out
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
