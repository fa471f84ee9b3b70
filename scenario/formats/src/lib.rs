//! The files driftfleet reads and writes, and nothing else: flow fields as CSV
//! (`i,j,x_m,y_m,u_mps,v_mps`), seeds (`id,x_m,y_m`), trajectories
//! (`id,t_seconds,x_m,y_m,inside`, OpenDrift's reference layout), real drifters' tracks
//! (`t,lat,lon[,accuracy_m]`) and, behind the
//! `netcdf` feature, CF/ROMS netCDF surface currents and CF trajectory files (OpenDrift's
//! output) as tracks, and estimates as CF-1.8 netCDF (`estimate_nc`). Every error names the file and the
//! line, field or variable. Samples (`x_m,y_m,u_mps,v_mps[,scalar]`) and posteriors
//! (`i,j,x_m,y_m,u_mean,v_mean,variance`) too, and a finished run's folder (`run`: summary,
//! metrics, delivered samples, drifters, links, bus report), written and read through
//! one set of types.

#[cfg(feature = "netcdf")]
mod cf;
mod error;
#[cfg(feature = "netcdf")]
pub mod estimate_nc;
pub mod field_csv;
pub mod posterior_csv;
#[cfg(feature = "netcdf")]
pub mod roms;
pub mod run;
pub mod samples_csv;
pub mod seeds_csv;
pub mod track_csv;
pub mod trajectory_csv;
#[cfg(feature = "netcdf")]
pub mod trajectory_nc;

pub use error::FormatError;
