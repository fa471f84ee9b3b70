//! An estimate as CF-1.8 netCDF (feature `netcdf`): what xarray and OpenDrift's generic
//! reader look for is there, the values are the posterior's to the bit, land is the fill
//! value, and a frame turns the components to east and north and adds latitude and
//! longitude. (OpenDrift itself reads it in python/tests_opendrift.)

use driftfleet_estimate::Posterior;
use driftfleet_formats::estimate_nc;
use driftfleet_ocean::{GeoFrame, Grid, Point};
use netcdf::AttributeValue;

fn posterior() -> Posterior {
    let grid = Grid::new(4, 3, 5.0, Point::new(10.0, -5.0)).unwrap();
    let n = grid.len();
    let mut water = vec![true; n];
    water[5] = false;
    Posterior {
        grid,
        water,
        mean_u: (0..n).map(|k| 0.01 * k as f64).collect(),
        mean_v: (0..n).map(|k| -0.02 * k as f64).collect(),
        mean_scalar: None,
        variance: (0..n).map(|k| 0.001 * (k + 1) as f64).collect(),
        samples: 7,
        rows: 9,
    }
}

fn text(f: &netcdf::File, var: Option<&str>, name: &str) -> String {
    let value = match var {
        Some(v) => f.variable(v).unwrap().attribute_value(name).unwrap().unwrap(),
        None => f.attribute(name).unwrap().value().unwrap(),
    };
    match value {
        AttributeValue::Str(s) => s,
        other => panic!("{name}: {other:?}"),
    }
}

fn values(f: &netcdf::File, name: &str) -> Vec<f64> {
    f.variable(name).unwrap().get_values::<f64, _>(..).unwrap()
}

#[test]
fn an_estimate_without_a_frame_is_cf_on_a_nominal_grid_mapping() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("est.nc");
    let post = posterior();
    estimate_nc::write(&path, &post, 1800.0, None).unwrap();
    let f = netcdf::open(&path).unwrap();
    assert_eq!(text(&f, None, "Conventions"), "CF-1.8");
    assert_eq!(values(&f, "x"), vec![12.5, 17.5, 22.5, 27.5]);
    assert_eq!(values(&f, "y"), vec![-2.5, 2.5, 7.5]);
    assert_eq!(text(&f, Some("x"), "standard_name"), "projection_x_coordinate");
    assert_eq!(values(&f, "time"), vec![1800.0]);
    assert_eq!(text(&f, Some("time"), "units"), estimate_nc::TIME_UNITS);
    assert_eq!(text(&f, Some("crs"), "grid_mapping_name"), "azimuthal_equidistant");
    assert!(text(&f, None, "proj4").starts_with("+proj=aeqd +lat_0=0 +lon_0=0"));
    let dims: Vec<String> = f
        .variable("x_sea_water_velocity")
        .unwrap()
        .dimensions()
        .iter()
        .map(|d| d.name())
        .collect();
    assert_eq!(dims, ["time", "y", "x"]);
    assert_eq!(text(&f, Some("x_sea_water_velocity"), "units"), "m s-1");
    assert_eq!(text(&f, Some("y_sea_water_velocity"), "grid_mapping"), "crs");
    let (u, v, sd) = (
        values(&f, "x_sea_water_velocity"),
        values(&f, "y_sea_water_velocity"),
        values(&f, "sea_water_velocity_standard_error"),
    );
    for k in 0..post.grid.len() {
        if post.water[k] {
            assert_eq!(u[k], post.mean_u[k]);
            assert_eq!(v[k], post.mean_v[k]);
            assert_eq!(sd[k], post.variance[k].sqrt());
        } else {
            assert!(
                u[k].is_nan() && v[k].is_nan() && sd[k].is_nan(),
                "land cell {k} is the fill value"
            );
        }
    }
    assert!(f.variable("lat").is_none(), "no frame, no latitude");
}

#[test]
fn a_frame_gives_east_north_components_and_each_cells_place() {
    let dir = tempfile::tempdir().unwrap();
    let post = posterior();
    let frame = GeoFrame::new(60.0, 5.0, 0.0).unwrap();
    let path = dir.path().join("framed.nc");
    estimate_nc::write(&path, &post, 0.0, Some(&frame)).unwrap();
    let f = netcdf::open(&path).unwrap();
    assert!(f.variable("x_sea_water_velocity").is_none());
    let east = values(&f, "eastward_sea_water_velocity");
    assert_eq!(east[1], post.mean_u[1], "an unrotated frame's x is east");
    assert_eq!(text(&f, Some("eastward_sea_water_velocity"), "coordinates"), "lat lon");
    assert!(text(&f, None, "proj4").contains("+lat_0=60 +lon_0=5"));
    let (lat, lon) = (values(&f, "lat"), values(&f, "lon"));
    let (want_lat, want_lon) = frame.geographic(post.grid.cell_centre(2, 1));
    let k = post.grid.index(2, 1);
    assert_eq!((lat[k], lon[k]), (want_lat, want_lon));

    // A rotated frame's x and y are not the projection's: no grid mapping claims they are.
    let turned = GeoFrame::new(60.0, 5.0, 30.0).unwrap();
    let path = dir.path().join("turned.nc");
    estimate_nc::write(&path, &post, 0.0, Some(&turned)).unwrap();
    let f = netcdf::open(&path).unwrap();
    assert!(f.variable("crs").is_none());
    assert!(f.variable("x").unwrap().attribute("standard_name").is_none());
    let (east, north) = (
        values(&f, "eastward_sea_water_velocity"),
        values(&f, "northward_sea_water_velocity"),
    );
    let want = turned.east_north_mps(post.mean_u[3], post.mean_v[3]);
    assert_eq!((east[3], north[3]), want);
}

#[test]
fn an_unwritable_path_is_an_error_naming_it() {
    let e = estimate_nc::write(std::path::Path::new("/no/such/dir/est.nc"), &posterior(), 0.0, None).unwrap_err();
    assert!(e.to_string().contains("/no/such/dir/est.nc"), "{e}");
}
