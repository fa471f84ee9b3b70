//! Steady 2-D flow fields on a grid: u and v at cell centres, a water mask, and bilinear
//! interpolation between cell centres (0 outside the domain, as OpenDrift falls back to).

use crate::{Grid, OceanError, Point};

/// What interpolation sees at land (masked) cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum LandFill {
    /// Land cells carry zero velocity: the coast slows the flow next to it.
    #[default]
    Zero,
    /// OpenDrift's fill: a land cell takes the maximum of its valid 3 × 3 neighbours
    /// (per component), repeated up to 10 times outward from the coast; cells still
    /// unfilled after that are 0. Land stays land for stranding.
    OpenDrift,
}

/// Where a point is, as far as a trajectory cares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointStatus {
    Outside,
    Land,
    Water,
}

/// Per-component statistics of a field over its water cells: (u, v) pairs, variances in
/// (m/s)².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComponentStats {
    pub mean_mps: [f64; 2],
    pub var_about_zero: [f64; 2],
    pub var_about_mean: [f64; 2],
}

/// A steady flow field: u (grid-x) and v (grid-y) components in m/s at cell centres.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlowField {
    grid: Grid,
    u_mps: Vec<f64>,
    v_mps: Vec<f64>,
    water: Vec<bool>,
    land_fill: LandFill,
    /// Per interval between four cell centres (row-major, (cols − 1) × (rows − 1)): the
    /// bilinear form's coefficients of (u, v) as interpolation sees them (land filled),
    /// `[c0u, c0v, c1u, c1v, c2u, c2v, c3u, c3v]` with value = c0 + c1·tx + (c2 + c3·tx)·ty:
    /// one 64-byte line per evaluation instead of four corner loads and weights.
    quads: Vec<[f64; 8]>,
    /// Per interval: whether all four of its corner cells are water.
    quad_water: Vec<bool>,
    // Interpolation constants, precomputed because `velocity` is the hot loop of every
    // trajectory.
    inv_cell: f64,
    any_land: bool,
    x0_m: f64,
    y0_m: f64,
    max_fx: f64,
    max_fy: f64,
}

impl FlowField {
    /// A field from row-major u, v (m/s) and a water mask. Values at land cells are ignored
    /// (stored as 0); values at water cells must be finite.
    pub fn new(grid: Grid, u_mps: Vec<f64>, v_mps: Vec<f64>, water: Vec<bool>) -> Result<Self, OceanError> {
        for (name, got) in [("u_mps", u_mps.len()), ("v_mps", v_mps.len()), ("water", water.len())] {
            if got != grid.len() {
                return Err(OceanError::ArrayLength {
                    name,
                    got,
                    expected: grid.len(),
                    cols: grid.cols,
                    rows: grid.rows,
                });
            }
        }
        let mut u_mps = u_mps;
        let mut v_mps = v_mps;
        for k in 0..grid.len() {
            if water[k] {
                for (name, value) in [("u_mps", u_mps[k]), ("v_mps", v_mps[k])] {
                    if !value.is_finite() {
                        let (i, j) = grid.cell(k);
                        return Err(OceanError::NonFinite { name, i, j, value });
                    }
                }
            } else {
                u_mps[k] = 0.0;
                v_mps[k] = 0.0;
            }
        }
        let half = 0.5 * grid.cell_size_m;
        let mut field = Self {
            grid,
            u_mps,
            v_mps,
            water,
            land_fill: LandFill::Zero,
            quads: Vec::new(),
            quad_water: Vec::new(),
            inv_cell: 1.0 / grid.cell_size_m,
            any_land: false,
            x0_m: grid.origin.x_m + half,
            y0_m: grid.origin.y_m + half,
            max_fx: (grid.cols - 1) as f64,
            max_fy: (grid.rows - 1) as f64,
        };
        field.rebuild_nodes();
        Ok(field)
    }

    /// An all-water field.
    pub fn all_water(grid: Grid, u_mps: Vec<f64>, v_mps: Vec<f64>) -> Result<Self, OceanError> {
        let n = grid.len();
        Self::new(grid, u_mps, v_mps, vec![true; n])
    }

    /// The same field with another treatment of land in interpolation.
    pub fn with_land_fill(mut self, land_fill: LandFill) -> Self {
        self.land_fill = land_fill;
        self.rebuild_nodes();
        self
    }

    /// The same field with extra land cells (`land[k]` true marks cell k as land).
    pub fn with_land(mut self, land: &[bool]) -> Result<Self, OceanError> {
        if land.len() != self.grid.len() {
            return Err(OceanError::ArrayLength {
                name: "land",
                got: land.len(),
                expected: self.grid.len(),
                cols: self.grid.cols,
                rows: self.grid.rows,
            });
        }
        for (k, &is_land) in land.iter().enumerate() {
            if is_land {
                self.water[k] = false;
                self.u_mps[k] = 0.0;
                self.v_mps[k] = 0.0;
            }
        }
        self.rebuild_nodes();
        Ok(self)
    }

    fn rebuild_nodes(&mut self) {
        self.any_land = self.water.iter().any(|w| !w);
        let mut u = self.u_mps.clone();
        let mut v = self.v_mps.clone();
        if self.land_fill == LandFill::OpenDrift {
            opendrift_fill(&self.grid, &self.water, &mut u, &mut v);
        }
        let g = self.grid;
        self.quads = Vec::with_capacity((g.cols - 1) * (g.rows - 1));
        self.quad_water = Vec::with_capacity((g.cols - 1) * (g.rows - 1));
        for j in 0..g.rows - 1 {
            for i in 0..g.cols - 1 {
                let (k00, k10, k01, k11) = (
                    g.index(i, j),
                    g.index(i + 1, j),
                    g.index(i, j + 1),
                    g.index(i + 1, j + 1),
                );
                let coeffs = |f: &[f64]| {
                    let (a, b, c, d) = (f[k00], f[k10], f[k01], f[k11]);
                    [a, b - a, c - a, d - b - c + a]
                };
                let (cu, cv) = (coeffs(&u), coeffs(&v));
                let w = &self.water;
                self.quad_water.push(w[k00] && w[k10] && w[k01] && w[k11]);
                self.quads
                    .push([cu[0], cv[0], cu[1], cv[1], cu[2], cv[2], cu[3], cv[3]]);
            }
        }
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    pub fn land_fill(&self) -> LandFill {
        self.land_fill
    }

    /// u at cell centres (row-major, m/s, 0 on land).
    pub fn u_mps(&self) -> &[f64] {
        &self.u_mps
    }

    /// v at cell centres (row-major, m/s, 0 on land).
    pub fn v_mps(&self) -> &[f64] {
        &self.v_mps
    }

    /// Water cells' values as they are, land cells' as NaN: how a file or an array of
    /// a gridded quantity (this field's, or an estimate's) says a cell has no value.
    pub fn nan_on_land(values: &[f64], water: &[bool]) -> Vec<f64> {
        values
            .iter()
            .zip(water)
            .map(|(&x, &w)| if w { x } else { f64::NAN })
            .collect()
    }

    pub fn water(&self) -> &[bool] {
        &self.water
    }

    #[inline]
    pub fn is_water(&self, i: usize, j: usize) -> bool {
        self.water[self.grid.index(i, j)]
    }

    /// Whether `p` is in a land cell (outside the grid's cells counts as not land).
    #[inline]
    pub fn is_land_at(&self, p: Point) -> bool {
        match self.grid.cell_of(p) {
            Some((i, j)) => !self.water[self.grid.index(i, j)],
            None => false,
        }
    }

    /// Fraction of cells that are water.
    pub fn water_fraction(&self) -> f64 {
        self.water.iter().filter(|&&w| w).count() as f64 / self.grid.len() as f64
    }

    /// Minimum and maximum speed over water cells (m/s); (0, 0) when there is no water.
    pub fn speed_range_mps(&self) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = 0.0f64;
        for k in 0..self.grid.len() {
            if self.water[k] {
                let s = self.u_mps[k].hypot(self.v_mps[k]);
                lo = lo.min(s);
                hi = hi.max(s);
            }
        }
        if lo.is_infinite() { (0.0, 0.0) } else { (lo, hi) }
    }

    /// Mean and variance of u and v over water cells, about zero and about their mean: what
    /// a GP prior's mean and variance should be matched to.
    pub fn component_stats(&self) -> ComponentStats {
        let water: Vec<usize> = (0..self.grid.len()).filter(|&k| self.water[k]).collect();
        let n = water.len().max(1) as f64;
        let stats = |a: &[f64]| {
            let mean = water.iter().map(|&k| a[k]).sum::<f64>() / n;
            let about_zero = water.iter().map(|&k| a[k] * a[k]).sum::<f64>() / n;
            let about_mean = water.iter().map(|&k| (a[k] - mean).powi(2)).sum::<f64>() / n;
            (mean, about_zero, about_mean)
        };
        let (u, v) = (stats(&self.u_mps), stats(&self.v_mps));
        ComponentStats {
            mean_mps: [u.0, v.0],
            var_about_zero: [u.1, v.1],
            var_about_mean: [u.2, v.2],
        }
    }

    /// Where `p` is, for ending trajectories: outside the domain (the hull of the cell
    /// centres), in a land cell, or in water. The trajectory hot path calls this every
    /// step, so it reuses interpolation's constants instead of `Grid::cell_of`'s division.
    #[inline]
    pub fn status(&self, p: Point) -> PointStatus {
        let fx = (p.x_m - self.x0_m) * self.inv_cell;
        let fy = (p.y_m - self.y0_m) * self.inv_cell;
        if !((fx >= 0.0) & (fx <= self.max_fx) & (fy >= 0.0) & (fy <= self.max_fy)) {
            return PointStatus::Outside;
        }
        if self.any_land {
            // Cell (i, j) spans fx ∈ [i − ½, i + ½) relative to the centres' hull.
            let i = ((fx + 0.5) as usize).min(self.grid.cols - 1);
            let j = ((fy + 0.5) as usize).min(self.grid.rows - 1);
            if !self.water[j * self.grid.cols + i] {
                return PointStatus::Land;
            }
        }
        PointStatus::Water
    }

    /// Bilinear velocity (u, v) in m/s at `p`; 0 outside the hull of the cell centres.
    #[inline]
    pub fn velocity(&self, p: Point) -> [f64; 2] {
        let fx = (p.x_m - self.x0_m) * self.inv_cell;
        let fy = (p.y_m - self.y0_m) * self.inv_cell;
        if !((fx >= 0.0) & (fx <= self.max_fx) & (fy >= 0.0) & (fy <= self.max_fy)) {
            return [0.0, 0.0];
        }
        self.bilinear(fx, fy).0
    }

    /// [`FlowField::velocity`] and [`FlowField::status`] at `p` from one lookup: a point in
    /// an interval whose four corner cells are all water is in water, since its cell is one
    /// of those corners. The batch advection path judges each new point this way with the
    /// lookup the next step's first stage needs anyway. Identical results to the two calls.
    #[inline(always)]
    pub(crate) fn velocity_and_status(&self, p: Point) -> ([f64; 2], PointStatus) {
        let fx = (p.x_m - self.x0_m) * self.inv_cell;
        let fy = (p.y_m - self.y0_m) * self.inv_cell;
        if !((fx >= 0.0) & (fx <= self.max_fx) & (fy >= 0.0) & (fy <= self.max_fy)) {
            return ([0.0, 0.0], PointStatus::Outside);
        }
        let (vel, k) = self.bilinear(fx, fy);
        // SAFETY: k < quads.len() = quad_water.len() (see `bilinear`).
        if !self.any_land || unsafe { *self.quad_water.get_unchecked(k) } {
            (vel, PointStatus::Water)
        } else {
            (vel, self.status(p))
        }
    }

    /// The bilinear form at grid coordinates (fx, fy) inside the hull, and its interval.
    #[inline(always)]
    fn bilinear(&self, fx: f64, fy: f64) -> ([f64; 2], usize) {
        let cols = self.grid.cols;
        // SAFETY: both callers have checked fx ∈ [0, cols − 1] and fy ∈ [0, rows − 1] (NaN
        // excluded), so the truncations are in range of usize.
        let (i, j) = unsafe { (fx.to_int_unchecked::<usize>(), fy.to_int_unchecked::<usize>()) };
        // The far edge belongs to the last interval, with weight 1 on its upper corners.
        let i = i.min(cols - 2);
        let j = j.min(self.grid.rows - 2);
        let tx = fx - i as f64;
        let ty = fy - j as f64;
        let k = j * (cols - 1) + i;
        debug_assert!(k < self.quads.len());
        // SAFETY: i ≤ cols − 2 and j ≤ rows − 2, so k < (cols − 1)(rows − 1) = quads.len().
        // This is the innermost operation of every trajectory; the bounds check costs ~10 %.
        let q = unsafe { self.quads.get_unchecked(k) };
        // c0 + c1·tx + (c2 + c3·tx)·ty: the bilinear form, u and v side by side.
        let a = [q[0] + q[2] * tx, q[1] + q[3] * tx];
        let b = [q[4] + q[6] * tx, q[5] + q[7] * tx];
        ([a[0] + b[0] * ty, a[1] + b[1] * ty], k)
    }
}

/// OpenDrift's land fill (per component): a masked cell takes the maximum of the valid
/// values among its 3 × 3 neighbours; up to 10 passes, each filling from the previous.
fn opendrift_fill(grid: &Grid, water: &[bool], u: &mut [f64], v: &mut [f64]) {
    let mut valid = water.to_vec();
    for _ in 0..10 {
        let mut next_valid = valid.clone();
        let mut changed = false;
        let (u0, v0) = (u.to_vec(), v.to_vec());
        for j in 0..grid.rows {
            for i in 0..grid.cols {
                let k = grid.index(i, j);
                if valid[k] {
                    continue;
                }
                let mut best: Option<(f64, f64)> = None;
                for (ni, nj) in grid.neighbours8(i, j) {
                    let nk = grid.index(ni, nj);
                    if valid[nk] {
                        best = Some(match best {
                            None => (u0[nk], v0[nk]),
                            Some((bu, bv)) => (bu.max(u0[nk]), bv.max(v0[nk])),
                        });
                    }
                }
                if let Some((bu, bv)) = best {
                    u[k] = bu;
                    v[k] = bv;
                    next_valid[k] = true;
                    changed = true;
                }
            }
        }
        valid = next_valid;
        if !changed {
            break;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> FlowField {
        let g = Grid::new(4, 3, 5.0, Point::default()).unwrap();
        let u = (0..12).map(|k| (k % 4) as f64).collect();
        let v = (0..12).map(|k| (k / 4) as f64 * 0.5).collect();
        FlowField::all_water(g, u, v).unwrap()
    }

    #[test]
    fn bilinear_is_exact_on_linear_fields_and_zero_outside() {
        let f = ramp();
        // x = 2.5 + 5·fx, u = fx; y = 2.5 + 5·fy, v = 0.5·fy.
        let [u, v] = f.velocity(Point::new(2.5 + 5.0 * 1.3, 2.5 + 5.0 * 0.7));
        assert!((u - 1.3).abs() < 1e-12 && (v - 0.35).abs() < 1e-12);
        // Far corner of the hull is inside.
        let [u, v] = f.velocity(Point::new(17.5, 12.5));
        assert!((u - 3.0).abs() < 1e-12 && (v - 1.0).abs() < 1e-12);
        assert_eq!(f.velocity(Point::new(17.6, 12.5)), [0.0, 0.0]);
        assert_eq!(f.velocity(Point::new(1.0, 5.0)), [0.0, 0.0]);
    }

    #[test]
    fn land_is_zero_by_default_and_filled_like_opendrift_on_request() {
        let mut land = vec![false; 12];
        land[5] = true; // cell (1, 1)
        let f = ramp().with_land(&land).unwrap();
        assert_eq!(f.velocity(Point::new(7.5, 7.5)), [0.0, 0.0]);
        let f = f.with_land_fill(LandFill::OpenDrift);
        // Max of the 3×3 neighbours: u from column 2, v from row 2.
        assert_eq!(f.velocity(Point::new(7.5, 7.5)), [2.0, 1.0]);
        assert!(f.is_land_at(Point::new(7.5, 7.5)));
        assert!(!f.is_water(1, 1));
    }

    #[test]
    fn fill_spreads_at_most_ten_cells_from_the_coast() {
        let g = Grid::new(14, 2, 1.0, Point::default()).unwrap();
        let mut water = vec![false; 28];
        water[0] = true;
        water[14] = true;
        let f = FlowField::new(g, vec![1.0; 28], vec![-1.0; 28], water)
            .unwrap()
            .with_land_fill(LandFill::OpenDrift);
        assert_eq!(f.velocity(Point::new(10.5, 0.5)), [1.0, -1.0]);
        assert_eq!(f.velocity(Point::new(11.5, 0.5)), [0.0, 0.0]);
    }

    #[test]
    fn non_finite_water_values_name_the_cell() {
        let g = Grid::new(2, 2, 1.0, Point::default()).unwrap();
        let e = FlowField::all_water(g, vec![0.0, 0.0, f64::NAN, 0.0], vec![0.0; 4]).unwrap_err();
        assert!(e.to_string().contains("(i=0, j=1)"), "{e}");
        let e = FlowField::all_water(g, vec![0.0; 3], vec![0.0; 4]).unwrap_err();
        assert!(e.to_string().contains("3 values, expected 4"), "{e}");
    }
}
