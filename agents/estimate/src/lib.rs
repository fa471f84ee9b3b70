//! Gaussian-process assimilation on the survey grid (SPEC §5): the posterior mean of u, v
//! (and a scalar I when configured) and the shared posterior variance at every water
//! cell, from every sample received so far, each with its own noise variance.
//!
//! The engine holds the Cholesky factor of K + D over its observation rows and the
//! whitened cross-covariance to the cells it predicts, so that adding a batch of k
//! samples costs O(k·n·cells) instead of a refactorisation, and the posterior is a
//! matrix–vector product. [`Gp`] runs it in one of two modes:
//!
//! * [`Mode::Exact`]: one engine over every water cell and every sample (bit-identical
//!   positions within a batch merged by inverse-variance weights, which is exact). Correct
//!   to rounding; the reference.
//! * [`Mode::Tiled`]: one engine per tile over the samples within a halo of it. Not exact;
//!   its error against exact is measured in `docs/assimilation.md`.
//!
//! Pure computation: no I/O, no clock.

mod engine;
pub mod fit;
mod gp;
mod kernel;
pub mod mission_like;
mod sample;

pub use engine::{GpConfig, GpError, Mode, Posterior, PriorMean};
pub use fit::{FitResult, fit_hyperparameters};
pub use gp::Gp;
pub use kernel::SquaredExponential;
pub use sample::{
    DrifterSample, Fix, FixSampler, NoiseModel, RejectPolicy, Sample, SampleError, SampleReport,
    flow_samples_from_fixes, validate_samples,
};
