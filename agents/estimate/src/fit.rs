//! Optional maximum-likelihood fit of σ², l and σn² (off by default): Nelder–Mead on the
//! log parameters, maximising the log marginal likelihood of u and v (independent
//! components with a shared kernel) under a zero or sample-mean prior.

use driftfleet_ocean::Point;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, Par, Side};

use crate::{PriorMean, Sample, SquaredExponential};

/// What the fit found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitResult {
    pub kernel: SquaredExponential,
    pub noise_var: f64,
    /// Log marginal likelihood at the optimum (both components).
    pub log_likelihood: f64,
    pub evaluations: usize,
    /// Samples used (an evenly spaced subset when there were more than asked for).
    pub samples_used: usize,
}

/// −log p(y | θ) for θ = (σ², l, σn²); +∞ where K + σn² I is not positive definite.
pub fn negative_log_likelihood(
    samples: &[Sample],
    prior_mean: PriorMean,
    variance: f64,
    length_m: f64,
    noise_var: f64,
) -> f64 {
    let n = samples.len();
    let kern = SquaredExponential {
        variance,
        length_scale_m: length_m,
    };
    let d2 = |a: Point, b: Point| (a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2);
    let a = Mat::from_fn(n, n, |r, c| {
        kern.of_distance2(d2(samples[r].p, samples[c].p)) + if r == c { noise_var } else { 0.0 }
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

/// Fits (σ², l, σn²) from `initial`, on at most `max_samples` samples (evenly spaced).
pub fn fit_hyperparameters(
    samples: &[Sample],
    prior_mean: PriorMean,
    initial: (SquaredExponential, f64),
    max_samples: usize,
) -> FitResult {
    let step = samples.len().div_ceil(max_samples.max(1)).max(1);
    let used: Vec<Sample> = samples.iter().step_by(step).copied().collect();
    let f = |x: &[f64; 3]| negative_log_likelihood(&used, prior_mean, x[0].exp(), x[1].exp(), x[2].exp());
    let x0 = [initial.0.variance.ln(), initial.0.length_scale_m.ln(), initial.1.ln()];
    let (x, fx, evaluations) = nelder_mead(f, x0, 0.5, 1e-6, 400);
    FitResult {
        kernel: SquaredExponential {
            variance: x[0].exp(),
            length_scale_m: x[1].exp(),
        },
        noise_var: x[2].exp(),
        log_likelihood: -fx,
        evaluations,
        samples_used: used.len(),
    }
}

/// Nelder–Mead simplex minimisation in 3 dimensions (standard coefficients).
fn nelder_mead(
    f: impl Fn(&[f64; 3]) -> f64,
    x0: [f64; 3],
    scale: f64,
    tol: f64,
    max_eval: usize,
) -> ([f64; 3], f64, usize) {
    let mut pts: Vec<([f64; 3], f64)> = Vec::with_capacity(4);
    pts.push((x0, f(&x0)));
    for d in 0..3 {
        let mut x = x0;
        x[d] += scale;
        pts.push((x, f(&x)));
    }
    let mut evals = 4;
    let comb = |a: &[f64; 3], b: &[f64; 3], t: f64| -> [f64; 3] { std::array::from_fn(|k| a[k] + t * (b[k] - a[k])) };
    while evals < max_eval {
        pts.sort_by(|a, b| a.1.total_cmp(&b.1));
        if (pts[3].1 - pts[0].1).abs() <= tol * (1.0 + pts[0].1.abs()) {
            break;
        }
        let centroid: [f64; 3] = std::array::from_fn(|k| (pts[0].0[k] + pts[1].0[k] + pts[2].0[k]) / 3.0);
        let worst = pts[3];
        let reflected = comb(&centroid, &worst.0, -1.0);
        let fr = f(&reflected);
        evals += 1;
        if fr < pts[0].1 {
            let expanded = comb(&centroid, &worst.0, -2.0);
            let fe = f(&expanded);
            evals += 1;
            pts[3] = if fe < fr { (expanded, fe) } else { (reflected, fr) };
        } else if fr < pts[2].1 {
            pts[3] = (reflected, fr);
        } else {
            let contracted = comb(&centroid, &worst.0, 0.5);
            let fc = f(&contracted);
            evals += 1;
            if fc < worst.1 {
                pts[3] = (contracted, fc);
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
        let fit = fit_hyperparameters(
            &samples,
            PriorMean::Zero,
            (
                SquaredExponential {
                    variance: 1.0,
                    length_scale_m: 20.0,
                },
                1e-4,
            ),
            1000,
        );
        assert!((fit.kernel.length_scale_m / 15.0 - 1.0).abs() < 0.15, "{fit:?}");
        assert!((fit.kernel.variance / 0.5 - 1.0).abs() < 0.5, "{fit:?}");
        assert!((fit.noise_var / 0.01 - 1.0).abs() < 0.3, "{fit:?}");
        let at_truth = -negative_log_likelihood(&samples, PriorMean::Zero, 0.5, 15.0, 0.01);
        assert!(
            fit.log_likelihood >= at_truth - 1e-6,
            "the optimum is at least as likely as the truth"
        );
    }
}
