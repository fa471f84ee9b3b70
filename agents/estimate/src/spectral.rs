//! The spectral posterior: Σ = Λ⁻¹, Λ = diag(1/S) + Φᵀ D⁻¹ Φ, over the basis's weights,
//! kept up to date as samples come.
//!
//! * A **rebuild** forms Λ from the [`Information`] (exact sums), factors it, inverts it
//!   and bins Σ into the grid variance: O(m³), the way from scratch.
//! * An **update** takes a batch by Woodbury on Σ: the batch's rows, whitened by their
//!   noise, are compressed to the eigen-directions of their prior-whitened Gram whose
//!   signal-to-noise exceeds 1e-12 (dropping the rest changes the posterior by less than
//!   1e-12 of σ²; repeats and a track's close samples collapse), then
//!   Σ ← Σ − U Uᵀ with U = Σ Fᵀ L_C⁻ᵀ, L_C L_Cᵀ = F Σ Fᵀ + I: O(m² r).
//!
//! [`Spectral::add`] updates a batch of at most m/4 samples and rebuilds for a larger
//! one, a rule of the batch alone, so that every driver feeding the same batches takes the
//! same path and gets the same bits. An update and a rebuild agree to rounding (≤ 1e-12,
//! tested).
//!
//! Variance at a cell is φᵀ Σ φ plus what the basis leaves out of the prior there,
//! σ² − Σ_k S_k φ_k² (the truncated prior's remainder, unobserved by construction).

use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{LltParams, LltRegularization, cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{BlockStructure, matmul as tri_matmul};
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::reborrow::ReborrowMut;
use faer::{Accum, Mat, MatMut, MatRef, Par, Side, Spec};

use crate::basis::Basis;
use crate::information::{Information, Support, support};
use crate::square::Square;
use crate::{GpError, Kernel, Sample};

/// Eigen-directions of a batch with a smaller prior-whitened signal-to-noise are dropped.
const COMPRESS_EPS: f64 = 1e-12;

/// Low-rank columns kept before they are folded into Σ₀.
const FOLD_COLUMNS: usize = 256;

/// The posterior over the weights and what the grid needs of it.
#[derive(Clone)]
pub(crate) struct Spectral {
    basis: Arc<Basis>,
    comps: usize,
    /// S_k, each weight's prior variance.
    prior: Vec<f64>,
    /// σ² − Σ_k S_k φ_k² per grid cell.
    remainder: Vec<f64>,
    info: Information,
    /// Σ = Σ₀ − P Pᵀ: Σ₀ (m × m, lower triangle only) and the updates' low-rank factors
    /// P (m × `low_rank_cols` used), folded into Σ₀ once they are [`FOLD_COLUMNS`] wide.
    /// Deferring the fold reads Σ₀ once per update instead of reading and writing it.
    /// None while Σ₀ is still the prior, diag(S).
    sigma0: Option<Square>,
    low_rank: Mat<f64>,
    low_rank_cols: usize,
    /// Σ Φᵀ D⁻¹ [y_c…, 1]: the posterior weights per component and for the ones vector.
    weights: Mat<f64>,
    /// φᵀ Σ φ per grid cell.
    reduction: Vec<f64>,
    /// Updates since the last rebuild, and the rank they added (for the benchmark).
    pub(crate) updates: usize,
    pub(crate) rebuilds: usize,
    pub(crate) last_rank: usize,
    par: Par,
}

impl Spectral {
    /// The prior: no samples.
    pub(crate) fn new(basis: Arc<Basis>, kernel: Kernel, comps: usize, par: Par) -> Self {
        let prior: Vec<f64> = basis.omega2().iter().map(|&w2| kernel.spectral_density(w2)).collect();
        let reduction = basis.grid_diagonal(&prior);
        let remainder = reduction.iter().map(|r| kernel.variance - r).collect();
        let m = basis.len();
        Self {
            info: Information::new(basis.clone(), comps),
            sigma0: None,
            low_rank: Mat::zeros(m, 0),
            low_rank_cols: 0,
            weights: Mat::zeros(m, comps + 1),
            reduction,
            remainder,
            prior,
            basis,
            comps,
            updates: 0,
            rebuilds: 0,
            last_rank: 0,
            par,
        }
    }

    pub(crate) fn information(&self) -> &Information {
        &self.info
    }

    pub(crate) fn basis(&self) -> &Arc<Basis> {
        &self.basis
    }

    /// Bytes held: Σ, the statistics and the per-cell arrays.
    pub(crate) fn memory_bytes(&self) -> usize {
        let m = self.basis.len();
        let sigma0 = if self.sigma0.is_some() { m * m } else { 0 };
        8 * (sigma0 + m * (self.low_rank.ncols() + self.comps + 2) + 2 * self.reduction.len()) + self.info.bytes()
    }

    /// Adds a batch (validated by the caller): statistics first, then the posterior by an
    /// update or, for a batch of more than m/4 samples, a rebuild. On an error nothing of
    /// the batch is kept.
    pub(crate) fn add(&mut self, batch: &[Sample]) -> Result<(), GpError> {
        if batch.is_empty() {
            return Ok(());
        }
        self.info.check(batch)?;
        if batch.len() > self.basis.len() / 4 {
            let before = self.info.clone();
            self.info.add_checked(batch);
            self.rebuild().inspect_err(|_| {
                // Back to the state before the batch (which was built once already).
                self.info = before;
                let _ = self.rebuild();
            })
        } else {
            self.update(batch)?;
            self.info.add_checked(batch);
            Ok(())
        }
    }

    /// Replaces the statistics (e.g. merged with another vehicle's) and rebuilds.
    pub(crate) fn set_information(&mut self, info: Information) -> Result<(), GpError> {
        if info.basis().id() != self.basis.id() || info.components() != self.comps {
            return Err(GpError::BasisMismatch);
        }
        self.info = info;
        self.rebuild()
    }

    /// Λ = diag(1/S) + Φᵀ D⁻¹ Φ of `info` into the lower triangle of `out`.
    pub(crate) fn precision_into(info: &Information, prior: &[f64], mut out: MatMut<'_, f64>) {
        info.gram_into(out.rb_mut());
        for (k, s) in prior.iter().enumerate() {
            out[(k, k)] += 1.0 / s;
        }
    }

    /// Factors Λ in place (lower), or says it could not.
    pub(crate) fn factor(lam: MatMut<'_, f64>, par: Par) -> Result<(), GpError> {
        let m = lam.nrows();
        let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(
            m,
            par,
            Spec::<LltParams, f64>::default(),
        ));
        cholesky_in_place(
            lam,
            LltRegularization::default(),
            par,
            MemStack::new(&mut mem),
            Spec::default(),
        )
        .map(|_| ())
        .map_err(|_| GpError::Spectral {
            why: "the posterior precision is not positive definite to working precision",
        })
    }

    /// The posterior from the statistics, from scratch.
    pub(crate) fn rebuild(&mut self) -> Result<(), GpError> {
        let m = self.basis.len();
        // Λ goes into Σ₀'s storage (then its factor, then Σ): a rebuild holds two m × m,
        // not three.
        let mut lam = self.sigma0.take().unwrap_or_else(|| Square::zeros(m));
        self.low_rank_cols = 0;
        Self::precision_into(&self.info, &self.prior, lam.as_mut());
        Self::factor(lam.as_mut(), self.par)?;
        let mut linv = Square::zeros(m);
        faer::linalg::triangular_inverse::invert_lower_triangular(linv.as_mut(), lam.as_ref(), self.par);
        // Σ = L⁻ᵀ L⁻¹, lower triangle into Λ's storage, then mirrored.
        tri_matmul(
            lam.as_mut(),
            BlockStructure::TriangularLower,
            Accum::Replace,
            linv.as_ref().transpose(),
            BlockStructure::TriangularUpper,
            linv.as_ref(),
            BlockStructure::TriangularLower,
            1.0,
            self.par,
        );
        drop(linv);
        mirror_lower(lam.as_mut());
        self.sigma0 = Some(lam);
        if self.low_rank.ncols() < FOLD_COLUMNS {
            self.low_rank = Mat::zeros(m, FOLD_COLUMNS);
        }
        let rhs = self.info.moments();
        self.weights = self.sigma_times(rhs.transpose()).transpose().to_owned();
        self.reduction = self
            .basis
            .grid_quadratic(self.sigma0.as_ref().expect("just built").as_ref());
        self.rebuilds += 1;
        self.updates = 0;
        Ok(())
    }

    /// Xᵀ Σ for X (m × r), as an r × m matrix: X Σ₀ − (Xᵀ P) Pᵀ (Σ₀ symmetric, both
    /// triangles kept; this row form is the fastest product on it).
    pub(crate) fn sigma_times(&self, xt: MatRef<'_, f64>) -> Mat<f64> {
        let (m, r) = (self.basis.len(), xt.nrows());
        let mut out = Mat::<f64>::zeros(r, m);
        match &self.sigma0 {
            None => {
                for (k, s) in self.prior.iter().enumerate() {
                    for c in 0..r {
                        out[(c, k)] = s * xt[(c, k)];
                    }
                }
            }
            Some(sigma0) => matmul(out.as_mut(), Accum::Replace, xt, sigma0.as_ref(), 1.0, self.par),
        }
        if self.low_rank_cols > 0 {
            let p = self.low_rank.as_ref().subcols(0, self.low_rank_cols);
            let mut xp = Mat::<f64>::zeros(r, self.low_rank_cols);
            matmul(xp.as_mut(), Accum::Replace, xt, p, 1.0, self.par);
            matmul(out.as_mut(), Accum::Add, xp.as_ref(), p.transpose(), -1.0, self.par);
        }
        out
    }

    /// Σ₀ −= P Pᵀ (the lower triangle, then mirrored), P emptied.
    fn fold(&mut self) {
        if self.low_rank_cols == 0 {
            return;
        }
        let m = self.basis.len();
        let prior = &self.prior;
        let sigma0 = self.sigma0.get_or_insert_with(|| {
            let mut s = Square::zeros(m);
            for (k, v) in prior.iter().enumerate() {
                s.as_mut()[(k, k)] = *v;
            }
            s
        });
        let p = self.low_rank.as_ref().subcols(0, self.low_rank_cols);
        tri_matmul(
            sigma0.as_mut(),
            BlockStructure::TriangularLower,
            Accum::Add,
            p,
            BlockStructure::Rectangular,
            p.transpose(),
            BlockStructure::Rectangular,
            -1.0,
            self.par,
        );
        mirror_lower(sigma0.as_mut());
        self.low_rank_cols = 0;
    }

    /// The batch's normalised rows (k × m) and right-hand sides [y_c…, 1] (k × (comps+1)),
    /// each row divided by its noise's standard deviation.
    fn whitened_rows(&self, batch: &[Sample]) -> (Mat<f64>, Mat<f64>) {
        let m = self.basis.len();
        let norm = self.basis.norm();
        let path_min = self.basis.id().path_min_m;
        let mut f = Mat::<f64>::zeros(batch.len(), m);
        let mut row = vec![0.0; m];
        for (i, s) in batch.iter().enumerate() {
            match support(s, path_min) {
                Support::Point(p) => self.basis.point_row(p, &mut row),
                Support::Path(a, b) => self.basis.path_row(a, b, &mut row),
            }
            let w = 1.0 / s.noise_var.sqrt();
            for k in 0..m {
                f[(i, k)] = row[k] * norm[k] * w;
            }
        }
        let y = Mat::from_fn(batch.len(), self.comps + 1, |i, c| {
            let s = &batch[i];
            let v = match c {
                0 => s.u_mps,
                1 => s.v_mps,
                c if c == self.comps => 1.0,
                _ => s.scalar.unwrap_or(0.0),
            };
            v / s.noise_var.sqrt()
        });
        (f, y)
    }

    /// The Woodbury update by a batch.
    fn update(&mut self, batch: &[Sample]) -> Result<(), GpError> {
        let m = self.basis.len();
        let (fw, yw) = self.whitened_rows(batch);
        let k = fw.nrows();
        // Compression: the prior-whitened Gram G = F S Fᵀ (k × k) and its eigen-directions.
        let mut fs = fw.clone();
        for (kk, s) in self.prior.iter().enumerate() {
            let sq = s.sqrt();
            for i in 0..k {
                fs[(i, kk)] *= sq;
            }
        }
        let mut g = Mat::<f64>::zeros(k, k);
        matmul(g.as_mut(), Accum::Replace, fs.as_ref(), fs.transpose(), 1.0, self.par);
        drop(fs);
        let eig = g.self_adjoint_eigen(Side::Lower).map_err(|_| GpError::Spectral {
            why: "the eigen-decomposition of a batch did not converge",
        })?;
        let keep: Vec<usize> = (0..k).filter(|&i| eig.S()[i] > COMPRESS_EPS).collect();
        let r = keep.len();
        self.last_rank = r;
        if r == 0 {
            return Ok(());
        }
        let e = Mat::from_fn(k, r, |i, j| eig.U()[(i, keep[j])]);
        let mut fr = Mat::<f64>::zeros(r, m);
        matmul(fr.as_mut(), Accum::Replace, e.transpose(), fw.as_ref(), 1.0, self.par);
        let mut rhs = Mat::<f64>::zeros(r, self.comps + 1);
        matmul(rhs.as_mut(), Accum::Replace, e.transpose(), yw.as_ref(), 1.0, Par::Seq);
        if self.low_rank_cols + r > self.low_rank.ncols().max(FOLD_COLUMNS) {
            self.fold();
        }
        // Vᵀ = Fr Σ (r × m); C = Fr V + I; residuals Fr w.
        let mut vt = self.sigma_times(fr.as_ref());
        let mut c = Mat::<f64>::identity(r, r);
        matmul(c.as_mut(), Accum::Add, fr.as_ref(), vt.transpose(), 1.0, self.par);
        matmul(
            rhs.as_mut(),
            Accum::Add,
            fr.as_ref(),
            self.weights.as_ref(),
            -1.0,
            self.par,
        );
        let lc = c.llt(Side::Lower).map_err(|_| GpError::Spectral {
            why: "a batch's update is not positive definite to working precision",
        })?;
        let lc = lc.L();
        // Uᵀ = L_C⁻¹ Vᵀ in place; z = L_C⁻¹ (rhs − Fr w).
        solve_lower_triangular_in_place(lc, vt.as_mut(), self.par);
        solve_lower_triangular_in_place(lc, rhs.as_mut(), Par::Seq);
        let ut = vt;
        matmul(
            self.weights.as_mut(),
            Accum::Add,
            ut.transpose(),
            rhs.as_ref(),
            1.0,
            self.par,
        );
        // Σ ← Σ − U Uᵀ, as columns of P (folded above if they would not fit).
        if self.low_rank.ncols() < self.low_rank_cols + r {
            let mut wider = Mat::zeros(m, FOLD_COLUMNS.max(self.low_rank_cols + r));
            wider
                .as_mut()
                .subcols_mut(0, self.low_rank_cols)
                .copy_from(self.low_rank.as_ref().subcols(0, self.low_rank_cols));
            self.low_rank = wider;
        }
        self.low_rank
            .as_mut()
            .subcols_mut(self.low_rank_cols, r)
            .copy_from(ut.transpose());
        self.low_rank_cols += r;
        let drop = self.basis.grid_sum_of_squares(ut.transpose());
        for (x, d) in self.reduction.iter_mut().zip(drop) {
            *x -= d;
        }
        self.updates += 1;
        Ok(())
    }

    /// φ(c)ᵀ Σ φ(x) for every grid cell c of `cells`, x a grid cell.
    pub(crate) fn covariance(&self, x: usize, cells: &[usize]) -> Vec<f64> {
        let g = *self.basis.grid();
        let m = self.basis.len();
        let mut row = vec![0.0; m];
        let (i, j) = g.cell(x);
        self.basis.cell_row(i, j, &mut row);
        let v = self.sigma_times(MatRef::from_row_major_slice(&row, 1, m));
        cells
            .iter()
            .map(|&c| {
                let (i, j) = g.cell(c);
                self.basis.cell_row(i, j, &mut row);
                (0..m).map(|k| row[k] * v[(0, k)]).sum()
            })
            .collect()
    }

    /// Mean per component (for prior mean μ) and variance at every grid cell.
    pub(crate) fn grid_values(&self, mu: [f64; 3]) -> (Vec<Vec<f64>>, Vec<f64>) {
        let m = self.basis.len();
        let ones = self.comps;
        let coefs = Mat::from_fn(m, self.comps, |k, c| {
            self.weights[(k, c)] - mu[c] * self.weights[(k, ones)]
        });
        let mut means = self.basis.to_grid(coefs.as_ref(), Par::Seq);
        for (c, mean) in means.iter_mut().enumerate() {
            for x in mean.iter_mut() {
                *x += mu[c];
            }
        }
        // Rounding can push a fully determined cell a hair below zero.
        let var = self
            .reduction
            .iter()
            .zip(&self.remainder)
            .map(|(r, q)| (r + q).max(0.0))
            .collect();
        (means, var)
    }
}

/// Copies the lower triangle onto the upper, in tiles (a plain transpose strides through
/// memory a column at a time).
fn mirror_lower(mut a: MatMut<'_, f64>) {
    const T: usize = 64;
    let n = a.nrows();
    for jb in (0..n).step_by(T) {
        for ib in (jb..n).step_by(T) {
            for j in jb..(jb + T).min(n) {
                for i in ib.max(j + 1)..(ib + T).min(n) {
                    a[(j, i)] = a[(i, j)];
                }
            }
        }
    }
}
