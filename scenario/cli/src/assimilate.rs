//! `driftfleet assimilate …`

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use driftfleet_estimate::{
    Basis, Family, Gp, GpConfig, GpError, Information, Kernel, Mode, NoiseModel, PriorMean, RejectPolicy, Resolution,
    SpectralLikelihood, validate_samples,
};

use crate::flags::by_flag;
use crate::{ensure_parent, load_field};

/// The most samples the maximum-likelihood fit uses (a 5,000² matrix is 200 MB).
const MAX_FIT_SAMPLES: usize = 5000;

#[derive(Args)]
pub struct AssimilateArgs {
    /// Samples CSV `x_m,y_m,u_mps,v_mps[,noise_var][,dt_s][,scalar]` (a mission's
    /// samples.csv is one).
    #[arg(long)]
    samples: PathBuf,
    /// The grid and water mask: a field spec (see `field list`) or a field CSV.
    #[arg(long, default_value = "norkyst:0")]
    grid: String,
    /// Exact mode: one factor over every sample (the reference). Default: spectral.
    #[arg(long)]
    exact: bool,
    /// Spectral GP: the highest frequency kept, times l (default 5; the accuracy of each
    /// is in docs/assimilation.md).
    #[arg(long, default_value_t = Resolution::DEFAULT.omega_l)]
    omega_l: f64,
    /// Spectral GP: the padding around the grid, in length scales (2.2 or more).
    #[arg(long, default_value_t = Resolution::DEFAULT.pad_l)]
    pad_l: f64,
    /// Gone with the tiled mode (an error says what replaced it).
    #[arg(long, hide = true)]
    tile_l: Option<f64>,
    /// Gone with the tiled mode (an error says what replaced it).
    #[arg(long, hide = true)]
    halo_l: Option<f64>,
    /// Kernel: se (the paper's), matern32 or matern52.
    #[arg(long, default_value = "se")]
    kernel: String,
    /// Drifter samples (rows with a `dt_s`) whose path is at least this many length
    /// scales long are the mean along their path; shorter ones are points.
    #[arg(long, default_value_t = GpConfig::new(5.0).path_min_l)]
    path_min_l: f64,
    /// Kernel length scale in cells (the paper: 4).
    #[arg(long, default_value_t = 4.0)]
    length_scale_cells: f64,
    /// Kernel variance σ² ((m/s)²).
    #[arg(long, default_value_t = Kernel::DEFAULT_VARIANCE)]
    kernel_variance: f64,
    /// Noise variance ((m/s)²) of rows without their own `noise_var` (default: a drifter
    /// sample from fixes 5 s apart under the default noise model, 2K/Δt + σ_floor²).
    #[arg(long, default_value_t = NoiseModel::default().drifter_var(5.0, 0.0, 0.0))]
    noise_var: f64,
    /// Prior mean: sample-mean (default) or zero.
    #[arg(long, default_value = "sample-mean")]
    prior_mean: String,
    /// Fit by maximum likelihood first (Nelder–Mead from the given values) and use the
    /// result: σ² and l of --kernel from every sample with its own noise (spectral), or,
    /// with --exact, σ², l and one σn² (SE) on at most --fit-max-samples samples.
    #[arg(long)]
    fit: bool,
    /// With --exact --fit: samples the fit uses at most (evenly spaced); each evaluation is a dense Cholesky.
    #[arg(long, default_value_t = 1500)]
    fit_max_samples: usize,
    /// Leave out bad samples (NaN, outside the grid, on land) and count them, instead of failing.
    #[arg(long)]
    skip_bad: bool,
    /// Output `i,j,x_m,y_m,u_mean,v_mean,variance`, one row per water cell; a name
    /// ending in `.nc` writes the estimate as CF-1.8 netCDF instead (xarray and OpenDrift's
    /// generic reader open it; needs the `netcdf` build).
    #[arg(long, default_value = "posterior.csv")]
    out: PathBuf,
    /// Also draw the mean field and the variance side by side.
    #[arg(long)]
    plot: Option<PathBuf>,
}

pub fn run(a: AssimilateArgs) -> anyhow::Result<()> {
    let field = load_field(&a.grid)?;
    let g = *field.grid();
    anyhow::ensure!(
        a.noise_var.is_finite() && a.noise_var > 0.0,
        "--noise-var {}: expected a positive variance in (m/s)²",
        a.noise_var
    );
    anyhow::ensure!(
        (1..=MAX_FIT_SAMPLES).contains(&a.fit_max_samples),
        "--fit-max-samples {}: expected 1 to {MAX_FIT_SAMPLES} (each evaluation factors a dense matrix of that size)",
        a.fit_max_samples
    );
    for (flag, set) in [("--tile-l", a.tile_l), ("--halo-l", a.halo_l)] {
        anyhow::ensure!(
            set.is_none(),
            "{flag}: the tiled mode is gone, replaced by the spectral mode (the default; its resolution --omega-l and --pad-l)"
        );
    }
    let family = Family::parse(&a.kernel)
        .with_context(|| format!("--kernel {:?}: expected se, matern32 or matern52", a.kernel))?;
    let prior_mean = PriorMean::parse(&a.prior_mean)
        .with_context(|| format!("--prior-mean {:?}: expected sample-mean or zero", a.prior_mean))?;
    let file = driftfleet_formats::samples_csv::read(&a.samples, a.noise_var)?;
    let policy = if a.skip_bad {
        RejectPolicy::Skip
    } else {
        RejectPolicy::Error
    };
    // A `scalar` column switches on the scalar phenomenon I.
    let with_scalar = file.samples.iter().any(|s| s.scalar.is_some());
    let (samples, report) = validate_samples(&file.samples, &g, field.water(), with_scalar, policy).map_err(|e| {
        // Report bad rows by their file line.
        let line = e
            .row()
            .map_or(String::new(), |row| format!(", line {}", file.lines[row]));
        anyhow::anyhow!(
            "{}{line}: {e} (use --skip-bad to leave such samples out)",
            a.samples.display()
        )
    })?;
    let mut cfg = GpConfig {
        kernel: Kernel {
            family,
            variance: a.kernel_variance,
            length_scale_m: a.length_scale_cells * g.cell_size_m,
        },
        prior_mean,
        mode: if a.exact {
            Mode::Exact
        } else {
            Mode::Spectral(Resolution {
                omega_l: a.omega_l,
                pad_l: a.pad_l,
            })
        },
        with_scalar,
        path_min_l: a.path_min_l,
    };
    let mut samples = samples;
    if a.fit && !a.exact {
        // σ² and l of the chosen kernel from every sample, each with its own noise, on a
        // basis spanning 0.75 l to 1.5 l (the statistics stay the same as l moves).
        let l = cfg.kernel.length_scale_m;
        let resolution = Resolution {
            omega_l: a.omega_l,
            pad_l: a.pad_l,
        };
        let basis = std::sync::Arc::new(Basis::spanning(g, 0.75 * l, 1.5 * l, resolution, cfg.path_min_m()));
        let mut info = Information::new(basis.clone(), 2);
        info.add(&samples).map_err(by_flag)?;
        let t = std::time::Instant::now();
        let fit = SpectralLikelihood::new(&info, prior_mean).fit(cfg.kernel);
        println!(
            "fitted {} on all {} samples, each with its own noise ({} evaluations, {:.1} s, basis of {} functions): σ² = {:.4}, l = {:.2} m ({:.2} cells); log likelihood {:.2}{}",
            cfg.kernel.family.name(),
            samples.len(),
            fit.evaluations,
            t.elapsed().as_secs_f64(),
            basis.len(),
            fit.kernel.variance,
            fit.kernel.length_scale_m,
            fit.kernel.length_scale_m / g.cell_size_m,
            fit.log_likelihood,
            if fit.at_bound {
                format!(
                    " (l at the edge of the span {:.1}–{:.1} m: fit again from another --length-scale-cells)",
                    0.75 * l,
                    1.5 * l
                )
            } else {
                String::new()
            }
        );
        cfg.kernel = fit.kernel;
    } else if a.fit {
        let fit = driftfleet_estimate::fit_hyperparameters(
            &samples,
            prior_mean,
            (cfg.kernel, a.noise_var),
            a.fit_max_samples,
        );
        println!(
            "fitted on {} samples ({} evaluations): σ² = {:.4}, l = {:.2} m ({:.2} cells), σn² = {:.3e}; log likelihood {:.2}",
            fit.samples_used,
            fit.evaluations,
            fit.kernel.variance,
            fit.kernel.length_scale_m,
            fit.kernel.length_scale_m / g.cell_size_m,
            fit.noise_var,
            fit.log_likelihood
        );
        cfg.kernel = fit.kernel;
        // Rows without their own noise take the fitted σn² instead of --noise-var.
        for (s, &row) in samples.iter_mut().zip(&report.kept_rows) {
            if !file.own_noise[row] {
                s.noise_var = fit.noise_var;
            }
        }
    }
    let mut gp = Gp::new(g, field.water().to_vec(), cfg).map_err(by_flag)?;
    let pb = indicatif::ProgressBar::new_spinner().with_message(format!(
        "assimilating {} samples ({})",
        samples.len(),
        if a.exact { "exact" } else { "spectral" }
    ));
    pb.enable_steady_tick(std::time::Duration::from_millis(100));
    gp.add(&samples).map_err(|e| {
        pb.finish_and_clear();
        match e {
            // Name the sample by its file line, as validation does.
            GpError::OutOfRange { sample, noise_var } => {
                let row = report.kept_rows[sample];
                anyhow::anyhow!(
                    "{}, line {}: sample row {row} has noise_var {noise_var:e}, below what the spectral statistics' exact sums hold (1e-9 (m/s)², and |value|/noise_var under 2^30); raise its noise_var or use --exact",
                    a.samples.display(),
                    file.lines[row],
                )
            }
            GpError::NotPositiveDefinite { sample, noise_var, .. } => {
                let row = report.kept_rows[sample];
                anyhow::anyhow!(
                    "{}, line {}: sample row {row} is too close to earlier samples for the noise variance {noise_var:e} (the covariance is not positive definite); raise its noise_var",
                    a.samples.display(),
                    file.lines[row],
                )
            }
            e => anyhow::Error::new(e).context(format!("assimilating {}", a.samples.display())),
        }
    })?;
    let post = gp.posterior();
    pb.finish_and_clear();
    ensure_parent(&a.out)?;
    if a.out.to_string_lossy().to_ascii_lowercase().ends_with(".nc") {
        crate::write_estimate_nc(&a.out, &post, 0.0, None)?;
    } else {
        driftfleet_formats::posterior_csv::write(&a.out, &post)?;
    }
    println!(
        "wrote {}: {} water cells from {} samples ({} rows); skipped {} non-finite, {} outside the grid, {} on land, {} with a bad noise_var",
        a.out.display(),
        post.water.iter().filter(|w| **w).count(),
        report.accepted,
        gp.rows(),
        report.not_finite,
        report.outside_grid,
        report.on_land,
        report.bad_noise
    );
    if let Some(plot) = &a.plot {
        let mean = post.mean_field();
        ensure_parent(plot)?;
        driftfleet_figures::mean_and_variance_png(plot, &mean, &post.variance, cfg.kernel.variance, &a.grid)?;
        println!("wrote {}", plot.display());
    }
    Ok(())
}
