//! The squared-exponential kernel K(a, a') = σ² exp(−|a − a'|² / (2 l²)).

/// Squared-exponential (RBF) covariance with variance σ² and length scale l (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquaredExponential {
    pub variance: f64,
    pub length_scale_m: f64,
}

impl SquaredExponential {
    /// The paper's kernel on a grid of `cell_size_m` cells: σ² = 1, l = 4 cells.
    pub fn paper(cell_size_m: f64) -> Self {
        Self {
            variance: 1.0,
            length_scale_m: 4.0 * cell_size_m,
        }
    }

    #[inline]
    pub fn of_distance2(&self, d2: f64) -> f64 {
        self.variance * (-0.5 * d2 / (self.length_scale_m * self.length_scale_m)).exp()
    }

    /// The separable factor along one axis: K = σ² · f(dx) · f(dy).
    #[inline]
    pub fn axis_factor(&self, d: f64) -> f64 {
        (-0.5 * d * d / (self.length_scale_m * self.length_scale_m)).exp()
    }
}
