//! The ocean core of driftfleet: regular grids, steady 2-D flow fields, the embedded
//! NorKyst-800m default set, synthetic fields, and particle advection (the planner's
//! deterministic predictions and the true drifter model with slip and diffusion).
//!
//! Everything here is pure and synchronous: no file or network I/O, no clock. Readers of
//! files (CSV, netCDF) live in `driftfleet-formats` and hand this crate plain arrays.
//!
//! Conventions (shared with OpenDrift's reference files): a grid has `cols` × `rows` square
//! cells of `cell_size_m`; cell (i, j) covers `[x0 + i·r, x0 + (i+1)·r] × [y0 + j·r, …]`,
//! its value sits at the centre, `i` grows with x (columns) and `j` with y (rows).
//! Arrays are row-major: index `j * cols + i`.

pub mod advect;
pub mod catalog;
pub mod drifter;
pub mod embedded;
mod error;
pub mod field;
pub mod geo;
pub mod grid;
pub mod packed;
pub mod synthetic;

pub use advect::{Advection, Collect, Scheme, Track, TrackEnd, TrackPoint, TrackSink, TrackState, Trajectory};
pub use drifter::DrifterPhysics;
pub use error::OceanError;
pub use field::{ComponentStats, FlowField, LandFill, PointStatus};
pub use geo::{GeoError, GeoFrame};
pub use grid::{Grid, Point};
