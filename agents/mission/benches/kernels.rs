//! Which kernel describes the embedded fields best: the default mission (adaptive ASV with
//! 5 drifters, the spectral SE GP planning) on each of the 25 NorKyst fields, and at 30 min
//! and 1 h the posterior of its delivered samples under SE, Matérn 3/2 and Matérn 5/2:
//! exact at the project's σ² and l ("default"), exact at σ², l fitted by maximum likelihood
//! on that field (every sample its own noise, on at most 1,500 of the hour's samples;
//! "fitted"), and the spectral GP at the default Ω l with the project's σ² and l
//! ("spectral": what the system runs; for the Matérn kernels a truncated model, their
//! spectra needing far more of the basis). Per kernel: the RMSE against the truth, the mean
//! z² = e²/U over every water cell and over the observed cells (those holding a sample),
//! and the fraction of errors within 2σ (per component). A calibrated variance has mean z²
//! 1 and 95 % within 2σ.
//!
//! Run: `cargo bench -p driftfleet-mission --bench kernels [-- --quick]` (`--quick`: fields
//! 0, 6, 12, 18, 24).

use driftfleet_estimate::{Family, Gp, GpConfig, Kernel, Mode, Posterior, PriorMean, Sample, fit_kernel};
use driftfleet_mission::{MissionConfig, Strategy, rmse, run_mission};
use driftfleet_ocean::{FlowField, embedded};

#[derive(Default, Clone, Copy)]
struct Score {
    rmse: f64,
    z2_all: f64,
    z2_observed: f64,
    within_2sd: f64,
}

fn score(truth: &FlowField, post: &Posterior, samples: &[Sample]) -> Score {
    let g = truth.grid();
    let mut observed = vec![false; g.len()];
    for s in samples {
        if let Some((i, j)) = g.cell_of(s.p) {
            observed[g.index(i, j)] = true;
        }
    }
    let (mut z_all, mut n_all, mut z_obs, mut n_obs, mut within) = (0.0, 0usize, 0.0, 0usize, 0usize);
    for k in (0..g.len()).filter(|&k| truth.water()[k]) {
        let var = post.variance[k].max(1e-12);
        for e in [post.mean_u[k] - truth.u_mps()[k], post.mean_v[k] - truth.v_mps()[k]] {
            let z2 = e * e / var;
            z_all += z2;
            n_all += 1;
            if observed[k] {
                z_obs += z2;
                n_obs += 1;
            }
            if z2 <= 4.0 {
                within += 1;
            }
        }
    }
    Score {
        rmse: rmse(truth, post).vector_mps,
        z2_all: z_all / n_all as f64,
        z2_observed: z_obs / n_obs.max(1) as f64,
        within_2sd: within as f64 / n_all as f64,
    }
}

fn posterior(truth: &FlowField, kernel: Kernel, mode: Mode, samples: &[Sample]) -> Posterior {
    let cfg = GpConfig {
        kernel,
        mode,
        ..GpConfig::new(truth.grid().cell_size_m)
    };
    let mut gp = Gp::new(*truth.grid(), truth.water().to_vec(), cfg).expect("gp");
    gp.add(samples).expect("add");
    gp.posterior()
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let fields: Vec<usize> = if quick {
        vec![0, 6, 12, 18, 24]
    } else {
        (0..25).collect()
    };
    println!(
        "kernel study: the default mission on {} fields; exact posteriors of its samples at 30 min and 1 h",
        fields.len()
    );
    println!(
        "{:>5} {:>6} {:<9} {:<8} {:>8} {:>9} {:>9} {:>7} {:>8} {:>7}",
        "field", "t (s)", "kernel", "params", "RMSE", "z² all", "z² obs", "≤ 2σ", "σ²", "l (m)"
    );
    // [time][family][default, fitted, spectral]
    let mut sums = vec![vec![[Score::default(); 3]; 3]; 2];
    let mut fitted_params: Vec<Vec<(f64, f64)>> = vec![Vec::new(); 3];
    for &k in &fields {
        let truth = embedded::norkyst(k).expect("embedded");
        let cfg = MissionConfig::paper(Strategy::AdaptiveDrifters, truth.grid().cell_size_m);
        let r = run_mission(&truth, &cfg, Box::new(|| 0.0), &mut |_| {}).expect("mission");
        let hour: Vec<Sample> = r
            .delivered
            .iter()
            .filter(|d| d.t_s <= 3600.0)
            .map(|d| d.sample)
            .collect();
        for (fi, family) in Family::ALL.into_iter().enumerate() {
            let kernel = Kernel {
                family,
                ..cfg.gp.kernel
            };
            let fit = fit_kernel(&hour, PriorMean::SampleMean, kernel, 1500);
            fitted_params[fi].push((fit.kernel.variance, fit.kernel.length_scale_m));
            for (ti, t_s) in [1800.0, 3600.0].into_iter().enumerate() {
                let samples: Vec<Sample> = r.delivered.iter().filter(|d| d.t_s <= t_s).map(|d| d.sample).collect();
                let cases = [
                    (kernel, Mode::Exact),
                    (fit.kernel, Mode::Exact),
                    (kernel, Mode::SPECTRAL),
                ];
                for (pi, (kern, mode)) in cases.into_iter().enumerate() {
                    let s = score(&truth, &posterior(&truth, kern, mode, &samples), &samples);
                    let acc = &mut sums[ti][fi][pi];
                    acc.rmse += s.rmse;
                    acc.z2_all += s.z2_all;
                    acc.z2_observed += s.z2_observed;
                    acc.within_2sd += s.within_2sd;
                    println!(
                        "{k:>5} {t_s:>6.0} {:<9} {:<8} {:>8.4} {:>9.2} {:>9.2} {:>6.1}% {:>8.4} {:>7.1}",
                        family.name(),
                        ["default", "fitted", "spectral"][pi],
                        s.rmse,
                        s.z2_all,
                        s.z2_observed,
                        100.0 * s.within_2sd,
                        kern.variance,
                        kern.length_scale_m
                    );
                }
            }
        }
    }
    let n = fields.len() as f64;
    println!("\nmeans over {} fields", fields.len());
    println!(
        "{:>6} {:<9} {:<8} {:>8} {:>9} {:>9} {:>7}",
        "t (s)", "kernel", "posterior", "RMSE", "z² all", "z² obs", "≤ 2σ"
    );
    for (ti, t_s) in [1800.0, 3600.0].into_iter().enumerate() {
        for (fi, family) in Family::ALL.into_iter().enumerate() {
            for (pi, name) in ["default", "fitted", "spectral"].into_iter().enumerate() {
                let s = sums[ti][fi][pi];
                println!(
                    "{t_s:>6.0} {:<9} {name:<8} {:>8.4} {:>9.2} {:>9.2} {:>6.1}%",
                    family.name(),
                    s.rmse / n,
                    s.z2_all / n,
                    s.z2_observed / n,
                    100.0 * s.within_2sd / n
                );
            }
        }
    }
    for (fi, family) in Family::ALL.into_iter().enumerate() {
        let p = &fitted_params[fi];
        let mut l: Vec<f64> = p.iter().map(|x| x.1).collect();
        let mut v: Vec<f64> = p.iter().map(|x| x.0).collect();
        l.sort_by(f64::total_cmp);
        v.sort_by(f64::total_cmp);
        println!(
            "{:<9} fitted on the hour's samples: median σ² {:.4} (range {:.4}–{:.4}), median l {:.1} m (range {:.1}–{:.1})",
            family.name(),
            v[v.len() / 2],
            v[0],
            v[v.len() - 1],
            l[l.len() / 2],
            l[0],
            l[l.len() - 1]
        );
    }
}
