//! The covariance kernels, by their value and by their spectral density: the
//! squared-exponential (the paper's) and Matérn ν = 3/2 and 5/2, all stationary and
//! isotropic with variance σ² and length scale l.
//!
//! * SE: K(r) = σ² exp(−r²/(2l²)); in 2-D, S(ω) = σ² 2π l² exp(−ω² l²/2).
//! * Matérn ν: K(r) = σ² (1 + √3 r/l) e^{−√3 r/l} (3/2), σ² (1 + √5 r/l + 5r²/(3l²))
//!   e^{−√5 r/l} (5/2); in 2-D, S(ω) = σ² 4πν κ^ν (κ + ω²)^{−(ν+1)}, κ = 2ν/l².
//!
//! Each density integrates to σ² over the plane (∫ S d²ω / (2π)² = K(0)), tested below.

/// Which kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Family {
    SquaredExponential,
    Matern32,
    Matern52,
}

impl Family {
    pub const ALL: [Family; 3] = [Family::SquaredExponential, Family::Matern32, Family::Matern52];

    /// The names used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Family::SquaredExponential => "se",
            Family::Matern32 => "matern32",
            Family::Matern52 => "matern52",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == s)
    }
}

/// A stationary isotropic covariance with variance σ² ((m/s)²) and length scale l (m).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Kernel {
    pub family: Family,
    pub variance: f64,
    pub length_scale_m: f64,
}

impl Kernel {
    /// The default kernel variance ((m/s)²): see [`crate::GpConfig::new`].
    pub const DEFAULT_VARIANCE: f64 = 0.025;

    /// The squared-exponential kernel.
    pub fn se(variance: f64, length_scale_m: f64) -> Self {
        Self {
            family: Family::SquaredExponential,
            variance,
            length_scale_m,
        }
    }

    /// The default kernel on a grid of `cell_size_m` cells: SE, σ² = 0.025 (m/s)², l = 4
    /// cells (the paper's length scale; its σ² = 1 was in normalised units).
    pub fn new(cell_size_m: f64) -> Self {
        Self::se(Self::DEFAULT_VARIANCE, 4.0 * cell_size_m)
    }

    /// K at squared distance `d2` (m²).
    #[inline]
    pub fn of_distance2(&self, d2: f64) -> f64 {
        let l = self.length_scale_m;
        match self.family {
            Family::SquaredExponential => self.variance * (-0.5 * d2 / (l * l)).exp(),
            Family::Matern32 => {
                let s = 3f64.sqrt() * d2.sqrt() / l;
                self.variance * (1.0 + s) * (-s).exp()
            }
            Family::Matern52 => {
                let s = 5f64.sqrt() * d2.sqrt() / l;
                self.variance * (1.0 + s + s * s / 3.0) * (-s).exp()
            }
        }
    }

    /// The separable factor along one axis of the SE kernel, K = σ² f(dx) f(dy); None for
    /// the Matérn kernels, which are not separable.
    #[inline]
    pub fn axis_factor(&self, d: f64) -> Option<f64> {
        (self.family == Family::SquaredExponential)
            .then(|| (-0.5 * d * d / (self.length_scale_m * self.length_scale_m)).exp())
    }

    /// The 2-D spectral density S at |ω|² = `omega2` (rad²/m²), in (m/s)² m².
    pub fn spectral_density(&self, omega2: f64) -> f64 {
        let l = self.length_scale_m;
        let pi = std::f64::consts::PI;
        match self.family {
            Family::SquaredExponential => self.variance * 2.0 * pi * l * l * (-0.5 * omega2 * l * l).exp(),
            Family::Matern32 | Family::Matern52 => {
                let nu = if self.family == Family::Matern32 { 1.5 } else { 2.5 };
                let kappa = 2.0 * nu / (l * l);
                self.variance * 4.0 * pi * nu * kappa.powf(nu) * (kappa + omega2).powf(-(nu + 1.0))
            }
        }
    }

    /// The fraction of σ² that frequencies above Ω (rad/m) carry: what a basis cut at Ω
    /// leaves out of the prior, in closed form.
    pub fn tail_fraction(&self, omega: f64) -> f64 {
        let l = self.length_scale_m;
        match self.family {
            Family::SquaredExponential => (-0.5 * omega * omega * l * l).exp(),
            Family::Matern32 | Family::Matern52 => {
                let nu = if self.family == Family::Matern32 { 1.5 } else { 2.5 };
                let kappa = 2.0 * nu / (l * l);
                (kappa / (kappa + omega * omega)).powf(nu)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_the_formulas_worked_by_hand() {
        let k = Kernel::se(0.5, 20.0);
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
            let a = k.variance * k.axis_factor(dx).unwrap() * k.axis_factor(dy).unwrap();
            let b = k.of_distance2(dx * dx + dy * dy);
            assert!((a - b).abs() < 1e-15, "({dx}, {dy}): {a} vs {b}");
        }
        assert_eq!(Kernel::new(5.0).length_scale_m, 20.0);
        // Matérn at r = l: (1 + √3) e^(−√3) and (1 + √5 + 5/3) e^(−√5).
        let m32 = Kernel {
            family: Family::Matern32,
            ..k
        };
        let m52 = Kernel {
            family: Family::Matern52,
            ..k
        };
        assert!((m32.of_distance2(400.0) - 0.5 * 0.483_357_724_596_507_7).abs() < 1e-15);
        assert!((m52.of_distance2(400.0) - 0.5 * 0.523_994_108_831_820_3).abs() < 1e-15);
        assert_eq!(m32.of_distance2(0.0), 0.5);
        assert!(m32.axis_factor(1.0).is_none());
    }

    #[test]
    fn each_spectral_density_integrates_to_the_variance_and_its_tail_is_what_is_left() {
        // ∫ S(ω) d²ω / (2π)² = (1/2π) ∫₀^∞ S(ω) ω dω, by the trapezoidal rule on a fine grid.
        for family in Family::ALL {
            let k = Kernel {
                family,
                variance: 0.025,
                length_scale_m: 20.0,
            };
            let integral = |from: f64, to: f64| {
                let n = 400_000;
                let h = (to - from) / n as f64;
                (0..=n)
                    .map(|i| {
                        let w = from + i as f64 * h;
                        let weight = if i == 0 || i == n { 0.5 } else { 1.0 };
                        weight * k.spectral_density(w * w) * w
                    })
                    .sum::<f64>()
                    * h
                    / (2.0 * std::f64::consts::PI)
            };
            // Matérn 3/2's tail falls as ω⁻⁴: integrate far out.
            let total = integral(0.0, 200.0);
            assert!((total / 0.025 - 1.0).abs() < 2e-3, "{family:?}: {total}");
            let omega = 5.0 / 20.0;
            let tail = integral(omega, 200.0) / 0.025;
            let want = k.tail_fraction(omega) - k.tail_fraction(200.0);
            assert!(
                (tail - want).abs() < 1e-4 * want.max(1e-6) + 1e-7,
                "{family:?}: {tail} vs {want}"
            );
        }
    }
}
