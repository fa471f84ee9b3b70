//! Gaussian-process assimilation on the survey grid (SPEC §5): the posterior mean of u, v
//! (and a scalar I when configured) and the shared posterior variance at every water
//! cell, from every sample received so far.
//!
//! One engine, [`Gp`], holds the Cholesky factor of K + D over its observation rows and
//! the whitened cross-covariance to every water cell, so that adding a batch of k samples
//! costs O(k·n·cells) instead of a refactorisation, and the posterior at all cells is a
//! matrix–vector product. Two modes feed it:
//!
//! * [`Mode::Exact`]: every sample is a row (bit-identical positions within a batch are
//!   merged, which is exact: n repeats with noise σn² are one observation of their mean with
//!   noise σn²/n). Correct to rounding; the reference.
//! * [`Mode::Fast`]: samples in the same sub-cell bin of a batch are merged at their
//!   centroid (value mean, noise σn²/n). Not exact; its error against exact is measured in
//!   `docs/assimilation.md`.
//!
//! Pure computation: no I/O, no clock.

mod engine;
pub mod fit;
mod kernel;
pub mod mission_like;
mod sample;

pub use engine::{Gp, GpConfig, GpError, Mode, Posterior, PriorMean};
pub use fit::{FitResult, fit_hyperparameters};
pub use kernel::SquaredExponential;
pub use sample::{
    DrifterSample, Fix, NoiseModel, RejectPolicy, Sample, SampleError, SampleReport, flow_samples_from_fixes,
    validate_samples,
};
