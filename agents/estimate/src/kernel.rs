//! The squared-exponential kernel K(a, a') = σ² exp(−|a − a'|² / (2 l²)).

/// Squared-exponential (RBF) covariance with variance σ² and length scale l (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SquaredExponential {
    pub variance: f64,
    pub length_scale_m: f64,
}

impl SquaredExponential {
    /// The default kernel variance ((m/s)²): see [`crate::GpConfig::new`].
    pub const DEFAULT_VARIANCE: f64 = 0.025;

    /// The default kernel on a grid of `cell_size_m` cells: σ² = 0.025 (m/s)², l = 4 cells
    /// (the paper's length scale; its σ² = 1 was in normalised units).
    pub fn new(cell_size_m: f64) -> Self {
        Self {
            variance: Self::DEFAULT_VARIANCE,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_the_formula_worked_by_hand() {
        let k = SquaredExponential {
            variance: 0.5,
            length_scale_m: 20.0,
        };
        // σ² exp(−d²/(2l²)) at d = 0, l, 2l: 0.5, 0.5·e^(−1/2), 0.5·e^(−2).
        for (d, want) in [
            (0.0, 0.5),
            (20.0, 0.303_265_329_856_316_7),
            (40.0, 0.067_667_641_618_306_35),
        ] {
            let got = k.of_distance2(d * d);
            assert!((got - want).abs() < 1e-15, "K({d}) = {got}, by hand {want}");
        }
        // Separable: σ² f(dx) f(dy) = K(dx² + dy²).
        for (dx, dy) in [(3.0, 4.0), (-12.5, 7.0), (0.0, 31.0)] {
            let a = k.variance * k.axis_factor(dx) * k.axis_factor(dy);
            let b = k.of_distance2(dx * dx + dy * dy);
            assert!((a - b).abs() < 1e-15, "({dx}, {dy}): {a} vs {b}");
        }
        assert_eq!(SquaredExponential::new(5.0).length_scale_m, 20.0);
    }
}
