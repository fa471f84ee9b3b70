//! Assimilation cost and the tiled mode's error, on real mission samples: the delivered
//! log of a mission on NorKyst field 18 (adaptive ASV with 10 drifters living 8 h, seed 1,
//! planned with a quick tiled GP so the log is made in about a minute), cut at its first
//! N samples. For each N: exact and tiled from scratch, +100 samples (the next 100 of the
//! log, added to the built state, posterior read), peak memory, and the tiled posterior's
//! distance from the exact one at every water cell by the fast-mode criterion: max |Δmean|,
//! RMS |Δmean| (m/s) and max |ΔU|/σ². Also the conditioning of the exact system and a
//! maximum-likelihood fit.
//!
//! Run: `cargo bench -p driftfleet-estimate --bench assimilation [-- N ...]`
//! (default N = 2000 8000 20000; exact at 20,000 needs ≈ 12 GiB and several minutes;
//! `-- --no-exact-20000` skips it).

use std::time::Instant;

use driftfleet_estimate::{Gp, GpConfig, Mode, Posterior, PriorMean, Sample, fit_hyperparameters};
use driftfleet_mission::{MissionConfig, Strategy, run_mission};
use driftfleet_ocean::embedded;
use faer::Side;

/// The fast-mode criterion's three numbers: max |Δmean|, RMS |Δmean| (over u and v at
/// every water cell) and max |ΔU| / σ².
pub fn criterion(fast: &Posterior, exact: &Posterior, prior_var: f64) -> (f64, f64, f64) {
    let (mut max, mut sq, mut n, mut var) = (0.0f64, 0.0, 0usize, 0.0f64);
    for k in (0..exact.grid.len()).filter(|&k| exact.water[k]) {
        let (du, dv) = (fast.mean_u[k] - exact.mean_u[k], fast.mean_v[k] - exact.mean_v[k]);
        max = max.max(du.abs()).max(dv.abs());
        sq += du * du + dv * dv;
        n += 2;
        var = var.max((fast.variance[k] - exact.variance[k]).abs() / prior_var);
    }
    (max, (sq / n.max(1) as f64).sqrt(), var)
}

/// Resets the process's peak resident set (Linux), so the next reading is this phase's.
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// Peak resident set since the last reset (MiB), from /proc/self/status.
fn peak_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kib| kib / 1024.0)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let skip_exact_big = std::env::args().any(|a| a == "--no-exact-20000");
    let sizes: Vec<usize> = if args.is_empty() {
        vec![2000, 8000, 20000]
    } else {
        args.iter().filter_map(|a| a.parse().ok()).collect()
    };
    let field = embedded::norkyst(18).expect("embedded field");
    let g = *field.grid();
    let t = Instant::now();
    let mut mission = MissionConfig::paper(Strategy::AdaptiveDrifters, g.cell_size_m);
    mission.drifters = 10;
    mission.drifter_life_s = 8.0 * 3600.0;
    mission.proposals.horizon_s = mission.drifter_life_s;
    mission.gp.mode = Mode::Tiled {
        tile_l: 5.0,
        halo_l: 2.0,
    };
    let log: Vec<Sample> = run_mission(&field, &mission, Box::new(|| 0.0), &mut |_| {})
        .expect("mission")
        .delivered
        .into_iter()
        .map(|d| d.sample)
        .collect();
    println!(
        "assimilation benchmark: norkyst:18, {} × {} grid, {} threads; mission log of {} samples made in {:.0} s",
        g.cols,
        g.rows,
        rayon::current_num_threads(),
        log.len(),
        t.elapsed().as_secs_f64()
    );
    let cfg = GpConfig::new(g.cell_size_m);
    // How the data sit with the model, at N = 2,000: the condition number of the matrix
    // the exact engine factors (K + D over its rows, repeats merged) and the
    // maximum-likelihood hyper-parameters.
    {
        let samples = &log[..2000.min(log.len())];
        let mut gp = Gp::new(g, field.water().to_vec(), cfg).unwrap();
        gp.add(samples).unwrap();
        let eig = gp
            .observation_covariance()
            .expect("exact mode")
            .self_adjoint_eigenvalues(Side::Lower)
            .expect("symmetric");
        let (lo, hi) = eig
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &e| (a.min(e), b.max(e)));
        println!(
            "N = {} ({} rows): condition number of K + D {:.2e} (eigenvalues {lo:.2e} … {hi:.2e})",
            samples.len(),
            gp.rows(),
            hi / lo
        );
        let t = Instant::now();
        let fit = fit_hyperparameters(samples, PriorMean::SampleMean, (cfg.kernel, 4e-3), 1000);
        println!(
            "N = {}: maximum-likelihood fit on {} samples (one σn² for all): σ² = {:.4}, l = {:.1} m, σn² = {:.2e} ({} evaluations, {:.1} s)",
            samples.len(),
            fit.samples_used,
            fit.kernel.variance,
            fit.kernel.length_scale_m,
            fit.noise_var,
            fit.evaluations,
            t.elapsed().as_secs_f64()
        );
    }
    // What locality and merging cost, at N = 2,000: the tiled posterior with halos of 2
    // to 6 l, and the exact GP fed samples merged per 5 m cell at their inverse-variance
    // centroid (the old fast mode), each against exact.
    {
        let samples = &log[..2000.min(log.len())];
        let exact = {
            let mut gp = Gp::new(g, field.water().to_vec(), cfg).unwrap();
            gp.add(samples).unwrap();
            gp.posterior()
        };
        for halo_l in [2.0, 3.0, 4.0, 5.0, 6.0] {
            let c = GpConfig {
                mode: Mode::Tiled { tile_l: 5.0, halo_l },
                ..cfg
            };
            let t = Instant::now();
            let mut gp = Gp::new(g, field.water().to_vec(), c).unwrap();
            gp.add(samples).unwrap();
            let (a, b, v) = criterion(&gp.posterior(), &exact, cfg.kernel.variance);
            println!(
                "N = {}: tiles of 5 l, halo {halo_l} l: {} rows, {:.0} ms; max|Δmean| {a:.2e}, rms {b:.2e}, max|ΔU|/σ² {v:.2e}",
                samples.len(),
                gp.rows(),
                t.elapsed().as_secs_f64() * 1e3
            );
        }
        let mut bins: std::collections::BTreeMap<(i64, i64), [f64; 5]> = Default::default();
        for s in samples {
            let key = (
                (s.p.x_m / g.cell_size_m).floor() as i64,
                (s.p.y_m / g.cell_size_m).floor() as i64,
            );
            let w = 1.0 / s.noise_var;
            let b = bins.entry(key).or_default();
            for (acc, x) in b.iter_mut().zip([1.0, s.p.x_m, s.p.y_m, s.u_mps, s.v_mps]) {
                *acc += w * x;
            }
        }
        let merged: Vec<Sample> = bins
            .values()
            .map(|b| Sample::flow(b[1] / b[0], b[2] / b[0], b[3] / b[0], b[4] / b[0], 1.0 / b[0]))
            .collect();
        // A zero prior for both, so that the merged rows' mean does not enter.
        let zero = GpConfig {
            prior_mean: PriorMean::Zero,
            ..cfg
        };
        let post = |s: &[Sample]| {
            let mut gp = Gp::new(g, field.water().to_vec(), zero).unwrap();
            gp.add(s).unwrap();
            gp.posterior()
        };
        let (a, b, v) = criterion(&post(&merged), &post(samples), cfg.kernel.variance);
        println!(
            "N = {}: merged per 5 m cell (exact GP on {} merged rows): max|Δmean| {a:.2e}, rms {b:.2e}, max|ΔU|/σ² {v:.2e}",
            samples.len(),
            merged.len()
        );
    }
    println!(
        "{:>7} {:<8} {:>8} {:>6} {:>13} {:>15} {:>10} {:>11} {:>11} {:>11}",
        "N",
        "mode",
        "rows",
        "tiles",
        "scratch (ms)",
        "+100 inc. (ms)",
        "peak (MiB)",
        "max|Δmean|",
        "rms|Δmean|",
        "max|ΔU|/σ²"
    );
    for &n in &sizes {
        if log.len() < n + 100 {
            println!("{n:>7} skipped: the log has {} samples", log.len());
            continue;
        }
        let (base, extra) = (&log[..n], &log[n..n + 100]);
        let mut exact: Option<Posterior> = None;
        for mode in [Mode::Exact, Mode::TILED] {
            let name = if mode == Mode::Exact { "exact" } else { "tiled" };
            if mode == Mode::Exact && n > 10_000 && skip_exact_big {
                println!("{n:>7} {name:<8} skipped (--no-exact-20000)");
                continue;
            }
            let c = GpConfig { mode, ..cfg };
            reset_peak();
            let t0 = Instant::now();
            let mut gp = Gp::new(g, field.water().to_vec(), c).unwrap();
            gp.add(base).unwrap();
            let post = gp.posterior();
            let scratch = t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            gp.add(extra).unwrap();
            drop(gp.posterior());
            let inc = t1.elapsed().as_secs_f64();
            let peak = peak_mib();
            let crit = match (&exact, mode) {
                (Some(e), Mode::Tiled { .. }) => {
                    let (a, b, v) = criterion(&post, e, cfg.kernel.variance);
                    format!("{a:>11.2e} {b:>11.2e} {v:>11.2e}")
                }
                (None, Mode::Tiled { .. }) => format!("{:>11} {:>11} {:>11}", "n/a", "n/a", "n/a"),
                _ => format!("{:>11}", "(reference)"),
            };
            println!(
                "{n:>7} {name:<8} {:>8} {:>6} {:>13.1} {:>15.1} {:>10.0} {crit}",
                gp.rows(),
                gp.tiles(),
                scratch * 1e3,
                inc * 1e3,
                peak,
            );
            if mode == Mode::Exact {
                exact = Some(post);
            }
        }
    }
}
