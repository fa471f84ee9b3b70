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

/// How samples become observation rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Every sample a row; bit-identical positions in a batch merged (exact).
    Exact,
    /// Samples of a batch merged per square bin of `bin_m` metres at their centroid.
    Fast { bin_m: f64 },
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

/// The engine. Construct with [`Gp::new`], feed with [`Gp::add`], read with
/// [`Gp::posterior`].
pub struct Gp {
    cfg: GpConfig,
    grid: Grid,
    water: Vec<bool>,
    /// Grid index and centre of each water cell, in row-major order.
    cells: Vec<(usize, Point)>,
    comps: usize,
    rows: Vec<Row>,
    samples: usize,
    /// Lower factor, `cap × cap` storage, leading `n × n` used.
    l: Mat<f64>,
    /// Wᵀ: water cells × rows (`cells × cap` storage).
    wt: Mat<f64>,
    /// L⁻¹ y (rows × comps) and L⁻¹ 1 (rows × 1), so any prior mean is applied late.
    zy: Mat<f64>,
    z1: Mat<f64>,
    /// colsum(W ∘ W) per water cell.
    reduction: Vec<f64>,
    value_sum: [f64; 3],
}

fn par() -> Par {
    Par::rayon(0)
}

impl Gp {
    pub fn new(grid: Grid, water: Vec<bool>, cfg: GpConfig) -> Result<Self, GpError> {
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
        if let Mode::Fast { bin_m } = cfg.mode {
            positive("bin_m", bin_m)?;
        }
        if water.len() != grid.len() {
            return Err(GpError::Mask {
                got: water.len(),
                expected: grid.len(),
            });
        }
        let cells: Vec<(usize, Point)> = (0..grid.len())
            .filter(|&k| water[k])
            .map(|k| {
                let (i, j) = grid.cell(k);
                (k, grid.cell_centre(i, j))
            })
            .collect();
        let comps = if cfg.with_scalar { 3 } else { 2 };
        Ok(Self {
            cfg,
            grid,
            water,
            l: Mat::zeros(0, 0),
            wt: Mat::zeros(cells.len(), 0),
            zy: Mat::zeros(0, comps),
            z1: Mat::zeros(0, 1),
            reduction: vec![0.0; cells.len()],
            cells,
            comps,
            rows: Vec::new(),
            samples: 0,
            value_sum: [0.0; 3],
        })
    }

    pub fn config(&self) -> &GpConfig {
        &self.cfg
    }

    /// Samples assimilated so far.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Observation rows in the factor (≤ samples).
    pub fn rows(&self) -> usize {
        self.rows.len()
    }

    /// K + D over the engine's observation rows (after merging), the matrix it factors:
    /// for diagnostics such as its condition number.
    pub fn observation_covariance(&self) -> Mat<f64> {
        let kern = self.cfg.kernel;
        Mat::from_fn(self.rows.len(), self.rows.len(), |a, b| {
            let (ra, rb) = (&self.rows[a], &self.rows[b]);
            kern.of_distance2(d2(ra.p, rb.p)) + if a == b { ra.noise } else { 0.0 }
        })
    }

    /// Bytes held by the factor and the cross-covariance.
    pub fn memory_bytes(&self) -> usize {
        8 * (self.l.nrows() * self.l.ncols() + self.wt.nrows() * self.wt.ncols() + self.zy.nrows() * 4)
    }

    /// Groups a batch into observation rows according to the mode. Samples merged into one
    /// row combine by inverse-variance weights (w = 1/σ²): the row's value is Σwy/Σw with
    /// noise 1/Σw, which for samples at one position is exactly the information they carry;
    /// in fast mode the row sits at the weighted centroid.
    fn rows_of(&self, batch: &[Sample]) -> Vec<Row> {
        struct Acc {
            weight: f64,
            x: f64,
            y: f64,
            value: [f64; 3],
            first: usize,
        }
        let mut index: HashMap<(i64, i64), usize> = HashMap::new();
        let mut acc: Vec<Acc> = Vec::new();
        for (n, s) in batch.iter().enumerate() {
            let key = match self.cfg.mode {
                Mode::Exact => (s.p.x_m.to_bits() as i64, s.p.y_m.to_bits() as i64),
                Mode::Fast { bin_m } => ((s.p.x_m / bin_m).floor() as i64, (s.p.y_m / bin_m).floor() as i64),
            };
            let k = *index.entry(key).or_insert_with(|| {
                acc.push(Acc {
                    weight: 0.0,
                    x: 0.0,
                    y: 0.0,
                    value: [0.0; 3],
                    first: n,
                });
                acc.len() - 1
            });
            let w = 1.0 / s.noise_var;
            let a = &mut acc[k];
            a.weight += w;
            a.x += w * s.p.x_m;
            a.y += w * s.p.y_m;
            for (sum, x) in a.value.iter_mut().zip([s.u_mps, s.v_mps, s.scalar.unwrap_or(0.0)]) {
                *sum += w * x;
            }
        }
        acc.into_iter()
            .map(|a| Row {
                // Exact mode merges only bit-identical positions: keep that position.
                p: match self.cfg.mode {
                    Mode::Exact => batch[a.first].p,
                    Mode::Fast { .. } => Point::new(a.x / a.weight, a.y / a.weight),
                },
                noise: 1.0 / a.weight,
                value: a.value.map(|v| v / a.weight),
                first_sample: a.first,
            })
            .collect()
    }

    /// Adds a batch of samples (already validated: see [`crate::validate_samples`]).
    pub fn add(&mut self, batch: &[Sample]) -> Result<(), GpError> {
        if batch.is_empty() {
            return Ok(());
        }
        if self.cfg.with_scalar
            && let Some(row) = batch.iter().position(|s| s.scalar.is_none())
        {
            return Err(SampleError::MissingScalar { row }.into());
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
        })?;
        for s in batch {
            self.value_sum[0] += s.u_mps;
            self.value_sum[1] += s.v_mps;
            self.value_sum[2] += s.scalar.unwrap_or(0.0);
        }
        self.samples += batch.len();
        Ok(())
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
        let kern = self.cfg.kernel;
        let cw = self.cells.len();
        // Z = L⁻¹ C, C = K(X_old, X_new).
        let mut z = Mat::from_fn(n, k, |a, b| kern.of_distance2(d2(self.rows[a].p, new[b].p)));
        if n > 0 {
            solve_lower_triangular_in_place(self.l.as_ref().submatrix(0, 0, n, n), z.as_mut(), par());
        }
        // S = K_new + D_new − ZᵀZ, then L₂₂ = chol(S).
        let mut s = Mat::from_fn(k, k, |a, b| {
            kern.of_distance2(d2(new[a].p, new[b].p)) + if a == b { new[a].noise } else { 0.0 }
        });
        if n > 0 {
            matmul(s.as_mut(), Accum::Add, z.transpose(), z.as_ref(), -1.0, par());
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
                par(),
            );
            matmul(
                z1_new.as_mut(),
                Accum::Add,
                z.transpose(),
                self.z1.as_ref().submatrix(0, 0, n, 1),
                -1.0,
                par(),
            );
        }
        solve_lower_triangular_in_place(l22, zy_new.as_mut(), par());
        solve_lower_triangular_in_place(l22, z1_new.as_mut(), par());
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
                par(),
            );
        }
        // Solve L₂₂ X = Gᵀ for X = W_new (k × cells), in place on Gᵀ's view.
        solve_lower_triangular_in_place(l22, g.as_mut().transpose_mut(), par());
        add_column_squares(&mut self.reduction, g.as_ref());
        self.wt.as_mut().submatrix_mut(0, n, cw, k).copy_from(&g);
        self.rows.extend_from_slice(new);
        Ok(())
    }

    /// The prior mean per component.
    fn prior_mean(&self) -> [f64; 3] {
        match self.cfg.prior_mean {
            PriorMean::Zero => [0.0; 3],
            PriorMean::SampleMean if self.samples > 0 => {
                let n = self.samples as f64;
                [self.value_sum[0] / n, self.value_sum[1] / n, self.value_sum[2] / n]
            }
            PriorMean::SampleMean => [0.0; 3],
        }
    }

    /// The posterior at every cell (NaN on land).
    pub fn posterior(&self) -> Posterior {
        let n = self.rows.len();
        let cw = self.cells.len();
        let mu = self.prior_mean();
        let zc = Mat::from_fn(n, self.comps, |r, c| self.zy[(r, c)] - mu[c] * self.z1[(r, 0)]);
        let mut mean = Mat::from_fn(cw, self.comps, |_, c| mu[c]);
        if n > 0 {
            matmul(
                mean.as_mut(),
                Accum::Add,
                self.wt.as_ref().submatrix(0, 0, cw, n),
                zc.as_ref(),
                1.0,
                par(),
            );
        }
        let len = self.grid.len();
        let mut out = Posterior {
            grid: self.grid,
            water: self.water.clone(),
            mean_u: vec![f64::NAN; len],
            mean_v: vec![f64::NAN; len],
            mean_scalar: self.cfg.with_scalar.then(|| vec![f64::NAN; len]),
            variance: vec![f64::NAN; len],
            samples: self.samples,
            rows: n,
        };
        for (c, &(k, _)) in self.cells.iter().enumerate() {
            out.mean_u[k] = mean[(c, 0)];
            out.mean_v[k] = mean[(c, 1)];
            if let Some(s) = out.mean_scalar.as_mut() {
                s[k] = mean[(c, 2)];
            }
            // Rounding can push a fully determined cell a hair below zero.
            out.variance[k] = (self.cfg.kernel.variance - self.reduction[c]).max(0.0);
        }
        out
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Sample;

    /// Every test sample's noise variance.
    const NOISE: f64 = 1e-4;

    /// σ² = 1, l = 4 cells of 5 m, zero prior, exact: simple numbers to check against.
    fn unit() -> GpConfig {
        GpConfig {
            kernel: SquaredExponential {
                variance: 1.0,
                length_scale_m: 20.0,
            },
            prior_mean: PriorMean::Zero,
            ..GpConfig::new(5.0)
        }
    }

    fn small() -> (Grid, Vec<bool>) {
        let g = Grid::new(12, 8, 5.0, Point::default()).unwrap();
        let mut water = vec![true; g.len()];
        water[g.index(11, 7)] = false;
        (g, water)
    }

    fn close(a: &Posterior, b: &Posterior, tol: f64) {
        for k in 0..a.grid.len() {
            if a.water[k] {
                assert!(
                    (a.mean_u[k] - b.mean_u[k]).abs() < tol,
                    "mean_u at {k}: {} vs {}",
                    a.mean_u[k],
                    b.mean_u[k]
                );
                assert!((a.mean_v[k] - b.mean_v[k]).abs() < tol);
                assert!((a.variance[k] - b.variance[k]).abs() < tol);
            } else {
                assert!(
                    a.mean_u[k].is_nan() && a.variance[k].is_nan(),
                    "land gets no prediction"
                );
            }
        }
    }

    #[test]
    fn no_samples_is_the_prior_and_land_has_no_prediction() {
        let (g, water) = small();
        let gp = Gp::new(g, water, unit()).unwrap();
        let p = gp.posterior();
        close(
            &p,
            &Posterior {
                mean_u: vec![0.0; g.len()],
                mean_v: vec![0.0; g.len()],
                variance: vec![1.0; g.len()],
                ..p.clone()
            },
            1e-15,
        );
        assert!(p.mean_u[g.index(11, 7)].is_nan());
    }

    #[test]
    fn merging_repeats_equals_keeping_them_and_batches_equal_one_build() {
        let (g, water) = small();
        let s: Vec<Sample> = (0..30)
            .map(|k| {
                let x = 2.5 + 5.0 * (k % 7) as f64;
                Sample::flow(
                    x,
                    2.5 + 5.0 * (k % 4) as f64,
                    0.01 * k as f64,
                    -0.02 * (k % 5) as f64,
                    NOISE,
                )
            })
            .collect();
        let cfg = unit();
        let mut merged = Gp::new(g, water.clone(), cfg).unwrap();
        merged.add(&s).unwrap();
        assert!(merged.rows() < s.len(), "repeats at one position become one row");
        let mut separate = Gp::new(g, water.clone(), cfg).unwrap();
        for one in &s {
            separate.add(std::slice::from_ref(one)).unwrap();
        }
        assert_eq!(separate.rows(), s.len());
        close(&merged.posterior(), &separate.posterior(), 1e-9);
    }

    fn fast() -> GpConfig {
        GpConfig {
            mode: Mode::Fast { bin_m: 5.0 },
            ..unit()
        }
    }

    #[test]
    fn fast_mode_with_one_sample_per_bin_is_exact() {
        let (g, water) = small();
        // One sample in each of 20 different 5 m bins, anywhere inside its bin.
        let s: Vec<Sample> = (0..20)
            .map(|k| {
                let (i, j) = (k % 10, k / 10 * 3);
                Sample::flow(
                    5.0 * i as f64 + 0.7 + 0.2 * j as f64,
                    5.0 * j as f64 + 4.1,
                    0.03 * k as f64,
                    -0.01,
                    NOISE,
                )
            })
            .collect();
        let mut f = Gp::new(g, water.clone(), fast()).unwrap();
        f.add(&s).unwrap();
        assert_eq!(f.rows(), 20);
        let mut e = Gp::new(g, water, unit()).unwrap();
        e.add(&s).unwrap();
        close(&f.posterior(), &e.posterior(), 1e-12);
    }

    #[test]
    fn fast_mode_merges_a_bins_samples_by_inverse_variance_at_their_centroid() {
        let (g, water) = small();
        // Three bins holding 1, 2 and 4 samples of a batch, of unequal noise.
        type S = (f64, f64, f64, f64, f64);
        let groups: [&[S]; 3] = [
            &[(12.0, 3.0, 0.2, 0.1, 1e-4)],
            &[(21.0, 11.0, 0.3, 0.0, 1e-4), (24.0, 14.0, 0.1, 0.2, 4e-3)],
            &[
                (31.0, 31.0, 0.0, 0.0, 4e-3),
                (34.5, 31.5, 0.4, -0.2, 2e-3),
                (30.5, 34.0, 0.2, 0.1, 4e-3),
                (33.0, 33.0, -0.1, 0.3, 1e-3),
            ],
        ];
        let batch: Vec<Sample> = groups
            .iter()
            .flat_map(|g| g.iter().map(|&(x, y, u, v, n)| Sample::flow(x, y, u, v, n)))
            .collect();
        let mut f = Gp::new(g, water.clone(), fast()).unwrap();
        f.add(&batch).unwrap();
        assert_eq!((f.rows(), f.samples()), (3, 7));
        // The same as a dense GP, written out here from the formulas, with one observation
        // per bin: weights w = 1/σ², at Σwx/Σw, of value Σwy/Σw, with noise 1/Σw.
        let cfg = fast();
        let rows: Vec<(Point, [f64; 2], f64)> = groups
            .iter()
            .map(|g| {
                let w: f64 = g.iter().map(|s| 1.0 / s.4).sum();
                let mean = |f: fn(&S) -> f64| g.iter().map(|s| f(s) / s.4).sum::<f64>() / w;
                (
                    Point::new(mean(|s| s.0), mean(|s| s.1)),
                    [mean(|s| s.2), mean(|s| s.3)],
                    1.0 / w,
                )
            })
            .collect();
        let (s2, l) = (cfg.kernel.variance, cfg.kernel.length_scale_m);
        let k = |a: Point, b: Point| s2 * (-((a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2)) / (2.0 * l * l)).exp();
        let a = Mat::from_fn(3, 3, |r, c| {
            k(rows[r].0, rows[c].0) + if r == c { rows[r].2 } else { 0.0 }
        });
        let chol = a.llt(Side::Lower).unwrap();
        let y = Mat::from_fn(3, 2, |r, c| rows[r].1[c]);
        let alpha = faer::linalg::solvers::Solve::solve(&chol, &y);
        let p = f.posterior();
        for c in (0..g.len()).filter(|&c| water[c]) {
            let (i, j) = g.cell(c);
            let at = g.cell_centre(i, j);
            let kx = Mat::from_fn(3, 1, |r, _| k(rows[r].0, at));
            let w = faer::linalg::solvers::Solve::solve(&chol, &kx);
            let mean_u: f64 = (0..3).map(|r| kx[(r, 0)] * alpha[(r, 0)]).sum();
            let var = s2 - (0..3).map(|r| kx[(r, 0)] * w[(r, 0)]).sum::<f64>();
            assert!(
                (p.mean_u[c] - mean_u).abs() < 1e-9,
                "cell {c}: {} vs {mean_u}",
                p.mean_u[c]
            );
            assert!(
                (p.variance[c] - var).abs() < 1e-9,
                "cell {c}: {} vs {var}",
                p.variance[c]
            );
        }
    }

    #[test]
    fn fast_mode_merges_within_a_batch_only() {
        let (g, water) = small();
        let s = [
            Sample::flow(11.0, 11.0, 0.2, 0.0, NOISE),
            Sample::flow(13.0, 12.0, 0.4, 0.1, NOISE),
        ];
        let mut one_by_one = Gp::new(g, water.clone(), fast()).unwrap();
        for x in &s {
            one_by_one.add(std::slice::from_ref(x)).unwrap();
        }
        assert_eq!(one_by_one.rows(), 2, "samples of different updates stay separate rows");
        let mut e = Gp::new(g, water, unit()).unwrap();
        e.add(&s).unwrap();
        close(&one_by_one.posterior(), &e.posterior(), 1e-12);
    }

    #[test]
    fn sample_mean_prior_shifts_far_cells_to_the_mean() {
        let g = Grid::new(40, 8, 5.0, Point::default()).unwrap();
        let water = vec![true; g.len()];
        let cfg = GpConfig {
            prior_mean: PriorMean::SampleMean,
            ..unit()
        };
        let mut gp = Gp::new(g, water, cfg).unwrap();
        gp.add(&[
            Sample::flow(2.5, 2.5, 0.4, 0.2, NOISE),
            Sample::flow(7.5, 2.5, 0.2, 0.0, NOISE),
        ])
        .unwrap();
        let p = gp.posterior();
        let far = g.index(39, 7);
        assert!((p.mean_u[far] - 0.3).abs() < 1e-3 && (p.mean_v[far] - 0.1).abs() < 1e-3);
        let near = g.index(0, 0);
        assert!((p.mean_u[near] - 0.4).abs() < 1e-2 && p.variance[near] < 1e-3);
    }

    #[test]
    fn a_scalar_is_assimilated_like_a_flow_component() {
        let (g, water) = small();
        let cfg = GpConfig {
            with_scalar: true,
            ..unit()
        };
        let mut gp = Gp::new(g, water.clone(), cfg).unwrap();
        let s: Vec<Sample> = (0..12)
            .map(|k| Sample {
                scalar: Some(10.0 + k as f64),
                ..Sample::flow(3.0 + 4.0 * k as f64, 11.0, 0.1, 0.2, NOISE)
            })
            .collect();
        gp.add(&s).unwrap();
        let p = gp.posterior();
        // The same positions with the scalar as u give the same mean.
        let as_u: Vec<Sample> = s
            .iter()
            .map(|x| Sample::flow(x.p.x_m, x.p.y_m, x.scalar.unwrap(), 0.0, NOISE))
            .collect();
        let mut ref_gp = Gp::new(g, water, unit()).unwrap();
        ref_gp.add(&as_u).unwrap();
        let q = ref_gp.posterior();
        let scalar = p.mean_scalar.as_ref().unwrap();
        for k in (0..g.len()).filter(|&k| p.water[k]) {
            assert!((scalar[k] - q.mean_u[k]).abs() < 1e-9 && (p.variance[k] - q.variance[k]).abs() < 1e-12);
        }
        // A batch without the scalar is refused, naming the row.
        let e = gp.add(&[Sample::flow(1.0, 1.0, 0.0, 0.0, NOISE)]).unwrap_err();
        assert!(
            e.to_string().contains("row 0") && e.to_string().contains("scalar"),
            "{e}"
        );
    }

    #[test]
    fn a_covariance_that_is_not_positive_definite_names_the_sample() {
        let (g, water) = small();
        let mut gp = Gp::new(g, water, unit()).unwrap();
        gp.add(&[Sample::flow(30.0, 20.0, 0.1, 0.0, NOISE)]).unwrap();
        // Samples a tenth of a millimetre apart with a vanishing noise variance are
        // numerically one point.
        let batch: Vec<Sample> = (0..4)
            .map(|k| Sample::flow(10.0 + 1e-4 * k as f64, 20.0, 0.1, 0.0, 1e-30))
            .collect();
        match gp.add(&batch) {
            Err(GpError::NotPositiveDefinite { sample, row, noise_var }) => {
                assert!((1..4).contains(&sample), "sample {sample}");
                assert_eq!(row, 1 + sample, "one earlier row, one row per sample");
                assert_eq!(noise_var, 1e-30);
            }
            other => panic!("expected a named failure, got {other:?}"),
        }
    }

    #[test]
    fn a_batch_too_large_for_memory_is_refused_before_allocating() {
        let field = driftfleet_ocean::embedded::norkyst(0).unwrap();
        let g = *field.grid();
        let mut gp = Gp::new(g, field.water().to_vec(), unit()).unwrap();
        // 40,000 distinct positions in exact mode: the factor alone would be 12.8 GB.
        let batch: Vec<Sample> = (0..40_000)
            .map(|k| Sample::flow(10.0 + (k % 700) as f64, 10.0 + (k / 700) as f64 * 0.5, 0.1, 0.0, NOISE))
            .collect();
        let e = gp.add(&batch).unwrap_err();
        assert!(matches!(e, GpError::TooLarge { rows: 40_000, .. }), "{e}");
        assert!(e.to_string().contains("over the limit of 16 GiB"), "{e}");
        assert_eq!((gp.rows(), gp.samples()), (0, 0), "nothing was half-added");
    }

    #[test]
    fn bad_settings_are_named() {
        let (g, water) = small();
        let cfg = GpConfig {
            kernel: SquaredExponential {
                variance: 0.0,
                length_scale_m: 20.0,
            },
            ..unit()
        };
        assert!(
            Gp::new(g, water.clone(), cfg)
                .err()
                .unwrap()
                .to_string()
                .contains("kernel.variance")
        );
        assert!(
            Gp::new(g, vec![true; 3], unit())
                .err()
                .unwrap()
                .to_string()
                .contains("3 cells")
        );
    }
}
