//! An estimate of the flow (the posterior of one update) as CF-1.8 netCDF, laid out so
//! that xarray and OpenDrift's `reader_netCDF_CF_generic` open it as they are: `x(x)`,
//! `y(y)` cell centres in metres (`projection_x_coordinate`, `projection_y_coordinate`) on an
//! azimuthal equidistant grid mapping about the local frame's origin (the frame driftfleet
//! computes in, `driftfleet_ocean::geo`), one `time`, the posterior mean and its standard
//! deviation per component, land as the fill value.
//!
//! Without a frame the grid mapping sits at 0° N 0° E: a nominal place, so that tools that
//! move particles on the Earth (OpenDrift moves them along WGS84 geodesics) can, and at
//! the equator a grid-aligned velocity is east and north to 1e-8 rad across a few km.
//! With a frame the components are `eastward_`/`northward_sea_water_velocity`, and
//! `lat(y, x)`, `lon(y, x)` give each cell's place; a rotated frame's x and y are not
//! the projection's, so its file has no grid mapping and the coordinates say so.

use std::path::Path;

use driftfleet_estimate::Posterior;
use driftfleet_ocean::{FlowField, GeoFrame, Point};

use crate::FormatError;
use crate::cf::nc_err;

/// The time axis' units: driftfleet's clock counts seconds from the mission's start and
/// has no calendar date, so the mission's start is written as the Unix epoch.
pub const TIME_UNITS: &str = "seconds since 1970-01-01 00:00:00";

/// Writes `post`, the estimate at mission time `t_s`, to `path`.
pub fn write(path: &Path, post: &Posterior, t_s: f64, frame: Option<&GeoFrame>) -> Result<(), FormatError> {
    let err = |what: &str, e: netcdf::Error| nc_err(path, what, e);
    let g = post.grid;
    let mut f = netcdf::create(path).map_err(|e| err("creating the file", e))?;
    f.add_attribute("Conventions", "CF-1.8")
        .map_err(|e| err("attribute", e))?;
    f.add_attribute("title", "driftfleet estimate of the surface current (GP posterior)")
        .map_err(|e| err("attribute", e))?;
    f.add_attribute(
        "source",
        format!(
            "driftfleet {}: Gaussian-process posterior from {} samples ({} observation rows)",
            env!("CARGO_PKG_VERSION"),
            post.samples,
            post.rows
        )
        .as_str(),
    )
    .map_err(|e| err("attribute", e))?;
    for (name, len) in [("time", 1), ("y", g.rows), ("x", g.cols)] {
        f.add_dimension(name, len).map_err(|e| err("dimension", e))?;
    }
    let rotated = frame.is_some_and(|fr| fr.rotation_deg != 0.0);
    let origin = frame.map_or((0.0, 0.0), |fr| (fr.origin_lat_deg, fr.origin_lon_deg));
    if !rotated {
        let mut crs = f.add_variable::<i32>("crs", &[]).map_err(|e| err("variable crs", e))?;
        crs.put_attribute("grid_mapping_name", "azimuthal_equidistant")
            .map_err(|e| err("crs", e))?;
        crs.put_attribute("latitude_of_projection_origin", origin.0)
            .map_err(|e| err("crs", e))?;
        crs.put_attribute("longitude_of_projection_origin", origin.1)
            .map_err(|e| err("crs", e))?;
        crs.put_attribute("false_easting", 0.0).map_err(|e| err("crs", e))?;
        crs.put_attribute("false_northing", 0.0).map_err(|e| err("crs", e))?;
        crs.put_attribute("semi_major_axis", 6_378_137.0)
            .map_err(|e| err("crs", e))?;
        crs.put_attribute("inverse_flattening", 298.257_223_563)
            .map_err(|e| err("crs", e))?;
        let proj4 = format!(
            "+proj=aeqd +lat_0={} +lon_0={} +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs",
            origin.0, origin.1
        );
        crs.put_attribute("proj4", proj4.as_str()).map_err(|e| err("crs", e))?;
        crs.put_value(0i32, ..).map_err(|e| err("crs", e))?;
        drop(crs);
        f.add_attribute("proj4", proj4.as_str())
            .map_err(|e| err("attribute", e))?;
    }
    {
        let mut t = f
            .add_variable::<f64>("time", &["time"])
            .map_err(|e| err("variable time", e))?;
        t.put_attribute("standard_name", "time").map_err(|e| err("time", e))?;
        t.put_attribute("units", TIME_UNITS).map_err(|e| err("time", e))?;
        t.put_attribute("calendar", "standard").map_err(|e| err("time", e))?;
        t.put_attribute("comment", "mission time of the update: the mission starts at the epoch")
            .map_err(|e| err("time", e))?;
        t.put_values(&[t_s], ..).map_err(|e| err("time", e))?;
    }
    for (name, axis, centres) in [("x", "X", g.centres_x_m()), ("y", "Y", g.centres_y_m())] {
        let mut v = f.add_variable::<f64>(name, &[name]).map_err(|e| err("coordinate", e))?;
        if rotated {
            v.put_attribute(
                "long_name",
                format!("{name} of the survey's local frame (rotated from east)").as_str(),
            )
            .map_err(|e| err(name, e))?;
        } else {
            v.put_attribute("standard_name", format!("projection_{name}_coordinate").as_str())
                .map_err(|e| err(name, e))?;
        }
        v.put_attribute("units", "m").map_err(|e| err(name, e))?;
        v.put_attribute("axis", axis).map_err(|e| err(name, e))?;
        v.put_values(&centres, ..).map_err(|e| err(name, e))?;
    }
    let mut names = ["x_sea_water_velocity", "y_sea_water_velocity"];
    let (mut u, mut v) = (post.mean_u.clone(), post.mean_v.clone());
    if let Some(fr) = frame {
        names = ["eastward_sea_water_velocity", "northward_sea_water_velocity"];
        for k in 0..g.len() {
            (u[k], v[k]) = fr.east_north_mps(post.mean_u[k], post.mean_v[k]);
        }
        let mut lat = vec![0.0; g.len()];
        let mut lon = vec![0.0; g.len()];
        for k in 0..g.len() {
            let (i, j) = g.cell(k);
            let c: Point = g.cell_centre(i, j);
            (lat[k], lon[k]) = fr.geographic(c);
        }
        for (name, std, units, values) in [
            ("lat", "latitude", "degrees_north", &lat),
            ("lon", "longitude", "degrees_east", &lon),
        ] {
            let mut var = f.add_variable::<f64>(name, &["y", "x"]).map_err(|e| err(name, e))?;
            var.put_attribute("standard_name", std).map_err(|e| err(name, e))?;
            var.put_attribute("units", units).map_err(|e| err(name, e))?;
            var.put_values(values, ..).map_err(|e| err(name, e))?;
        }
    }
    let sd: Vec<f64> = post.variance.iter().map(|v| v.max(0.0).sqrt()).collect();
    // (variable, CF standard name, long name, values): the two components, then their
    // standard deviation (the GP's variance is shared by both), which has no standard name.
    let sd_name = "posterior standard deviation of each velocity component (the GP's variance is shared by both)";
    for (var_name, standard_name, long_name, values) in [
        (names[0], Some(names[0]), None, &u),
        (names[1], Some(names[1]), None, &v),
        ("sea_water_velocity_standard_error", None, Some(sd_name), &sd),
    ] {
        let mut var = f
            .add_variable::<f64>(var_name, &["time", "y", "x"])
            .map_err(|e| err(var_name, e))?;
        var.set_fill_value(f64::NAN).map_err(|e| err(var_name, e))?;
        for (attr, text) in [("standard_name", standard_name), ("long_name", long_name)] {
            if let Some(text) = text {
                var.put_attribute(attr, text).map_err(|e| err(var_name, e))?;
            }
        }
        var.put_attribute("units", "m s-1").map_err(|e| err(var_name, e))?;
        if frame.is_some() {
            var.put_attribute("coordinates", "lat lon")
                .map_err(|e| err(var_name, e))?;
        }
        if !rotated {
            var.put_attribute("grid_mapping", "crs").map_err(|e| err(var_name, e))?;
        }
        var.put_values(&FlowField::nan_on_land(values, &post.water), ..)
            .map_err(|e| err(var_name, e))?;
    }
    Ok(())
}
