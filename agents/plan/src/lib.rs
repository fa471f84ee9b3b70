//! Everything the ASV decides (SPEC §6–§8), as pure deterministic functions: the reward
//! map, value iteration on the 8-connected grid and the paths it gives, drifter deployment
//! proposals (likelihood, rejection sampling, non-maximum suppression, trajectory scores),
//! the deploy-or-sample decision, and the baselines (lawnmower, start manoeuvre).
//!
//! Cells are `(i, j)` grid indices; a path is the list of cells entered, in order. Every
//! random choice takes an RNG from the caller.

pub mod decision;
pub mod proposals;
pub mod reward;
pub mod routes;
pub mod value_iteration;
pub mod visit;

pub use value_iteration::{Cell, ValueIteration, ViParams};
pub use visit::{ExactDrop, PosteriorCovariance, VarianceDrop, VisitModel};
