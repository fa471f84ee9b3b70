//! The reduced-rank basis of the spectral GP (Solin & Särkkä, "Hilbert space methods for
//! reduced-rank Gaussian process regression", Statistics and Computing 2020): the Neumann
//! eigenfunctions of the Laplacian on the grid's rectangle padded by `pad` on every side,
//!
//! φ_ab(x, y) = c_a c_b cos(a θx) cos(b θy),  θx = π (x − x₀)/Lx,  θy = π (y − y₀)/Ly,
//!
//! c₀ = 1/√L, c_{a>0} = √(2/L), with the frequencies ω = (πa/Lx, πb/Ly) kept where
//! |ω| ≤ Ω (a quarter disk). The basis knows nothing of a kernel: a kernel only weights it
//! (prior variance S(ω) per function), so statistics built on a basis stay valid when σ²
//! or l change.
//!
//! Products of cosines are cosines of sums and differences, which is what makes the basis
//! cheap on a grid: Φᵀ D⁻¹ Φ over point samples is a gather from one table of
//! Σ d cos(p θx) cos(q θy), p ≤ 2A, q ≤ 2B, and diag(Φ M Φᵀ) over the whole grid is a
//! cosine series whose coefficients are M's entries binned into the same table
//! ([`Basis::grid_quadratic`]).

use driftfleet_ocean::{Grid, Point};
use faer::linalg::matmul::matmul;
use faer::reborrow::ReborrowMut;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

/// How fine the basis is and how far it reaches past the grid, in length scales.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Resolution {
    /// Ω l: the highest frequency kept, times the length scale.
    pub omega_l: f64,
    /// The padding on every side of the grid, in length scales.
    pub pad_l: f64,
}

impl Resolution {
    /// Ω l = 4.8, padding 2.25 l: the smallest Ω l within the fast criterion of the exact
    /// posterior on every test set at the project's defaults (worst max |Δmean| 3.7e-3 m/s
    /// of 5e-3; 4.7 misses it: `docs/assimilation.md`).
    pub const DEFAULT: Resolution = Resolution {
        omega_l: 4.8,
        pad_l: 2.25,
    };
}

/// What identifies a basis: statistics made on equal bases add.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BasisId {
    pub grid: Grid,
    /// The length scales the basis was made for (m): its frequencies from the shortest,
    /// its padding from the longest; and its resolution.
    pub shortest_m: f64,
    pub longest_m: f64,
    pub resolution: Resolution,
    /// Drifter samples whose path is at least this long (m) are path observations.
    pub path_min_m: f64,
}

/// The basis on one grid.
#[derive(Debug, Clone)]
pub struct Basis {
    id: BasisId,
    /// The padded rectangle: lower-left corner and sides (m).
    x0_m: f64,
    y0_m: f64,
    lx_m: f64,
    ly_m: f64,
    /// Highest index per axis (A, B).
    a_max: usize,
    b_max: usize,
    /// Per a in 0..=A: how many b the quarter disk keeps (b in 0..len) and where they start.
    len: Vec<usize>,
    start: Vec<usize>,
    /// Per function, in order (a, then b): (a, b), c_a c_b and |ω|².
    ab: Vec<(usize, usize)>,
    norm: Vec<f64>,
    omega2: Vec<f64>,
    /// cos(p θx) at each grid column, p in 0..=2A (cols × (2A+1)); cos(q θy) per grid row.
    grid_x: Mat<f64>,
    grid_y: Mat<f64>,
    /// The product-to-sum table's rows: per p in 0..=2A, where its entries start and how
    /// many q it needs (the sums and differences of two kept frequencies, inside the disk
    /// of radius 2Ω: about π/4 of the rectangle).
    table_rows: Vec<(usize, usize)>,
}

/// Sinc, sin z / z, with its limit at 0.
#[inline]
fn sinc(z: f64) -> f64 {
    if z.abs() < 1e-4 { 1.0 - z * z / 6.0 } else { z.sin() / z }
}

/// cos(k θ) and sin(k θ) for k in 0..n, by rotation from a direct cos/sin every 32 terms
/// (error ≈ 32 ε, and the same bits for the same θ wherever it is called).
pub(crate) fn cos_sin_series(theta: f64, cos: &mut [f64], sin: &mut [f64]) {
    let (s1, c1) = theta.sin_cos();
    let n = cos.len();
    let mut k = 0;
    while k < n {
        let (s, c) = (k as f64 * theta).sin_cos();
        cos[k] = c;
        sin[k] = s;
        let end = (k + 32).min(n);
        for i in k + 1..end {
            cos[i] = cos[i - 1] * c1 - sin[i - 1] * s1;
            sin[i] = sin[i - 1] * c1 + cos[i - 1] * s1;
        }
        k = end;
    }
}

impl Basis {
    /// The basis for kernels of length scale `length_scale_m` on `grid`.
    pub fn new(grid: Grid, length_scale_m: f64, resolution: Resolution, path_min_m: f64) -> Self {
        Self::spanning(grid, length_scale_m, length_scale_m, resolution, path_min_m)
    }

    /// A basis good for every length scale from `shortest_m` to `longest_m` (a fit of l
    /// moves within it, and the statistics stay the same): Ω from the shortest, the
    /// padding from the longest.
    pub fn spanning(grid: Grid, shortest_m: f64, longest_m: f64, resolution: Resolution, path_min_m: f64) -> Self {
        let pad = resolution.pad_l * longest_m;
        let omega = resolution.omega_l / shortest_m;
        let (lx, ly) = (grid.width_m() + 2.0 * pad, grid.height_m() + 2.0 * pad);
        let pi = std::f64::consts::PI;
        let a_max = (omega * lx / pi).floor() as usize;
        let b_max = (omega * ly / pi).floor() as usize;
        let (mut len, mut start, mut ab, mut norm, mut omega2) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let c = |k: usize, side: f64| {
            if k == 0 {
                (1.0 / side).sqrt()
            } else {
                (2.0 / side).sqrt()
            }
        };
        for a in 0..=a_max {
            start.push(ab.len());
            let wa = pi * a as f64 / lx;
            let mut n = 0;
            for b in 0..=b_max {
                let wb = pi * b as f64 / ly;
                if wa * wa + wb * wb <= omega * omega {
                    ab.push((a, b));
                    norm.push(c(a, lx) * c(b, ly));
                    omega2.push(wa * wa + wb * wb);
                    n += 1;
                }
            }
            len.push(n);
        }
        start.push(ab.len());
        // Per p = a₁ ± a₂, the largest b₁ + b₂ of a pair: the q the table row needs.
        let mut need = vec![0usize; 2 * a_max + 1];
        for a1 in 0..=a_max {
            for a2 in 0..=a_max {
                if len[a1] > 0 && len[a2] > 0 {
                    let q = len[a1] + len[a2] - 1;
                    for p in [a1 + a2, a1.abs_diff(a2)] {
                        need[p] = need[p].max(q);
                    }
                }
            }
        }
        let mut table_rows = Vec::with_capacity(need.len());
        let mut offset = 0;
        for q in need {
            table_rows.push((offset, q));
            offset += q;
        }
        let (x0, y0) = (grid.origin.x_m - pad, grid.origin.y_m - pad);
        let grid_x = Mat::from_fn(grid.cols, 2 * a_max + 1, |i, p| {
            (p as f64 * pi * (grid.cell_centre(i, 0).x_m - x0) / lx).cos()
        });
        let grid_y = Mat::from_fn(grid.rows, 2 * b_max + 1, |j, q| {
            (q as f64 * pi * (grid.cell_centre(0, j).y_m - y0) / ly).cos()
        });
        Self {
            id: BasisId {
                grid,
                shortest_m,
                longest_m,
                resolution,
                path_min_m,
            },
            x0_m: x0,
            y0_m: y0,
            lx_m: lx,
            ly_m: ly,
            a_max,
            b_max,
            len,
            start,
            ab,
            norm,
            omega2,
            grid_x,
            grid_y,
            table_rows,
        }
    }

    pub fn id(&self) -> &BasisId {
        &self.id
    }

    /// Basis functions (m).
    pub fn len(&self) -> usize {
        self.ab.len()
    }

    pub fn is_empty(&self) -> bool {
        self.ab.is_empty()
    }

    pub(crate) fn grid(&self) -> &Grid {
        &self.id.grid
    }

    /// |ω|² per function.
    pub(crate) fn omega2(&self) -> &[f64] {
        &self.omega2
    }

    /// c_a c_b per function.
    pub(crate) fn norm(&self) -> &[f64] {
        &self.norm
    }

    /// The full cosine series' sides, 2A + 1 and 2B + 1 (frequencies up to twice the basis's).
    pub(crate) fn series_dims(&self) -> (usize, usize) {
        (2 * self.a_max + 1, 2 * self.b_max + 1)
    }

    /// The product-to-sum table's rows (offset, length), p in 0..=2A.
    pub(crate) fn table_rows(&self) -> &[(usize, usize)] {
        &self.table_rows
    }

    /// Entries in the table.
    pub(crate) fn table_len(&self) -> usize {
        self.table_rows.last().map_or(0, |(o, n)| o + n)
    }

    /// Per a: the number of b kept and the index of the first.
    pub(crate) fn runs(&self) -> impl Iterator<Item = (usize, usize, usize)> + '_ {
        (0..=self.a_max).map(|a| (a, self.start[a], self.len[a]))
    }

    /// θx, θy of a point.
    #[inline]
    pub(crate) fn theta(&self, p: Point) -> (f64, f64) {
        let pi = std::f64::consts::PI;
        (
            pi * (p.x_m - self.x0_m) / self.lx_m,
            pi * (p.y_m - self.y0_m) / self.ly_m,
        )
    }

    /// The unnormalised row ψ (φ / (c_a c_b)) of a point observation.
    pub(crate) fn point_row(&self, p: Point, out: &mut [f64]) {
        let (tx, ty) = self.theta(p);
        let (mut cx, mut sx) = (vec![0.0; self.a_max + 1], vec![0.0; self.a_max + 1]);
        let (mut cy, mut sy) = (vec![0.0; self.b_max + 1], vec![0.0; self.b_max + 1]);
        cos_sin_series(tx, &mut cx, &mut sx);
        cos_sin_series(ty, &mut cy, &mut sy);
        for (a, s, n) in self.runs() {
            for b in 0..n {
                out[s + b] = cx[a] * cy[b];
            }
        }
    }

    /// The normalised row φ of grid cell (i, j), from the grid's cosine tables.
    pub(crate) fn cell_row(&self, i: usize, j: usize, out: &mut [f64]) {
        for (a, s, n) in self.runs() {
            let cx = self.grid_x[(i, a)];
            for b in 0..n {
                out[s + b] = self.norm[s + b] * cx * self.grid_y[(j, b)];
            }
        }
    }

    /// The unnormalised row of the mean of the field along the straight path `from` → `to`
    /// (travelled at constant speed): per function, ½[cos(aθx − bθy) sinc((aΔθx − bΔθy)/2) +
    /// cos(aθx + bθy) sinc((aΔθx + bΔθy)/2)] at the midpoint, the average of cos(aθx)cos(bθy)
    /// in closed form.
    pub(crate) fn path_row(&self, from: Point, to: Point, out: &mut [f64]) {
        let mid = Point::new(0.5 * (from.x_m + to.x_m), 0.5 * (from.y_m + to.y_m));
        let (tx, ty) = self.theta(mid);
        let (ax, ay) = self.theta(from);
        let (bx, by) = self.theta(to);
        let (dx, dy) = (bx - ax, by - ay);
        let (mut cx, mut sx) = (vec![0.0; self.a_max + 1], vec![0.0; self.a_max + 1]);
        let (mut cy, mut sy) = (vec![0.0; self.b_max + 1], vec![0.0; self.b_max + 1]);
        cos_sin_series(tx, &mut cx, &mut sx);
        cos_sin_series(ty, &mut cy, &mut sy);
        for (a, s, n) in self.runs() {
            for b in 0..n {
                let (ca, sa, cb, sb) = (cx[a], sx[a], cy[b], sy[b]);
                let minus = (ca * cb + sa * sb) * sinc(0.5 * (a as f64 * dx - b as f64 * dy));
                let plus = (ca * cb - sa * sb) * sinc(0.5 * (a as f64 * dx + b as f64 * dy));
                out[s + b] = 0.5 * (minus + plus);
            }
        }
    }

    /// The values Σ_k coef_k φ_k at every grid cell of each column c of `coefs` (m × r), as
    /// one (cols·r) × rows matrix: column c's value at cell (i, j) is at (i + cols·c, j).
    /// Two products: over a with the grid's x cosines, then over b with its y cosines.
    fn grid_values(&self, coefs: MatRef<'_, f64>, par: Par) -> Mat<f64> {
        let g = self.grid();
        let (na, nb, r) = (self.a_max + 1, self.b_max + 1, coefs.ncols());
        // W: (A+1) × (B+1)·r, column b·r + c holding column c's coefficients at (·, b).
        let mut w = Mat::<f64>::zeros(na, nb * r);
        for (k, &(a, b)) in self.ab.iter().enumerate() {
            for c in 0..r {
                w[(a, b * r + c)] = coefs[(k, c)] * self.norm[k];
            }
        }
        // X = gx W (cols × (B+1)·r) in a slice of stride cols, which read with stride cols·r
        // is the (cols·r) × (B+1) matrix of rows (i, c).
        let mut x = vec![0.0; g.cols * nb * r];
        matmul(
            faer::MatMut::from_column_major_slice_mut(&mut x, g.cols, nb * r),
            Accum::Replace,
            self.grid_x.as_ref().subcols(0, na),
            w.as_ref(),
            1.0,
            par,
        );
        let rows_ic = MatRef::from_column_major_slice_with_stride(&x, g.cols * r, nb, g.cols * r);
        let mut out = Mat::<f64>::zeros(g.cols * r, g.rows);
        matmul(
            out.as_mut(),
            Accum::Replace,
            rows_ic,
            self.grid_y.as_ref().subcols(0, nb).transpose(),
            1.0,
            par,
        );
        out
    }

    /// Σ_k coef_k φ_k at every grid cell (row-major), for each column of `coefs`.
    pub(crate) fn to_grid(&self, coefs: MatRef<'_, f64>, par: Par) -> Vec<Vec<f64>> {
        let g = *self.grid();
        let v = self.grid_values(coefs, par);
        (0..coefs.ncols())
            .map(|c| {
                let mut out = vec![0.0; g.len()];
                for j in 0..g.rows {
                    for i in 0..g.cols {
                        out[j * g.cols + i] = v[(i + g.cols * c, j)];
                    }
                }
                out
            })
            .collect()
    }

    /// Σ_c (Σ_k coefs[k, c] φ_k)² at every grid cell: diag(Φ C Cᵀ Φᵀ), what a rank-r
    /// update Σ − C Cᵀ takes from the variance. Columns in fixed chunks, in parallel, the
    /// chunks' sums added in order (the same bits on any thread count).
    pub(crate) fn grid_sum_of_squares(&self, coefs: MatRef<'_, f64>) -> Vec<f64> {
        const CHUNK: usize = 8;
        let g = *self.grid();
        let r = coefs.ncols();
        let parts: Vec<Vec<f64>> = (0..r.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let (c0, c1) = (c * CHUNK, ((c + 1) * CHUNK).min(r));
                let v = self.grid_values(coefs.subcols(c0, c1 - c0), Par::Seq);
                let mut out = vec![0.0; g.len()];
                for j in 0..g.rows {
                    let col = v.col(j);
                    let row = &mut out[j * g.cols..(j + 1) * g.cols];
                    for k in 0..c1 - c0 {
                        for (i, o) in row.iter_mut().enumerate() {
                            let x = col[i + g.cols * k];
                            *o += x * x;
                        }
                    }
                }
                out
            })
            .collect();
        let mut out = vec![0.0; g.len()];
        for part in parts {
            for (o, x) in out.iter_mut().zip(part) {
                *o += x;
            }
        }
        out
    }

    /// Σ_k coef_k φ_k at every grid cell.
    #[cfg(test)]
    pub(crate) fn vector_to_grid(&self, coefs: &[f64]) -> Vec<f64> {
        let m = Mat::from_fn(coefs.len(), 1, |k, _| coefs[k]);
        self.to_grid(m.as_ref(), Par::Seq).remove(0)
    }

    /// diag(Φ M Φᵀ) at every grid cell for a symmetric M (m × m, read from its lower
    /// triangle): M's entries binned by the product-to-sum rule into H(p, q), then
    /// Σ H(p, q) cos(p θx) cos(q θy) over the grid. O(m²) for the binning, against
    /// O(cells·m²) directly.
    pub(crate) fn grid_quadratic(&self, m: MatRef<'_, f64>) -> Vec<f64> {
        let (p_dim, q_dim) = self.series_dims();
        let n = self.len();
        // Fixed chunks of columns, summed in order: the same bits on any thread count.
        const CHUNKS: usize = 16;
        let per = n.div_ceil(CHUNKS).max(1);
        let parts: Vec<Vec<f64>> = (0..n.div_ceil(per))
            .into_par_iter()
            .map(|chunk| {
                let mut h = vec![0.0; p_dim * q_dim];
                for k2 in chunk * per..((chunk + 1) * per).min(n) {
                    let (a2, b2) = self.ab[k2];
                    let col = m.col(k2);
                    for a1 in a2..=self.a_max {
                        let (pm, pp) = (a1 - a2, a1 + a2);
                        let b_from = if a1 == a2 { b2 } else { 0 };
                        let s = self.start[a1];
                        for b1 in b_from..self.len[a1] {
                            let k1 = s + b1;
                            let twice = if k1 == k2 { 1.0 } else { 2.0 };
                            let v = 0.25 * twice * col[k1] * self.norm[k1] * self.norm[k2];
                            let (qm, qp) = (b1.abs_diff(b2), b1 + b2);
                            h[pm * q_dim + qm] += v;
                            h[pm * q_dim + qp] += v;
                            h[pp * q_dim + qm] += v;
                            h[pp * q_dim + qp] += v;
                        }
                    }
                }
                h
            })
            .collect();
        let mut h = vec![0.0; p_dim * q_dim];
        for part in parts {
            for (x, y) in h.iter_mut().zip(part) {
                *x += y;
            }
        }
        self.eval_series(&h)
    }

    /// diag(Φ diag(d) Φᵀ) at every grid cell.
    pub(crate) fn grid_diagonal(&self, d: &[f64]) -> Vec<f64> {
        let (p_dim, q_dim) = self.series_dims();
        let mut h = vec![0.0; p_dim * q_dim];
        for (k, &(a, b)) in self.ab.iter().enumerate() {
            let v = 0.25 * d[k] * self.norm[k] * self.norm[k];
            for p in [0, 2 * a] {
                for q in [0, 2 * b] {
                    h[p * q_dim + q] += v;
                }
            }
        }
        self.eval_series(&h)
    }

    /// Σ_{p,q} H(p, q) cos(p θx) cos(q θy) at every grid cell (H row-major by p).
    fn eval_series(&self, h: &[f64]) -> Vec<f64> {
        let g = self.grid();
        let (p_dim, q_dim) = self.series_dims();
        let hm = Mat::from_fn(p_dim, q_dim, |p, q| h[p * q_dim + q]);
        let mut t = Mat::<f64>::zeros(g.cols, q_dim);
        matmul(
            t.as_mut(),
            Accum::Replace,
            self.grid_x.as_ref(),
            hm.as_ref(),
            1.0,
            Par::Seq,
        );
        let mut v = Mat::<f64>::zeros(g.cols, g.rows);
        matmul(
            v.as_mut(),
            Accum::Replace,
            t.as_ref(),
            self.grid_y.transpose(),
            1.0,
            Par::Seq,
        );
        let mut out = vec![0.0; g.len()];
        for j in 0..g.rows {
            for i in 0..g.cols {
                out[j * g.cols + i] = v[(i, j)];
            }
        }
        out
    }

    /// The Gram Φᵀ D⁻¹ Φ of point samples from their product-to-sum table T(p, q) =
    /// Σ d cos(p θx) cos(q θy) (rows by p, as [`Basis::table_rows`]), into the lower
    /// triangle of `out`:
    /// c₁c₂/4 · [T(|a₁−a₂|, |b₁−b₂|) + T(|a₁−a₂|, b₁+b₂) + T(a₁+a₂, |b₁−b₂|) + T(a₁+a₂, b₁+b₂)].
    pub(crate) fn gram_from_table(&self, table: &[f64], out: faer::MatMut<'_, f64>) {
        // The columns of one a₂ share, for each a₁, the row sum t = T(|a₁−a₂|, ·) + T(a₁+a₂, ·):
        // the entry is c₁c₂/4 · (t(|b₁−b₂|) + t(b₁+b₂)). Groups of columns in parallel.
        let rows = &self.table_rows;
        let mut groups = Vec::with_capacity(self.a_max + 1);
        let mut rest = out;
        for a2 in 0..=self.a_max {
            let (head, tail) = rest.split_at_col_mut(self.len[a2]);
            groups.push((a2, head));
            rest = tail;
        }
        groups.into_par_iter().for_each(|(a2, mut cols)| {
            let mut t = vec![0.0; 2 * self.b_max + 2];
            for a1 in a2..=self.a_max {
                let (pm, pp) = (a1 - a2, a1 + a2);
                let (om, nm) = rows[pm];
                let (op, np) = rows[pp];
                let need = self.len[a1] + self.len[a2] - 1;
                for (q, x) in t.iter_mut().enumerate().take(need) {
                    let m = if q < nm { table[om + q] } else { 0.0 };
                    let p = if q < np { table[op + q] } else { 0.0 };
                    *x = m + p;
                }
                let s1 = self.start[a1];
                for b2 in 0..self.len[a2] {
                    let k2 = self.start[a2] + b2;
                    let c2 = 0.25 * self.norm[k2];
                    let b_from = if a1 == a2 { b2 } else { 0 };
                    let mut col = cols.rb_mut().col_mut(b2);
                    for b1 in b_from..self.len[a1] {
                        let k1 = s1 + b1;
                        col[k1] = c2 * self.norm[k1] * (t[b1.abs_diff(b2)] + t[b1 + b2]);
                    }
                }
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> Basis {
        let g = Grid::new(24, 16, 5.0, Point::new(100.0, -40.0)).unwrap();
        Basis::new(g, 20.0, Resolution::DEFAULT, 5.0)
    }

    /// φ_k at p, written out from the formula.
    fn phi(b: &Basis, k: usize, p: Point) -> f64 {
        let (a, bb) = b.ab[k];
        let pi = std::f64::consts::PI;
        let (tx, ty) = (pi * (p.x_m - b.x0_m) / b.lx_m, pi * (p.y_m - b.y0_m) / b.ly_m);
        b.norm[k] * (a as f64 * tx).cos() * (bb as f64 * ty).cos()
    }

    #[test]
    fn the_basis_is_the_quarter_disk_of_orthonormal_cosines() {
        let b = small();
        let omega = Resolution::DEFAULT.omega_l / 20.0;
        assert_eq!(b.lx_m, 24.0 * 5.0 + 90.0);
        for &w2 in b.omega2() {
            assert!(w2 <= omega * omega + 1e-12);
        }
        // Every frequency inside the disk is there.
        let pi = std::f64::consts::PI;
        let inside = (0..=60)
            .flat_map(|a| (0..=60).map(move |bb| (a, bb)))
            .filter(|&(a, bb)| (pi * a as f64 / b.lx_m).powi(2) + (pi * bb as f64 / b.ly_m).powi(2) <= omega * omega)
            .count();
        assert_eq!(b.len(), inside);
        // Orthonormal on the padded rectangle: ∫ φ_j φ_k = δ_jk (midpoint rule, exact for
        // these cosines on a fine enough grid).
        let n = 400;
        let (hx, hy) = (b.lx_m / n as f64, b.ly_m / n as f64);
        for (j, k) in [(0, 0), (0, 3), (5, 5), (7, 19), (b.len() - 1, b.len() - 1)] {
            let mut s = 0.0;
            for u in 0..n {
                for v in 0..n {
                    let p = Point::new(b.x0_m + (u as f64 + 0.5) * hx, b.y0_m + (v as f64 + 0.5) * hy);
                    s += phi(&b, j, p) * phi(&b, k, p) * hx * hy;
                }
            }
            let want = if j == k { 1.0 } else { 0.0 };
            assert!((s - want).abs() < 1e-9, "∫φ{j}φ{k} = {s}");
        }
    }

    #[test]
    fn rows_tables_and_grid_transforms_agree_with_direct_sums() {
        let b = small();
        let m = b.len();
        let p = Point::new(131.7, -12.3);
        let mut row = vec![0.0; m];
        b.point_row(p, &mut row);
        for (k, x) in row.iter().enumerate() {
            assert!((x * b.norm[k] - phi(&b, k, p)).abs() < 1e-13, "k = {k}");
        }
        // A path row is the mean of point rows along the path.
        let (from, to) = (Point::new(110.0, -30.0), Point::new(190.0, 25.0));
        b.path_row(from, to, &mut row);
        let steps = 20_000;
        let mut mean = vec![0.0; m];
        let mut tmp = vec![0.0; m];
        for s in 0..steps {
            let f = (s as f64 + 0.5) / steps as f64;
            b.point_row(
                Point::new(from.x_m + f * (to.x_m - from.x_m), from.y_m + f * (to.y_m - from.y_m)),
                &mut tmp,
            );
            for (acc, x) in mean.iter_mut().zip(&tmp) {
                *acc += x / steps as f64;
            }
        }
        let err = (0..m).map(|k| (row[k] - mean[k]).abs()).fold(0.0, f64::max);
        assert!(err < 1e-8, "path row against the mean of point rows: {err}");
        // The grid transform and the quadratic forms against direct sums over φ.
        let g = *b.grid();
        let coefs: Vec<f64> = (0..m).map(|k| ((k as f64) * 0.37).sin()).collect();
        let grid = b.vector_to_grid(&coefs);
        let sym = Mat::from_fn(m, m, |i, j| {
            (((i * j) % 7) as f64 - 3.0) * 1e-3 + if i == j { 1.0 } else { 0.0 }
        });
        let quad = b.grid_quadratic(sym.as_ref());
        let diag: Vec<f64> = (0..m).map(|k| 1.0 + k as f64 * 0.01).collect();
        let dq = b.grid_diagonal(&diag);
        for cell in [0, 7, g.len() / 2 + 3, g.len() - 1] {
            let (i, j) = g.cell(cell);
            let c = g.cell_centre(i, j);
            let f: Vec<f64> = (0..m).map(|k| phi(&b, k, c)).collect();
            let direct: f64 = (0..m).map(|k| coefs[k] * f[k]).sum();
            assert!((grid[cell] - direct).abs() < 1e-12, "to_grid at {cell}");
            let direct_q: f64 = (0..m)
                .flat_map(|i| (0..m).map(move |j| (i, j)))
                .map(|(i, j)| f[i] * sym[(i, j)] * f[j])
                .sum();
            assert!(
                (quad[cell] - direct_q).abs() < 1e-12 * direct_q.abs().max(1.0),
                "quadratic at {cell}"
            );
            let direct_d: f64 = (0..m).map(|k| diag[k] * f[k] * f[k]).sum();
            assert!((dq[cell] - direct_d).abs() < 1e-12, "diagonal at {cell}");
        }
        // The Gram from the product-to-sum table against ψᵀ d ψ summed directly.
        let pts = [
            (Point::new(105.0, -38.0), 3.0),
            (Point::new(200.0, 30.0), 0.5),
            (Point::new(150.0, 0.0), 7.0),
        ];
        let mut table = vec![0.0; b.table_len()];
        let mut rows = Vec::new();
        for &(p, d) in &pts {
            let (tx, ty) = b.theta(p);
            for (pi, &(offset, n)) in b.table_rows().iter().enumerate() {
                for qi in 0..n {
                    table[offset + qi] += d * (pi as f64 * tx).cos() * (qi as f64 * ty).cos();
                }
            }
            let mut r = vec![0.0; m];
            b.point_row(p, &mut r);
            rows.push((r, d));
        }
        let mut gram = Mat::<f64>::zeros(m, m);
        b.gram_from_table(&table, gram.as_mut());
        for (k1, k2) in [(0, 0), (9, 3), (m - 1, 0), (m - 1, m - 2), (m / 2, m / 3)] {
            let direct: f64 = rows
                .iter()
                .map(|(r, d)| d * r[k1] * r[k2] * b.norm[k1] * b.norm[k2])
                .sum();
            assert!(
                (gram[(k1, k2)] - direct).abs() < 1e-14,
                "gram ({k1}, {k2}): {} vs {direct}",
                gram[(k1, k2)]
            );
        }
    }
}
