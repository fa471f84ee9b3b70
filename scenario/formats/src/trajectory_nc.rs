//! A drifter's track from a CF trajectory netCDF file, the layout OpenDrift writes
//! (`featureType = "trajectory"`, the multidimensional array representation): `time(time)`
//! in "UNIT since DATE", `lon(trajectory, time)` and `lat(trajectory, time)` in degrees,
//! masked (the variable's `_FillValue`, or netCDF's default fill) before an element is
//! seeded and after it is deactivated. One trajectory of the file becomes one track;
//! its masked steps are left out, as a receiver without a fix sends nothing.

use std::path::Path;

use driftfleet_wire::{ExternalFix, FixTime};
use netcdf::Variable;

use crate::FormatError;
use crate::cf::{attr_f64, nc_err, unix_times};

/// netCDF's default fill values for float and double (NC_FILL_FLOAT, NC_FILL_DOUBLE):
/// what a masked value holds when the variable names no `_FillValue`.
const NC_FILL_FLOAT: f64 = 9.969_209_968_386_869e36;

/// Reads trajectory `trajectory` (0-based, in file order) of `path`; a file of one
/// trajectory needs no choice.
pub fn read(path: &Path, trajectory: Option<usize>) -> Result<Vec<ExternalFix>, FormatError> {
    let file = crate::cf::open(path)?;
    let var = |name: &str| {
        file.variable(name).ok_or_else(|| {
            FormatError::content(
                path,
                format!("no variable `{name}`: expected a CF trajectory file with time(time), lon(trajectory, time), lat(trajectory, time), as OpenDrift writes"),
            )
        })
    };
    let (time, lon, lat) = (var("time")?, var("lon")?, var("lat")?);
    let times = unix_times(path, &time)?;
    let time_dim = match time.dimensions() {
        [d] => d.name(),
        _ => return Err(FormatError::content(path, "`time` must have one dimension")),
    };
    let dims: Vec<(String, usize)> = lon.dimensions().iter().map(|d| (d.name(), d.len())).collect();
    let lat_dims: Vec<(String, usize)> = lat.dimensions().iter().map(|d| (d.name(), d.len())).collect();
    if dims != lat_dims {
        return Err(FormatError::content(
            path,
            format!("`lon` has dimensions {dims:?} but `lat` has {lat_dims:?}"),
        ));
    }
    // OpenDrift writes (trajectory, time); a (time, trajectory) file is read the same way.
    let (time_first, n_traj) = match dims.as_slice() {
        [(_, n), (b, _)] if *b == time_dim => (false, *n),
        [(a, _), (_, n)] if *a == time_dim => (true, *n),
        [(a, _)] if *a == time_dim => (false, 1),
        _ => {
            return Err(FormatError::content(
                path,
                format!("`lon` has dimensions {dims:?}; expected (trajectory, {time_dim})"),
            ));
        }
    };
    let k = match trajectory {
        Some(k) if k < n_traj => k,
        Some(k) => {
            return Err(FormatError::content(
                path,
                format!("trajectory {k} is not in the file: it holds {n_traj} (0..{n_traj})"),
            ));
        }
        None if n_traj == 1 => 0,
        None => {
            return Err(FormatError::content(
                path,
                format!("the file holds {n_traj} trajectories; choose one as FILE#K, K in 0..{n_traj}"),
            ));
        }
    };
    let row = |v: &Variable<'_>| -> Result<Vec<f64>, FormatError> {
        let values = match (dims.len(), time_first) {
            (1, _) => v.get_values::<f64, _>(..),
            (_, false) => v.get_values::<f64, _>((k, ..)),
            (_, true) => v.get_values::<f64, _>((.., k)),
        }
        .map_err(|e| nc_err(path, format!("reading `{}`", v.name()), e))?;
        let fill = attr_f64(v, "_FillValue");
        let scale = attr_f64(v, "scale_factor").unwrap_or(1.0);
        let offset = attr_f64(v, "add_offset").unwrap_or(0.0);
        Ok(values
            .into_iter()
            .map(|x| {
                let masked = !x.is_finite() || Some(x) == fill || (fill.is_none() && (x - NC_FILL_FLOAT).abs() < 1e30);
                if masked { f64::NAN } else { x * scale + offset }
            })
            .collect())
    };
    let (lons, lats) = (row(&lon)?, row(&lat)?);
    if lons.len() != times.len() {
        return Err(FormatError::content(
            path,
            format!("`lon` has {} steps but `time` has {}", lons.len(), times.len()),
        ));
    }
    Ok(times
        .iter()
        .zip(lons.iter().zip(&lats))
        .filter(|(_, (lon, lat))| lon.is_finite() && lat.is_finite())
        .map(|(&t, (&lon, &lat))| ExternalFix {
            time: FixTime::UnixS(t),
            lat,
            lon,
            accuracy_m: None,
            scalars: Default::default(),
        })
        .collect())
}
