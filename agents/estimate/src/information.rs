//! [`Information`]: the sufficient statistics of a set of samples in a spectral basis.
//!
//! The spectral posterior depends on the samples only through sums over them: the Gram
//! Φᵀ D⁻¹ Φ, the moments Φᵀ D⁻¹ y and Φᵀ D⁻¹ 1, and a few scalars (Σ d, Σ d y, Σ d y², Σ y,
//! Σ log σn², n). These are kept as exact fixed-point sums ([`crate::fixed`]), so two
//! sets' statistics add to the statistics of their union bit for bit, whatever the order
//! the samples or the sets came in: vehicles fuse models by adding them, and a model
//! built in one batch equals one built in many.
//!
//! Point samples fill the product-to-sum table T(p, q) = Σ d cos(p θx) cos(q θy), from
//! which the Gram is gathered ([`crate::basis::Basis::gram_from_table`]); path samples (a
//! drifter's displacement over a long window, the mean of the field along its path) have
//! rows that are not one point's cosines, so their Gram is kept whole (packed lower
//! triangle, m(m+1)/2 sums). None of it depends on σ² or l: only the basis.

use std::sync::Arc;

use faer::linalg::matmul::triangular::{BlockStructure, matmul as tri_matmul};
use faer::reborrow::ReborrowMut;
use faer::{Accum, Mat, MatMut, Par};
use rayon::prelude::*;

use crate::basis::{Basis, cos_sin_series};
use crate::fixed::{self, Accumulator};
use crate::{GpError, Sample};

/// The largest precision 1/σn² a sample may carry in the statistics ((m/s)⁻²): the exact
/// sums hold terms below 2³¹ (`fixed::MAX_TERM`), with room for |y| up to 2 m/s at this
/// bound. A σn² of 1e-9 (m/s)² is a standard deviation of 3e-5 m/s; no current sensor
/// comes near it.
pub const MAX_PRECISION: f64 = 1e9;

/// What one sample is to the basis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Support {
    Point(driftfleet_ocean::Point),
    Path(driftfleet_ocean::Point, driftfleet_ocean::Point),
}

/// A point at its position, or, for a drifter sample whose path is at least
/// `path_min_m` long, the mean along its path.
pub(crate) fn support(s: &Sample, path_min_m: f64) -> Support {
    match s.path() {
        Some((from, to)) if s.path_length_m() >= path_min_m => Support::Path(from, to),
        _ => Support::Point(s.p),
    }
}

/// The sufficient statistics of a set of samples on one basis (see the module docs).
#[derive(Clone)]
pub struct Information {
    basis: Arc<Basis>,
    comps: usize,
    /// T(p, q), row-major by p: point samples.
    table: Vec<i128>,
    /// Σ d ψ over path samples (point samples' are in the table).
    path_ones: Vec<i128>,
    /// Σ d y_c ψ, component-major.
    moments: Vec<i128>,
    /// Σ d ψ ψᵀ over path samples, packed lower triangle by column; empty until one comes.
    path_gram: Vec<i128>,
    sum_d: i128,
    sum_dy: [i128; 3],
    sum_dy2: [i128; 3],
    sum_y: [i128; 3],
    sum_log_noise: i128,
    samples: u64,
    paths: u64,
}

impl std::fmt::Debug for Information {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Information")
            .field("basis", self.basis.id())
            .field("samples", &self.samples)
            .field("paths", &self.paths)
            .finish_non_exhaustive()
    }
}

impl PartialEq for Information {
    /// Equal statistics on equal bases (bit for bit: the sums are exact).
    fn eq(&self, other: &Self) -> bool {
        self.basis.id() == other.basis.id()
            && self.comps == other.comps
            && self.table == other.table
            && self.path_ones == other.path_ones
            && self.moments == other.moments
            && self.path_gram_or_empty() == other.path_gram_or_empty()
            && self.sum_d == other.sum_d
            && self.sum_dy == other.sum_dy
            && self.sum_dy2 == other.sum_dy2
            && self.sum_y == other.sum_y
            && self.sum_log_noise == other.sum_log_noise
            && self.samples == other.samples
            && self.paths == other.paths
    }
}

/// [`Information`] as plain exact sums, without its basis: what one planner sends another
/// to share a set of samples (docs/fleet.md), and what a saved [`crate::Gp`] keeps of a
/// merge. Read back with [`Information::from_statistics`] on the receiver's own basis.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct Statistics {
    /// The basis's size (m): checked against the receiver's.
    pub functions: u32,
    /// 2 (u, v) or 3 (with the scalar).
    pub components: u8,
    /// T(p, q) over point samples, row-major by p (the basis's product-to-sum table).
    pub table: Vec<i128>,
    /// Σ d ψ over path samples.
    pub path_ones: Vec<i128>,
    /// Σ d y_c ψ, component-major.
    pub moments: Vec<i128>,
    /// Σ d ψ ψᵀ over path samples, packed lower triangle by column; empty without any.
    pub path_gram: Vec<i128>,
    /// Σ d, Σ d y (u, v, scalar), Σ d y², Σ y, Σ log σn².
    pub sums: [i128; 11],
    pub samples: u64,
    pub paths: u64,
}

/// Samples per chunk when a batch's point samples are summed in parallel.
const CHUNK: usize = 256;
/// Path samples whose rows are held at once while their Gram is summed.
const PATH_BLOCK: usize = 512;

impl Information {
    /// No samples yet, on `basis`, for `comps` components (2: u, v; 3 with the scalar).
    pub fn new(basis: Arc<Basis>, comps: usize) -> Self {
        let m = basis.len();
        Self {
            table: vec![0; basis.table_len()],
            path_ones: vec![0; m],
            moments: vec![0; comps * m],
            path_gram: Vec::new(),
            basis,
            comps,
            sum_d: 0,
            sum_dy: [0; 3],
            sum_dy2: [0; 3],
            sum_y: [0; 3],
            sum_log_noise: 0,
            samples: 0,
            paths: 0,
        }
    }

    pub fn basis(&self) -> &Arc<Basis> {
        &self.basis
    }

    pub fn components(&self) -> usize {
        self.comps
    }

    /// Samples summed.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// Of which path observations.
    pub fn paths(&self) -> u64 {
        self.paths
    }

    /// A digest of the statistics (FNV-1a over the exact sums, the path Gram counted as
    /// equality counts it): equal statistics give equal digests, so two vehicles can tell
    /// that their models hold the same samples without sending them.
    pub fn digest(&self) -> u64 {
        const PRIME: u64 = 0x100_0000_01b3;
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |x: i128| {
            for b in x.to_le_bytes() {
                h = (h ^ u64::from(b)).wrapping_mul(PRIME);
            }
        };
        let sums = [
            self.sum_d,
            self.sum_log_noise,
            self.samples as i128,
            self.paths as i128,
            self.comps as i128,
        ];
        let gram = self.path_gram_or_empty().unwrap_or(&[]);
        for &x in self
            .table
            .iter()
            .chain(&self.path_ones)
            .chain(&self.moments)
            .chain(gram)
        {
            eat(x);
        }
        for x in sums
            .into_iter()
            .chain(self.sum_dy)
            .chain(self.sum_dy2)
            .chain(self.sum_y)
        {
            eat(x);
        }
        h
    }

    /// Bytes the statistics hold in memory (16 a sum). What they take on the radio is
    /// less, each sum a varint (`driftfleet_mission::msg::Payload::wire_bytes`).
    pub fn bytes(&self) -> usize {
        16 * (self.table.len() + self.path_ones.len() + self.moments.len() + self.path_gram.len() + 11) + 16
    }

    fn path_gram_or_empty(&self) -> Option<&[i128]> {
        (!self.path_gram.is_empty() && self.path_gram.iter().any(|&x| x != 0)).then_some(&self.path_gram[..])
    }

    /// The values of a sample's components.
    fn values(&self, s: &Sample) -> [f64; 3] {
        [
            s.u_mps,
            s.v_mps,
            if self.comps > 2 { s.scalar.unwrap_or(0.0) } else { 0.0 },
        ]
    }

    /// Checks that every sample's terms fit the exact sums, naming the first that does not.
    pub(crate) fn check(&self, batch: &[Sample]) -> Result<(), GpError> {
        for (n, s) in batch.iter().enumerate() {
            let d = 1.0 / s.noise_var;
            let values = self.values(s);
            let worst = values[..self.comps]
                .iter()
                .map(|y| d * y.abs().max(y * y))
                .fold(d, f64::max);
            if !(d.is_finite() && d <= MAX_PRECISION && worst < fixed::MAX_TERM / 2.0) {
                return Err(GpError::OutOfRange {
                    sample: n,
                    noise_var: s.noise_var,
                });
            }
        }
        Ok(())
    }

    /// Adds a batch of samples (validated: see [`crate::validate_samples`]). On an error
    /// nothing of the batch is kept.
    pub fn add(&mut self, batch: &[Sample]) -> Result<(), GpError> {
        self.check(batch)?;
        self.add_checked(batch);
        Ok(())
    }

    /// [`Information::add`] of a batch [`Information::check`] accepted.
    pub(crate) fn add_checked(&mut self, batch: &[Sample]) {
        let path_min = self.basis.id().path_min_m;
        let (mut points, mut paths) = (Vec::new(), Vec::new());
        for s in batch {
            match support(s, path_min) {
                Support::Point(p) => points.push((p, *s)),
                Support::Path(a, b) => paths.push((a, b, *s)),
            }
        }
        self.add_points(&points);
        self.add_paths(&paths);
        let mut scalars = Accumulator::new(11);
        for s in batch {
            let d = 1.0 / s.noise_var;
            let y = self.values(s);
            let mut terms = [0.0; 11];
            terms[0] = d;
            for c in 0..3 {
                terms[1 + c] = d * y[c];
                terms[4 + c] = d * y[c] * y[c];
                terms[7 + c] = y[c];
            }
            terms[10] = s.noise_var.ln();
            scalars.add_scaled(0, 1.0, &terms);
            scalars.step();
        }
        let t = scalars.finish();
        self.sum_d += t[0];
        for c in 0..3 {
            self.sum_dy[c] += t[1 + c];
            self.sum_dy2[c] += t[4 + c];
            self.sum_y[c] += t[7 + c];
        }
        self.sum_log_noise += t[10];
        self.samples += batch.len() as u64;
        self.paths += paths.len() as u64;
    }

    /// Point samples into the table and the moments, chunks in parallel (integer sums:
    /// the chunking cannot change the result).
    fn add_points(&mut self, points: &[(driftfleet_ocean::Point, Sample)]) {
        if points.is_empty() {
            return;
        }
        let basis = &*self.basis;
        let comps = self.comps;
        let (p_dim, q_dim) = basis.series_dims();
        let rows = basis.table_rows();
        let m = basis.len();
        let partial = |chunk: &[(driftfleet_ocean::Point, Sample)]| {
            let mut table = Accumulator::new(basis.table_len());
            let mut moments = Accumulator::new(comps * m);
            let (mut cx, mut sx) = (vec![0.0; p_dim], vec![0.0; p_dim]);
            let (mut cy, mut sy) = (vec![0.0; q_dim], vec![0.0; q_dim]);
            for (p, s) in chunk {
                let (tx, ty) = basis.theta(*p);
                cos_sin_series(tx, &mut cx, &mut sx);
                cos_sin_series(ty, &mut cy, &mut sy);
                let d = 1.0 / s.noise_var;
                for (&c, &(offset, n)) in cx.iter().zip(rows) {
                    table.add_scaled(offset, d * c, &cy[..n]);
                }
                table.step();
                let y = self.values(s);
                for (c, &yc) in y.iter().enumerate().take(comps) {
                    for (a, start, len) in basis.runs() {
                        moments.add_scaled(c * m + start, d * yc * cx[a], &cy[..len]);
                    }
                }
                moments.step();
            }
            (table.finish(), moments.finish())
        };
        let (table, moments) = points
            .par_chunks(CHUNK)
            .map(partial)
            .reduce_with(|mut a, b| {
                fixed::add_into(&mut a.0, &b.0);
                fixed::add_into(&mut a.1, &b.1);
                a
            })
            .expect("at least one chunk");
        fixed::add_into(&mut self.table, &table);
        fixed::add_into(&mut self.moments, &moments);
    }

    /// Path samples: their rows, into the moments and the ones (exact sums, sample by
    /// sample) and the packed Gram. Summing the Gram exactly would cost m(m+1)/2 terms a
    /// sample (70 % of an update in which every drifter sample is a path, the assimilation
    /// benchmark measured), so each batch's Gram is one f64 product over its rows in a
    /// canonical order (sorted by their bits), added to the exact total: the same bits for
    /// the same batches in any order; batched otherwise, the Gram differs by rounding
    /// (1e-16 of an entry, ≤ 1e-12 in the posterior).
    fn add_paths(&mut self, paths: &[(driftfleet_ocean::Point, driftfleet_ocean::Point, Sample)]) {
        if paths.is_empty() {
            return;
        }
        let m = self.basis.len();
        if self.path_gram.is_empty() {
            self.path_gram = vec![0; m * (m + 1) / 2];
        }
        let key = |(a, b, s): &&(driftfleet_ocean::Point, driftfleet_ocean::Point, Sample)| {
            [a.x_m, a.y_m, b.x_m, b.y_m, s.u_mps, s.v_mps, s.noise_var].map(f64::to_bits)
        };
        let mut sorted: Vec<&(driftfleet_ocean::Point, driftfleet_ocean::Point, Sample)> = paths.iter().collect();
        sorted.sort_by_key(key);
        // Blocks of at most PATH_BLOCK rows whose Σ d keeps every Gram entry (|ψ| ≤ 1)
        // inside the exact sums' range.
        let mut blocks: Vec<&[&(driftfleet_ocean::Point, driftfleet_ocean::Point, Sample)]> = Vec::new();
        let (mut start, mut sum_d) = (0, 0.0);
        for (i, (_, _, s)) in sorted.iter().enumerate() {
            let d = 1.0 / s.noise_var;
            if i > start && (i - start == PATH_BLOCK || sum_d + d >= fixed::MAX_TERM / 2.0) {
                blocks.push(&sorted[start..i]);
                (start, sum_d) = (i, 0.0);
            }
            sum_d += d;
        }
        blocks.push(&sorted[start..]);
        for block in blocks {
            let rows: Vec<(Vec<f64>, f64, [f64; 3])> = block
                .par_iter()
                .map(|(a, b, s)| {
                    let mut r = vec![0.0; m];
                    self.basis.path_row(*a, *b, &mut r);
                    (r, 1.0 / s.noise_var, self.values(s))
                })
                .collect();
            let mut small = Accumulator::new((self.comps + 1) * m);
            for (r, d, y) in &rows {
                small.add_scaled(0, *d, r);
                for (c, &yc) in y.iter().enumerate().take(self.comps) {
                    small.add_scaled((c + 1) * m, d * yc, r);
                }
                small.step();
            }
            let small = small.finish();
            fixed::add_into(&mut self.path_ones, &small[..m]);
            fixed::add_into(&mut self.moments, &small[m..]);
            // Σ d ψ ψᵀ = Ψᵀ (D Ψ), the lower triangle, then into the packed exact total.
            let k = rows.len();
            let psi = Mat::from_fn(k, m, |i, c| rows[i].0[c]);
            let dpsi = Mat::from_fn(k, m, |i, c| rows[i].1 * rows[i].0[c]);
            let mut gram = Mat::<f64>::zeros(m, m);
            tri_matmul(
                gram.as_mut(),
                BlockStructure::TriangularLower,
                Accum::Replace,
                psi.transpose(),
                BlockStructure::Rectangular,
                dpsi.as_ref(),
                BlockStructure::Rectangular,
                1.0,
                Par::rayon(0),
            );
            // Column by column (the packed layout), in parallel over columns.
            let mut cols: Vec<&mut [i128]> = Vec::with_capacity(m);
            let mut rest = &mut self.path_gram[..];
            for k2 in 0..m {
                let (head, tail) = rest.split_at_mut(m - k2);
                cols.push(head);
                rest = tail;
            }
            cols.into_par_iter().enumerate().for_each(|(k2, col)| {
                for (k1, x) in (k2..m).zip(col.iter_mut()) {
                    *x += fixed::from_f64(gram[(k1, k2)]);
                }
            });
        }
    }

    /// Adds another set's statistics (the union of the two sets of samples). Both must be
    /// on the same basis with the same components. Sums that would overflow (statistics
    /// from outside that no real samples make) are refused and nothing is added.
    pub fn merge(&mut self, other: &Information) -> Result<(), GpError> {
        if self.basis.id() != other.basis.id() || self.comps != other.comps {
            return Err(GpError::BasisMismatch);
        }
        let overflow = GpError::Spectral {
            why: "merged statistics overflow the exact sums",
        };
        let mut sum = self.clone();
        let mut ok = fixed::checked_add_into(&mut sum.table, &other.table)
            && fixed::checked_add_into(&mut sum.path_ones, &other.path_ones)
            && fixed::checked_add_into(&mut sum.moments, &other.moments);
        if !other.path_gram.is_empty() {
            if sum.path_gram.is_empty() {
                sum.path_gram = vec![0; other.path_gram.len()];
            }
            ok = ok && fixed::checked_add_into(&mut sum.path_gram, &other.path_gram);
        }
        let mut scalars = sum.scalar_sums();
        ok = ok && fixed::checked_add_into(&mut scalars, &other.scalar_sums());
        if !ok {
            return Err(overflow);
        }
        sum.set_scalar_sums(scalars);
        sum.samples = sum.samples.checked_add(other.samples).ok_or(overflow.clone())?;
        sum.paths = sum.paths.checked_add(other.paths).ok_or(overflow)?;
        *self = sum;
        Ok(())
    }

    /// Σ d, Σ d y_c, Σ d y_c², Σ y_c, Σ log σn², in [`Statistics::sums`]' order.
    fn scalar_sums(&self) -> [i128; 11] {
        let mut out = [0; 11];
        out[0] = self.sum_d;
        out[1..4].copy_from_slice(&self.sum_dy);
        out[4..7].copy_from_slice(&self.sum_dy2);
        out[7..10].copy_from_slice(&self.sum_y);
        out[10] = self.sum_log_noise;
        out
    }

    fn set_scalar_sums(&mut self, s: [i128; 11]) {
        self.sum_d = s[0];
        self.sum_dy.copy_from_slice(&s[1..4]);
        self.sum_dy2.copy_from_slice(&s[4..7]);
        self.sum_y.copy_from_slice(&s[7..10]);
        self.sum_log_noise = s[10];
    }

    /// How many sums the statistics of `batch` alone would hold: the table, the moments and
    /// the scalars, and with any path observation among them the packed path Gram too
    /// (m(m+1)/2, by far the largest part). Each takes at least a byte on any wire.
    pub fn sums_for(&self, batch: &[Sample]) -> usize {
        let m = self.basis.len();
        let path_min = self.basis.id().path_min_m;
        let paths = batch.iter().any(|s| matches!(support(s, path_min), Support::Path(..)));
        self.table.len() + m + self.comps * m + 11 + if paths { m * (m + 1) / 2 } else { 0 }
    }

    /// These statistics as plain sums, to send or save ([`Statistics`]).
    pub fn statistics(&self) -> Statistics {
        Statistics {
            functions: self.basis.len() as u32,
            components: self.comps as u8,
            table: self.table.clone(),
            path_ones: self.path_ones.clone(),
            moments: self.moments.clone(),
            // A path Gram of zeros is no path Gram (equality counts it so too).
            path_gram: self.path_gram_or_empty().map(<[i128]>::to_vec).unwrap_or_default(),
            sums: self.scalar_sums(),
            samples: self.samples,
            paths: self.paths,
        }
    }

    /// Sums made on a basis of `basis`'s size, put on `basis` (the receiver's own: the
    /// statistics do not say which basis they were made on, only its size, so both ends
    /// must build it from the same settings, as the planners of one run do).
    pub fn from_statistics(basis: Arc<Basis>, s: &Statistics) -> Result<Self, GpError> {
        let m = basis.len();
        let comps = usize::from(s.components);
        let sizes_match = s.functions as usize == m
            && (2..=3).contains(&comps)
            && s.table.len() == basis.table_len()
            && s.path_ones.len() == m
            && s.moments.len() == comps * m
            && (s.path_gram.is_empty() || s.path_gram.len() == m * (m + 1) / 2)
            && s.paths <= s.samples;
        if !sizes_match {
            return Err(GpError::BasisMismatch);
        }
        let mut info = Information::new(basis, comps);
        info.table.clone_from(&s.table);
        info.path_ones.clone_from(&s.path_ones);
        info.moments.clone_from(&s.moments);
        info.path_gram.clone_from(&s.path_gram);
        info.set_scalar_sums(s.sums);
        info.samples = s.samples;
        info.paths = s.paths;
        Ok(info)
    }

    /// Φᵀ D⁻¹ Φ into the lower triangle of `out` (m × m).
    pub(crate) fn gram_into(&self, mut out: MatMut<'_, f64>) {
        let table: Vec<f64> = self.table.iter().map(|&v| fixed::to_f64(v)).collect();
        self.basis.gram_from_table(&table, out.rb_mut());
        if !self.path_gram.is_empty() {
            let m = self.basis.len();
            let norm = self.basis.norm();
            let offset = |k: usize| k * m - k * k.saturating_sub(1) / 2;
            out.par_col_chunks_mut(1).enumerate().for_each(|(k2, mut col)| {
                let o = offset(k2);
                for k1 in k2..m {
                    col[(k1, 0)] += fixed::to_f64(self.path_gram[o + k1 - k2]) * norm[k1] * norm[k2];
                }
            });
        }
    }

    /// The right-hand sides: Φᵀ D⁻¹ y per component and Φᵀ D⁻¹ 1 (m × (comps + 1)).
    pub(crate) fn moments(&self) -> Mat<f64> {
        let m = self.basis.len();
        let norm = self.basis.norm();
        let rows = self.basis.table_rows();
        let mut out = Mat::zeros(m, self.comps + 1);
        for c in 0..self.comps {
            for k in 0..m {
                out[(k, c)] = fixed::to_f64(self.moments[c * m + k]) * norm[k];
            }
        }
        for (a, start, len) in self.basis.runs() {
            for b in 0..len {
                let k = start + b;
                let ones = self.table[rows[a].0 + b] + self.path_ones[k];
                out[(k, self.comps)] = fixed::to_f64(ones) * norm[k];
            }
        }
        out
    }

    /// The plain mean of each component over the samples (0 without samples).
    pub(crate) fn sample_mean(&self) -> [f64; 3] {
        if self.samples == 0 {
            return [0.0; 3];
        }
        self.sum_y.map(|s| fixed::to_f64(s) / self.samples as f64)
    }

    /// (Σ d, Σ d y_c, Σ d y_c², Σ log σn²), for the likelihood.
    pub(crate) fn scalars(&self) -> (f64, [f64; 3], [f64; 3], f64) {
        (
            fixed::to_f64(self.sum_d),
            self.sum_dy.map(fixed::to_f64),
            self.sum_dy2.map(fixed::to_f64),
            fixed::to_f64(self.sum_log_noise),
        )
    }
}
