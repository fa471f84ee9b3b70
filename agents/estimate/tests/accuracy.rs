//! The GP against an independent plain dense solve (exact mode) with per-sample noise, and
//! the spectral GP (the default) against exact by the fast criterion, on mission-like
//! samples on the 155 × 100 NorKyst grid.

use driftfleet_estimate::{Gp, GpConfig, Mode, Posterior, PriorMean, Sample, mission_like};
use driftfleet_ocean::{FlowField, Point, embedded};
use faer::Mat;
use faer::linalg::solvers::Solve;

type Values = (Vec<[f64; 2]>, Vec<f64>);

/// The kernel written out from its formula, σ² exp(−|a − b|² / (2 l²)), so the reference
/// shares no code with the engine.
fn kernel(cfg: &GpConfig, a: Point, b: Point) -> f64 {
    let (s2, l) = (cfg.kernel.variance, cfg.kernel.length_scale_m);
    s2 * (-((a.x_m - b.x_m).powi(2) + (a.y_m - b.y_m).powi(2)) / (2.0 * l * l)).exp()
}

/// Mean and variance at every water cell from one LU solve of (K + D) X = [y, K_X*], D the
/// samples' own noise variances, every sample its own row: no merging, no factor updates.
fn plain_dense(field: &FlowField, samples: &[Sample], cfg: &GpConfig) -> Values {
    let g = field.grid();
    let cells: Vec<Point> = (0..g.len())
        .filter(|&k| field.water()[k])
        .map(|k| {
            let (i, j) = g.cell(k);
            g.cell_centre(i, j)
        })
        .collect();
    let n = samples.len();
    let a = Mat::from_fn(n, n, |r, c| {
        kernel(cfg, samples[r].p, samples[c].p) + if r == c { samples[r].noise_var } else { 0.0 }
    });
    // The sample-mean prior: the plain mean of each component over all samples.
    let mu = match cfg.prior_mean {
        PriorMean::Zero => [0.0, 0.0],
        PriorMean::SampleMean => [
            samples.iter().map(|s| s.u_mps).sum::<f64>() / n as f64,
            samples.iter().map(|s| s.v_mps).sum::<f64>() / n as f64,
        ],
    };
    let rhs = Mat::from_fn(n, 2 + cells.len(), |r, c| match c {
        0 => samples[r].u_mps - mu[0],
        1 => samples[r].v_mps - mu[1],
        _ => kernel(cfg, samples[r].p, cells[c - 2]),
    });
    let x = a.partial_piv_lu().solve(&rhs);
    let mut mean = vec![[0.0; 2]; cells.len()];
    let mut var = vec![0.0; cells.len()];
    for (ci, c) in cells.iter().enumerate() {
        let (mut um, mut vm, mut red) = (0.0, 0.0, 0.0);
        for r in 0..n {
            let k = kernel(cfg, samples[r].p, *c);
            um += k * x[(r, 0)];
            vm += k * x[(r, 1)];
            red += k * x[(r, 2 + ci)];
        }
        mean[ci] = [mu[0] + um, mu[1] + vm];
        var[ci] = cfg.kernel.variance - red;
    }
    (mean, var)
}

fn water_values(p: &Posterior) -> Values {
    let idx: Vec<usize> = (0..p.grid.len()).filter(|&k| p.water[k]).collect();
    (
        idx.iter().map(|&k| [p.mean_u[k], p.mean_v[k]]).collect(),
        idx.iter().map(|&k| p.variance[k]).collect(),
    )
}

fn max_diff(a: &Values, b: &Values) -> (f64, f64) {
    let dm =
        a.0.iter()
            .zip(&b.0)
            .map(|(x, y)| (x[0] - y[0]).abs().max((x[1] - y[1]).abs()))
            .fold(0.0, f64::max);
    let dv = a.1.iter().zip(&b.1).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    (dm, dv)
}

fn exact_vs_dense(n: usize) {
    let field = embedded::norkyst(0).unwrap();
    let samples = mission_like::samples(&field, n, 11);
    assert_eq!(samples.len(), n);
    // The defaults: σ² = 0.025, l = 20 m, the sample-mean prior; every sample's own noise.
    let cfg = GpConfig {
        mode: Mode::Exact,
        ..GpConfig::new(5.0)
    };
    let mut gp = Gp::new(*field.grid(), field.water().to_vec(), cfg).unwrap();
    // Half at once, then the rest in batches of 100, as a mission feeds it.
    gp.add(&samples[..n / 2]).unwrap();
    for chunk in samples[n / 2..].chunks(100) {
        gp.add(chunk).unwrap();
    }
    let ours = water_values(&gp.posterior());
    let reference = plain_dense(&field, &samples, &cfg);
    let (dm, dv) = max_diff(&ours, &reference);
    println!(
        "N = {n}: rows {}, max |Δmean| {dm:.3e} m/s, max |Δvariance| {dv:.3e}",
        gp.rows()
    );
    assert!(dm <= 1e-6 && dv <= 1e-6, "N = {n}: mean {dm}, variance {dv}");
}

#[test]
fn exact_matches_a_plain_dense_solve_n500() {
    exact_vs_dense(500);
}

#[test]
fn exact_matches_a_plain_dense_solve_n2000() {
    exact_vs_dense(2000);
}

#[test]
fn exact_matches_a_plain_dense_solve_n8000() {
    exact_vs_dense(8000);
}

/// The spectral GP fed as a mission feeds it (half at once, then batches of 100: a rebuild
/// and then updates) against the exact engine on the same samples.
fn spectral_vs_exact(field: usize, n: usize) {
    let field = embedded::norkyst(field).unwrap();
    let samples = mission_like::samples(&field, n, 3);
    let cfg = GpConfig::new(5.0);
    assert_eq!(cfg.mode, Mode::SPECTRAL, "the default is the spectral GP");
    let mut spectral = Gp::new(*field.grid(), field.water().to_vec(), cfg).unwrap();
    spectral.add(&samples[..n / 2]).unwrap();
    for chunk in samples[n / 2..].chunks(100) {
        spectral.add(chunk).unwrap();
    }
    let mut exact = Gp::new(
        *field.grid(),
        field.water().to_vec(),
        GpConfig {
            mode: Mode::Exact,
            ..cfg
        },
    )
    .unwrap();
    exact.add(&samples).unwrap();
    let (max, rms, var) = spectral
        .posterior()
        .criterion_against(&exact.posterior(), cfg.kernel.variance);
    println!("N = {n}: max |Δmean| {max:.2e} m/s, RMS {rms:.2e}, max |ΔU|/σ² {var:.2e}");
    assert!(
        max <= 5e-3 && rms <= 1e-3 && var <= 1e-3,
        "N = {n}: max {max:.2e}, RMS {rms:.2e}, var {var:.2e}"
    );
}

#[test]
fn spectral_is_within_the_criterion_of_exact_n2000() {
    spectral_vs_exact(0, 2000);
}

#[test]
fn spectral_is_within_the_criterion_of_exact_n8000() {
    spectral_vs_exact(12, 8000);
}
