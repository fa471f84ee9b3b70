//! Optional maximum-likelihood fits (off by default): Nelder–Mead on the log parameters,
//! maximising the log marginal likelihood of u and v (independent components with a
//! shared kernel) under a zero or sample-mean prior.
//!
//! * [`fit_hyperparameters`]: σ², l and one σn² for every sample, by dense Cholesky on at
//!   most a few thousand samples.
//! * [`SpectralLikelihood`]: σ² and l of any kernel family with every sample's own noise,
//!   from the spectral statistics of all the samples (one m × m factorisation an
//!   evaluation, whatever their number).

use driftfleet_ocean::Point;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, Par, Side};

use crate::spectral::Spectral;
use crate::square::Square;
use crate::{Information, Kernel, PriorMean, Sample};

/// What the fit found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitResult {
    pub kernel: Kernel,
    pub noise_var: f64,
    /// Log marginal likelihood at the optimum (both components).
    pub log_likelihood: f64,
    pub evaluations: usize,
    /// Samples used (an evenly spaced subset when there were more than asked for).
    pub samples_used: usize,
}

/// −log p(y | θ) for θ = (σ², l, σn²) of the SE kernel; +∞ where K + σn² I is not
/// positive definite.
pub fn negative_log_likelihood(
    samples: &[Sample],
    prior_mean: PriorMean,
    variance: f64,
    length_m: f64,
    noise_var: f64,
) -> f64 {
    dense_nll(samples, prior_mean, &Kernel::se(variance, length_m), |_| noise_var)
}

/// −log p(u, v) under `kernel` with each sample's own noise variance, by dense Cholesky.
pub fn negative_log_likelihood_own_noise(samples: &[Sample], prior_mean: PriorMean, kernel: &Kernel) -> f64 {
    dense_nll(samples, prior_mean, kernel, |r| samples[r].noise_var)
}

fn dense_nll(samples: &[Sample], prior_mean: PriorMean, kern: &Kernel, noise: impl Fn(usize) -> f64) -> f64 {
    let n = samples.len();
    let d2 = |a: Point, b: Point| (a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2);
    let a = Mat::from_fn(n, n, |r, c| {
        kern.of_distance2(d2(samples[r].p, samples[c].p)) + if r == c { noise(r) } else { 0.0 }
    });
    let Ok(llt) = a.llt(Side::Lower) else {
        return f64::INFINITY;
    };
    let l = llt.L();
    let mean = |f: fn(&Sample) -> f64| match prior_mean {
        PriorMean::Zero => 0.0,
        PriorMean::SampleMean => samples.iter().map(f).sum::<f64>() / n as f64,
    };
    let (mu, mv) = (mean(|s| s.u_mps), mean(|s| s.v_mps));
    let mut y = Mat::from_fn(n, 2, |r, c| {
        if c == 0 {
            samples[r].u_mps - mu
        } else {
            samples[r].v_mps - mv
        }
    });
    solve_lower_triangular_in_place(l, y.as_mut(), Par::rayon(0));
    let quad: f64 = (0..n).map(|r| y[(r, 0)].powi(2) + y[(r, 1)].powi(2)).sum();
    let log_det: f64 = (0..n).map(|r| 2.0 * l[(r, r)].ln()).sum();
    0.5 * quad + log_det + n as f64 * (2.0 * std::f64::consts::PI).ln()
}

/// σ² and l of `initial`'s family with each sample's own noise, by the dense likelihood on
/// at most `max_samples` samples (evenly spaced): the exact counterpart of
/// [`SpectralLikelihood::fit`], for kernels whose spectrum a basis cannot hold.
pub fn fit_kernel(samples: &[Sample], prior_mean: PriorMean, initial: Kernel, max_samples: usize) -> KernelFit {
    let step = samples.len().div_ceil(max_samples.max(1)).max(1);
    let used: Vec<Sample> = samples.iter().step_by(step).copied().collect();
    let kernel_of = |x: &[f64; 2]| Kernel {
        variance: x[0].exp(),
        length_scale_m: x[1].exp(),
        ..initial
    };
    let f = |x: &[f64; 2]| negative_log_likelihood_own_noise(&used, prior_mean, &kernel_of(x));
    let x0 = [initial.variance.ln(), initial.length_scale_m.ln()];
    let (x, fx, evaluations) = nelder_mead(f, x0, 0.3, 1e-7, 150);
    KernelFit {
        kernel: kernel_of(&x),
        log_likelihood: -fx,
        evaluations,
        at_bound: false,
    }
}

/// Fits (σ², l, σn²) from `initial`, on at most `max_samples` samples (evenly spaced).
pub fn fit_hyperparameters(
    samples: &[Sample],
    prior_mean: PriorMean,
    initial: (Kernel, f64),
    max_samples: usize,
) -> FitResult {
    let step = samples.len().div_ceil(max_samples.max(1)).max(1);
    let used: Vec<Sample> = samples.iter().step_by(step).copied().collect();
    let f = |x: &[f64; 3]| negative_log_likelihood(&used, prior_mean, x[0].exp(), x[1].exp(), x[2].exp());
    let x0 = [initial.0.variance.ln(), initial.0.length_scale_m.ln(), initial.1.ln()];
    let (x, fx, evaluations) = nelder_mead(f, x0, 0.5, 1e-6, 400);
    FitResult {
        kernel: Kernel::se(x[0].exp(), x[1].exp()),
        noise_var: x[2].exp(),
        log_likelihood: -fx,
        evaluations,
        samples_used: used.len(),
    }
}

/// Nelder–Mead simplex minimisation in N dimensions (standard coefficients).
fn nelder_mead<const N: usize>(
    f: impl Fn(&[f64; N]) -> f64,
    x0: [f64; N],
    scale: f64,
    tol: f64,
    max_eval: usize,
) -> ([f64; N], f64, usize) {
    let mut pts: Vec<([f64; N], f64)> = Vec::with_capacity(N + 1);
    pts.push((x0, f(&x0)));
    for d in 0..N {
        let mut x = x0;
        x[d] += scale;
        pts.push((x, f(&x)));
    }
    let mut evals = N + 1;
    let comb = |a: &[f64; N], b: &[f64; N], t: f64| -> [f64; N] { std::array::from_fn(|k| a[k] + t * (b[k] - a[k])) };
    while evals < max_eval {
        pts.sort_by(|a, b| a.1.total_cmp(&b.1));
        if (pts[N].1 - pts[0].1).abs() <= tol * (1.0 + pts[0].1.abs()) {
            break;
        }
        let centroid: [f64; N] = std::array::from_fn(|k| pts[..N].iter().map(|p| p.0[k]).sum::<f64>() / N as f64);
        let worst = pts[N];
        let reflected = comb(&centroid, &worst.0, -1.0);
        let fr = f(&reflected);
        evals += 1;
        if fr < pts[0].1 {
            let expanded = comb(&centroid, &worst.0, -2.0);
            let fe = f(&expanded);
            evals += 1;
            pts[N] = if fe < fr { (expanded, fe) } else { (reflected, fr) };
        } else if fr < pts[N - 1].1 {
            pts[N] = (reflected, fr);
        } else {
            let contracted = comb(&centroid, &worst.0, 0.5);
            let fc = f(&contracted);
            evals += 1;
            if fc < worst.1 {
                pts[N] = (contracted, fc);
            } else {
                let best = pts[0].0;
                for p in pts.iter_mut().skip(1) {
                    p.0 = comb(&best, &p.0, 0.5);
                    p.1 = f(&p.0);
                    evals += 1;
                }
            }
        }
    }
    pts.sort_by(|a, b| a.1.total_cmp(&b.1));
    (pts[0].0, pts[0].1, evals)
}

/// The log marginal likelihood of a set of samples under the reduced-rank model, from
/// their [`Information`] alone, for any kernel of the basis's span: with Λ = diag(1/S) +
/// Φᵀ D⁻¹ Φ and b = Φᵀ D⁻¹ (y − μ), per component
/// −½ [(y − μ)ᵀ D⁻¹ (y − μ) − bᵀ Λ⁻¹ b + log|Λ| + Σ log S + Σ log σn² + n log 2π]
/// (Woodbury and the determinant lemma on Φ S Φᵀ + D), summed over u and v. log|Λ| comes
/// from its Cholesky factor. The Gram is formed once; each kernel costs one factorisation.
pub struct SpectralLikelihood {
    info: Information,
    gram: Square,
    rhs: Mat<f64>,
    mean: [f64; 3],
}

impl SpectralLikelihood {
    pub fn new(info: &Information, prior_mean: PriorMean) -> Self {
        let m = info.basis().len();
        let mut gram = Square::zeros(m);
        info.gram_into(gram.as_mut());
        let mean = match prior_mean {
            PriorMean::Zero => [0.0; 3],
            PriorMean::SampleMean => info.sample_mean(),
        };
        Self {
            rhs: info.moments(),
            info: info.clone(),
            gram,
            mean,
        }
    }

    /// log p(u, v | kernel); None where Λ does not factor.
    pub fn at(&self, kernel: &Kernel) -> Option<f64> {
        let basis = self.info.basis();
        let m = basis.len();
        let prior: Vec<f64> = basis.omega2().iter().map(|&w2| kernel.spectral_density(w2)).collect();
        if prior.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return None;
        }
        let mut lam = self.gram.clone();
        for (k, s) in prior.iter().enumerate() {
            lam.as_mut()[(k, k)] += 1.0 / s;
        }
        Spectral::factor(lam.as_mut(), Par::rayon(0)).ok()?;
        let l = lam.as_ref();
        let log_det: f64 = (0..m).map(|k| 2.0 * l[(k, k)].ln()).sum();
        let log_s: f64 = prior.iter().map(|s| s.ln()).sum();
        let (sum_d, sum_dy, sum_dy2, sum_log_noise) = self.info.scalars();
        let n = self.info.samples() as f64;
        let ones = self.info.components();
        let mut total = 0.0;
        for c in 0..2 {
            let mu = self.mean[c];
            let mut b = Mat::from_fn(m, 1, |k, _| self.rhs[(k, c)] - mu * self.rhs[(k, ones)]);
            solve_lower_triangular_in_place(l, b.as_mut(), Par::Seq);
            let quad_b: f64 = (0..m).map(|k| b[(k, 0)].powi(2)).sum();
            let quad_y = sum_dy2[c] - 2.0 * mu * sum_dy[c] + mu * mu * sum_d;
            total += -0.5 * (quad_y - quad_b + log_det + log_s + sum_log_noise + n * (2.0 * std::f64::consts::PI).ln());
        }
        Some(total)
    }

    /// The kernel of `family` maximising the likelihood over σ² and l, from `initial`,
    /// with l kept within the basis's span (where it is accurate).
    pub fn fit(&self, initial: Kernel) -> KernelFit {
        let id = self.info.basis().id();
        let (lo, hi) = (id.shortest_m.ln(), id.longest_m.ln());
        let kernel_of = |x: &[f64; 2]| Kernel {
            variance: x[0].exp(),
            length_scale_m: x[1].clamp(lo, hi).exp(),
            ..initial
        };
        // Outside the span the objective rises, so the simplex comes back in.
        let f = |x: &[f64; 2]| {
            let out = (x[1] - x[1].clamp(lo, hi)).abs();
            self.at(&kernel_of(x)).map_or(f64::INFINITY, |ll| -ll + 1e3 * out)
        };
        let x0 = [initial.variance.ln(), initial.length_scale_m.ln().clamp(lo, hi)];
        let (x, fx, evaluations) = nelder_mead(f, x0, 0.3, 1e-7, 120);
        let kernel = kernel_of(&x);
        KernelFit {
            kernel,
            log_likelihood: -fx,
            evaluations,
            at_bound: (x[1] - lo).abs() < 1e-3 || (x[1] - hi).abs() < 1e-3,
        }
    }
}

/// What a fit of σ² and l found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KernelFit {
    pub kernel: Kernel,
    pub log_likelihood: f64,
    pub evaluations: usize,
    /// The length scale ended at the edge of the basis's span (widen it and fit again).
    pub at_bound: bool,
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn recovers_the_hyperparameters_of_a_known_gp() {
        // Draw u and v from a GP with σ² = 0.5, l = 15 m, σn² = 0.01 at 400 random points.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let pts: Vec<Point> = (0..400)
            .map(|_| Point::new(rng.random::<f64>() * 300.0, rng.random::<f64>() * 200.0))
            .collect();
        // The covariance from the formula, not from the code under test.
        let n = pts.len();
        let k = Mat::from_fn(n, n, |r, c| {
            let d2 = (pts[r].x_m - pts[c].x_m).powi(2) + (pts[r].y_m - pts[c].y_m).powi(2);
            0.5 * (-d2 / (2.0 * 15.0 * 15.0)).exp() + if r == c { 0.01 } else { 0.0 }
        });
        let l = k.llt(Side::Lower).unwrap();
        let z = Mat::from_fn(n, 2, |_, _| -> f64 { StandardNormal.sample(&mut rng) });
        let y = l.L() * &z;
        let samples: Vec<Sample> = (0..n)
            .map(|r| Sample::flow(pts[r].x_m, pts[r].y_m, y[(r, 0)], y[(r, 1)], 0.01))
            .collect();
        let fit = fit_hyperparameters(&samples, PriorMean::Zero, (Kernel::se(1.0, 20.0), 1e-4), 1000);
        assert!((fit.kernel.length_scale_m / 15.0 - 1.0).abs() < 0.15, "{fit:?}");
        assert!((fit.kernel.variance / 0.5 - 1.0).abs() < 0.5, "{fit:?}");
        assert!((fit.noise_var / 0.01 - 1.0).abs() < 0.3, "{fit:?}");
        let at_truth = -negative_log_likelihood(&samples, PriorMean::Zero, 0.5, 15.0, 0.01);
        assert!(
            fit.log_likelihood >= at_truth - 1e-6,
            "the optimum is at least as likely as the truth"
        );
    }

    #[test]
    fn the_spectral_likelihood_is_the_dense_gaussian_density_of_the_reduced_rank_model_and_its_fit_finds_l() {
        use crate::basis::{Basis, Resolution};
        use driftfleet_ocean::Grid;
        use std::sync::Arc;
        let g = Grid::new(80, 60, 5.0, Point::default()).unwrap();
        // Draws from an SE GP with σ² = 0.025, l = 25 m at 900 points, each its own noise.
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let pts: Vec<Point> = (0..900)
            .map(|_| Point::new(1.0 + rng.random::<f64>() * 398.0, 1.0 + rng.random::<f64>() * 298.0))
            .collect();
        let noise: Vec<f64> = (0..pts.len()).map(|k| 1e-3 * (1.0 + (k % 4) as f64)).collect();
        let n = pts.len();
        let k = Mat::from_fn(n, n, |r, c| {
            let d2 = (pts[r].x_m - pts[c].x_m).powi(2) + (pts[r].y_m - pts[c].y_m).powi(2);
            0.025 * (-d2 / (2.0 * 25.0 * 25.0)).exp() + if r == c { noise[r] } else { 0.0 }
        });
        let l = k.llt(Side::Lower).unwrap();
        let z = Mat::from_fn(n, 2, |_, _| -> f64 { StandardNormal.sample(&mut rng) });
        let y = l.L() * &z;
        let samples: Vec<Sample> = (0..n)
            .map(|r| Sample::flow(pts[r].x_m, pts[r].y_m, y[(r, 0)], y[(r, 1)], noise[r]))
            .collect();
        let basis = Arc::new(Basis::spanning(g, 15.0, 40.0, Resolution::DEFAULT, f64::INFINITY));
        let mut info = Information::new(basis.clone(), 2);
        info.add(&samples).unwrap();
        let lik = SpectralLikelihood::new(&info, PriorMean::Zero);
        // The same number from the dense covariance Φ S Φᵀ + D of the reduced-rank model.
        let kernel = Kernel::se(0.03, 22.0);
        let m = basis.len();
        let s: Vec<f64> = basis.omega2().iter().map(|&w| kernel.spectral_density(w)).collect();
        let mut phi = Mat::<f64>::zeros(n, m);
        let mut row = vec![0.0; m];
        for (r, p) in pts.iter().enumerate() {
            basis.point_row(*p, &mut row);
            for c in 0..m {
                phi[(r, c)] = row[c] * basis.norm()[c] * s[c].sqrt();
            }
        }
        let mut cov = &phi * phi.transpose();
        for r in 0..n {
            cov[(r, r)] += noise[r];
        }
        let lc = cov.llt(Side::Lower).unwrap();
        let mut w = Mat::from_fn(n, 2, |r, c| y[(r, c)]);
        solve_lower_triangular_in_place(lc.L(), w.as_mut(), Par::Seq);
        let log_det: f64 = (0..n).map(|r| 2.0 * lc.L()[(r, r)].ln()).sum();
        let quad: f64 = (0..n).map(|r| w[(r, 0)].powi(2) + w[(r, 1)].powi(2)).sum();
        let dense = -0.5 * quad - log_det - n as f64 * (2.0 * std::f64::consts::PI).ln();
        let ours = lik.at(&kernel).unwrap();
        assert!((ours - dense).abs() < 1e-8 * dense.abs(), "{ours} vs {dense}");
        // The fit from the wrong values finds the truth's l and σ².
        let fit = lik.fit(Kernel::se(0.01, 16.0));
        assert!((fit.kernel.length_scale_m / 25.0 - 1.0).abs() < 0.15, "{fit:?}");
        assert!((fit.kernel.variance / 0.025 - 1.0).abs() < 0.4, "{fit:?}");
        assert!(!fit.at_bound, "{fit:?}");
        assert!(fit.log_likelihood >= lik.at(&Kernel::se(0.025, 25.0)).unwrap() - 1e-6);
    }
}
