//! Gaussian-process assimilation on the survey grid (SPEC §5): the posterior mean of u, v
//! (and a scalar I when configured) and the shared posterior variance at every water
//! cell, from every sample received so far, each with its own noise variance.
//!
//! [`Gp`] runs in one of two modes:
//!
//! * [`Mode::Spectral`] (the default): the reduced-rank Hilbert-space GP on a cosine basis
//!   of the padded grid (`basis`), whose sufficient statistics ([`Information`]) are exact
//!   sums that add across batches and vehicles, and whose posterior over the weights is
//!   rebuilt from them or updated by Woodbury (`spectral`). Within a measured bound of
//!   exact (`docs/assimilation.md`).
//! * [`Mode::Exact`]: the Cholesky factor of K + D over every observation row, grown by
//!   appending rows, and the whitened covariance to every water cell (`engine`). Correct to
//!   rounding; the reference.
//!
//! A sample is a point reading or a drifter's displacement over a window, an observation of
//! the mean flow along its path (both modes). Kernels: SE (the paper's) and Matérn 3/2 and
//! 5/2, by value and by spectral density (`kernel`).
//!
//! Pure computation: no I/O, no clock.

mod basis;
mod engine;
pub mod fit;
mod fixed;
mod gp;
mod information;
mod kernel;
pub mod mission_like;
mod sample;
mod spectral;
mod square;

pub use basis::{Basis, BasisId, Resolution};
pub use engine::{GpConfig, GpError, Mode, Posterior, PriorMean};
pub use fit::{
    FitResult, KernelFit, SpectralLikelihood, fit_hyperparameters, fit_kernel, negative_log_likelihood_own_noise,
};
pub use gp::Gp;
pub use information::{Information, MAX_PRECISION, Statistics};
pub use kernel::{Family, Kernel};
pub use sample::{
    DrifterSample, Fix, FixSampler, NoiseModel, RejectPolicy, Sample, SampleError, SampleReport, SampleWindow,
    flow_samples_from_fixes, validate_samples,
};
