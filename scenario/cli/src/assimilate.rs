//! `driftfleet assimilate …`

use std::path::PathBuf;

use clap::Args;
use driftfleet_estimate::{
    Gp, GpConfig, GpError, Mode, PriorMean, RejectPolicy, SampleError, SquaredExponential, validate_samples,
};

use crate::flags::by_flag;
use crate::{ensure_parent, load_field};

/// The most samples the maximum-likelihood fit uses (a 5,000² matrix is 200 MB).
const MAX_FIT_SAMPLES: usize = 5000;

#[derive(Args)]
pub struct AssimilateArgs {
    /// Samples CSV `x_m,y_m,u_mps,v_mps`.
    #[arg(long)]
    samples: PathBuf,
    /// The grid and water mask: a field spec (see `field list`) or a field CSV.
    #[arg(long, default_value = "norkyst:0")]
    grid: String,
    /// Exact mode: every sample its own row (the reference). Default: fast mode.
    #[arg(long)]
    exact: bool,
    /// Fast mode's merging bin (m; default one cell of the grid).
    #[arg(long)]
    fast_bin: Option<f64>,
    /// Kernel length scale in cells (the paper: 4).
    #[arg(long, default_value_t = 4.0)]
    length_scale_cells: f64,
    /// Kernel variance σ².
    #[arg(long, default_value_t = 1.0)]
    kernel_variance: f64,
    /// Observation noise variance σn² ((m/s)²).
    #[arg(long, default_value_t = 1e-4)]
    noise_var: f64,
    /// Prior mean: zero or sample-mean.
    #[arg(long, default_value = "zero")]
    prior_mean: String,
    /// Fit σ², l and σn² by maximum likelihood first (Nelder–Mead from the given values) and use them.
    #[arg(long)]
    fit: bool,
    /// Samples the fit uses at most (evenly spaced); each evaluation is a dense Cholesky.
    #[arg(long, default_value_t = 1500)]
    fit_max_samples: usize,
    /// Leave out bad samples (NaN, outside the grid, on land) and count them, instead of failing.
    #[arg(long)]
    skip_bad: bool,
    /// Output `i,j,x_m,y_m,u_mean,v_mean,variance`, one row per water cell.
    #[arg(long, default_value = "posterior.csv")]
    out: PathBuf,
    /// Also draw the mean field and the variance side by side.
    #[arg(long)]
    plot: Option<PathBuf>,
}

pub fn run(a: AssimilateArgs) -> anyhow::Result<()> {
    let field = load_field(&a.grid)?;
    let g = *field.grid();
    let (samples, lines) = driftfleet_formats::samples_csv::read(&a.samples)?;
    let policy = if a.skip_bad {
        RejectPolicy::Skip
    } else {
        RejectPolicy::Error
    };
    // Report bad rows by their file line.
    // A `scalar` column switches on the scalar phenomenon I.
    let with_scalar = samples.iter().any(|s| s.scalar.is_some());
    let (samples, report) = validate_samples(&samples, &g, field.water(), with_scalar, policy).map_err(|e| {
        let row = match &e {
            SampleError::NotFinite { row, .. }
            | SampleError::OutsideGrid { row, .. }
            | SampleError::OnLand { row, .. }
            | SampleError::MissingScalar { row } => *row,
        };
        anyhow::anyhow!(
            "{}, line {}: {e} (use --skip-bad to leave such samples out)",
            a.samples.display(),
            lines[row]
        )
    })?;
    let prior_mean = match a.prior_mean.as_str() {
        "zero" => PriorMean::Zero,
        "sample-mean" => PriorMean::SampleMean,
        other => anyhow::bail!("--prior-mean {other:?}: expected zero or sample-mean"),
    };
    let mut cfg = GpConfig {
        kernel: SquaredExponential {
            variance: a.kernel_variance,
            length_scale_m: a.length_scale_cells * g.cell_size_m,
        },
        noise_var: a.noise_var,
        prior_mean,
        mode: if a.exact {
            Mode::Exact
        } else {
            Mode::Fast {
                bin_m: a.fast_bin.unwrap_or(g.cell_size_m),
            }
        },
        with_scalar,
    };
    anyhow::ensure!(
        (1..=MAX_FIT_SAMPLES).contains(&a.fit_max_samples),
        "--fit-max-samples {}: expected 1 to {MAX_FIT_SAMPLES} (each evaluation factors a dense matrix of that size)",
        a.fit_max_samples
    );
    if a.fit {
        let fit = driftfleet_estimate::fit_hyperparameters(
            &samples,
            prior_mean,
            (cfg.kernel, cfg.noise_var),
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
        cfg.noise_var = fit.noise_var;
    }
    let mut gp = Gp::new(g, field.water().to_vec(), cfg).map_err(by_flag)?;
    let pb = indicatif::ProgressBar::new_spinner().with_message(format!(
        "assimilating {} samples ({})",
        samples.len(),
        if a.exact { "exact" } else { "fast" }
    ));
    pb.enable_steady_tick(std::time::Duration::from_millis(100));
    gp.add(&samples).map_err(|e| {
        pb.finish_and_clear();
        match e {
            // Name the sample by its file line, as validation does.
            GpError::NotPositiveDefinite { sample, noise_var, .. } => {
                let row = report.kept_rows[sample];
                anyhow::anyhow!(
                    "{}, line {}: sample row {row} is too close to earlier samples for the noise variance {noise_var:e} (the covariance is not positive definite); raise --noise-var",
                    a.samples.display(),
                    lines[row],
                )
            }
            e => anyhow::Error::new(e).context(format!("assimilating {}", a.samples.display())),
        }
    })?;
    let post = gp.posterior();
    pb.finish_and_clear();
    ensure_parent(&a.out)?;
    driftfleet_formats::posterior_csv::write(&a.out, &post)?;
    println!(
        "wrote {}: {} water cells from {} samples ({} rows); skipped {} non-finite, {} outside the grid, {} on land",
        a.out.display(),
        post.water.iter().filter(|w| **w).count(),
        report.accepted,
        gp.rows(),
        report.not_finite,
        report.outside_grid,
        report.on_land
    );
    if let Some(plot) = &a.plot {
        let mean = post.mean_field();
        ensure_parent(plot)?;
        driftfleet_figures::mean_and_variance_png(plot, &mean, &post.variance, cfg.kernel.variance, &a.grid)?;
        println!("wrote {}", plot.display());
    }
    Ok(())
}
