//! Assimilation cost: the full posterior (mean of u and v, variance) at all 15,500 cells
//! from scratch, and an incremental update adding 100 samples, for exact and fast modes,
//! on mission-like samples (NorKyst field 0). Also each mode's error against exact.
//!
//! Run: `cargo bench -p driftfleet-estimate --bench assimilation [-- N ...]`
//! (default N = 2000 8000 20000; exact at 20,000 needs ≈ 12 GiB and minutes, so it runs
//! only when `--exact-20000` is given).

use std::time::Instant;

use driftfleet_estimate::{Gp, GpConfig, Mode, Posterior, PriorMean, fit_hyperparameters, mission_like};
use driftfleet_ocean::embedded;
use faer::Side;

fn max_abs(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .filter(|(x, _)| x.is_finite())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let exact_big = std::env::args().any(|a| a == "--exact-20000");
    let sizes: Vec<usize> = if args.is_empty() {
        vec![2000, 8000, 20000]
    } else {
        args.iter().filter_map(|a| a.parse().ok()).collect()
    };
    let field = embedded::norkyst(0).expect("embedded field");
    let g = *field.grid();
    println!(
        "assimilation benchmark: {} × {} grid, {} threads",
        g.cols,
        g.rows,
        rayon::current_num_threads()
    );
    println!(
        "{:>7} {:<14} {:>6} {:>14} {:>16} {:>10} {:>14} {:>14}",
        "N", "mode", "rows", "scratch (ms)", "+100 inc. (ms)", "held (MiB)", "max|Δmean|", "max|Δvar|"
    );
    // How the data sit with the model, at N = 2,000: the condition number of the matrix
    // the exact engine factors (K + D over its rows, repeats merged), and the
    // maximum-likelihood hyper-parameters.
    {
        let cfg = GpConfig::new(5.0);
        let samples = mission_like::samples(&field, 2000, 3);
        let mut gp = Gp::new(g, field.water().to_vec(), cfg).unwrap();
        gp.add(&samples).unwrap();
        let eig = gp
            .observation_covariance()
            .self_adjoint_eigenvalues(Side::Lower)
            .expect("symmetric");
        let (lo, hi) = eig
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &e| (a.min(e), b.max(e)));
        println!(
            "N = 2000 ({} rows after merging repeats): condition number of K + D {:.2e} (eigenvalues {lo:.2e} … {hi:.2e})",
            gp.rows(),
            hi / lo
        );
        let t = Instant::now();
        let fit = fit_hyperparameters(&samples, PriorMean::Zero, (cfg.kernel, 4e-3), 1000);
        println!(
            "N = 2000: maximum-likelihood fit on {} samples: σ² = {:.4}, l = {:.1} m, σn² = {:.2e} ({} evaluations, {:.1} s)",
            fit.samples_used,
            fit.kernel.variance,
            fit.kernel.length_scale_m,
            fit.noise_var,
            fit.evaluations,
            t.elapsed().as_secs_f64()
        );
    }
    for &n in &sizes {
        let samples = mission_like::samples(&field, n + 100, 3);
        let (base, extra) = samples.split_at(n);
        let mut exact_post: Option<Posterior> = None;
        for mode in [
            Mode::Exact,
            Mode::Fast { bin_m: 1.25 },
            Mode::Fast { bin_m: 2.5 },
            Mode::Fast { bin_m: 5.0 },
        ] {
            let name = match mode {
                Mode::Exact => "exact".to_string(),
                Mode::Fast { bin_m } => format!("fast bin {bin_m} m"),
            };
            if mode == Mode::Exact && n > 10_000 && !exact_big {
                println!("{n:>7} {name:<14} skipped (pass --exact-20000; ≈ 12 GiB, minutes)");
                continue;
            }
            let cfg = GpConfig {
                mode,
                ..GpConfig::new(5.0)
            };
            let t0 = Instant::now();
            let mut gp = Gp::new(g, field.water().to_vec(), cfg).unwrap();
            gp.add(base).unwrap();
            let post = gp.posterior();
            let scratch = t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            gp.add(extra).unwrap();
            let post_inc = gp.posterior();
            let inc = t1.elapsed().as_secs_f64();
            let (dm, dv) = match (&exact_post, mode) {
                (Some(e), Mode::Fast { .. }) => (
                    format!(
                        "{:.3e}",
                        max_abs(&post.mean_u, &e.mean_u).max(max_abs(&post.mean_v, &e.mean_v))
                    ),
                    format!("{:.3e}", max_abs(&post.variance, &e.variance)),
                ),
                (_, Mode::Exact) => ("(reference)".into(), "".into()),
                (None, _) => ("n/a".into(), "n/a".into()),
            };
            println!(
                "{n:>7} {name:<14} {:>6} {:>14.1} {:>16.1} {:>10.0} {dm:>14} {dv:>14}",
                gp.rows(),
                scratch * 1e3,
                inc * 1e3,
                gp.memory_bytes() as f64 / (1 << 20) as f64,
            );
            if mode == Mode::Exact {
                // How well posed is the exact answer? Move every sample by ≤ 1 mm.
                let moved: Vec<_> = base
                    .iter()
                    .enumerate()
                    .map(|(k, s)| {
                        let a = k as f64 * 2.399_963;
                        let mut s = *s;
                        s.p.x_m += 1e-3 * a.cos();
                        s.p.y_m += 1e-3 * a.sin();
                        s
                    })
                    .collect();
                let mut gp2 = Gp::new(g, field.water().to_vec(), cfg).unwrap();
                gp2.add(&moved).unwrap();
                let p2 = gp2.posterior();
                println!(
                    "{n:>7} {:<14} moving every sample by 1 mm changes the exact mean by {:.3e} m/s and the variance by {:.3e}",
                    "(conditioning)",
                    max_abs(&p2.mean_u, &post.mean_u).max(max_abs(&p2.mean_v, &post.mean_v)),
                    max_abs(&p2.variance, &post.variance)
                );
                exact_post = Some(post);
            }
            drop(post_inc);
        }
    }
}
