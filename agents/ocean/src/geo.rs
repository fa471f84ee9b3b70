//! Pinning the run's local metric frame to the Earth: where its (0, 0) is on WGS84 and
//! how far its x axis is turned from east. Real drifters report latitude and longitude;
//! everything inside the run is in metres of the local frame.
//!
//! The local frame is the azimuthal equidistant projection about the origin (GeographicLib's
//! `AzimuthalEquidistant`), computed with the geodesic of the WGS84 ellipsoid
//! (geographiclib-rs, Karney's algorithms, accurate to 15 nm by GeographicLib's account):
//! a point's distance and azimuth from the origin are its geodesic distance and azimuth. Distances between two
//! points away from the origin are off by the projection's scale, 1 + (s/R)²/6 across
//! the line to the origin at distance s: 4 × 10⁻⁹ (4 µm per km) at 1 km, 1 × 10⁻⁶ (1 mm
//! per km) at 15 km. Across the default region (775 m × 500 m) a distance is its geodesic
//! within a millimetre (tested; the formula says micrometres).

use geographiclib_rs::{DirectGeodesic, Geodesic, InverseGeodesic};
use thiserror::Error;

use crate::Point;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum GeoError {
    #[error("latitude {0}° is not a latitude: expected a finite number in [-90, 90]")]
    Latitude(f64),
    #[error("longitude {0}° is not a longitude: expected a finite number in [-180, 360]")]
    Longitude(f64),
    #[error("rotation {0}° is not an angle: expected a finite number of degrees")]
    Rotation(f64),
    #[error("the origin at latitude {0}° is a pole, where east is not defined: expected |latitude| < 90")]
    Pole(f64),
}

/// The local frame on the Earth: its (0, 0) at `origin`, its x axis `rotation_deg`
/// anticlockwise from east (so y is `rotation_deg` anticlockwise from north).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GeoFrame {
    pub origin_lat_deg: f64,
    pub origin_lon_deg: f64,
    pub rotation_deg: f64,
}

/// Checks a latitude and longitude from outside (a GPS, a file).
pub fn check_lat_lon(lat_deg: f64, lon_deg: f64) -> Result<(), GeoError> {
    if !(lat_deg.is_finite() && (-90.0..=90.0).contains(&lat_deg)) {
        return Err(GeoError::Latitude(lat_deg));
    }
    if !(lon_deg.is_finite() && (-180.0..=360.0).contains(&lon_deg)) {
        return Err(GeoError::Longitude(lon_deg));
    }
    Ok(())
}

impl GeoFrame {
    pub fn new(origin_lat_deg: f64, origin_lon_deg: f64, rotation_deg: f64) -> Result<Self, GeoError> {
        check_lat_lon(origin_lat_deg, origin_lon_deg)?;
        if origin_lat_deg.abs() == 90.0 {
            return Err(GeoError::Pole(origin_lat_deg));
        }
        if !rotation_deg.is_finite() {
            return Err(GeoError::Rotation(rotation_deg));
        }
        Ok(Self {
            origin_lat_deg,
            origin_lon_deg,
            rotation_deg,
        })
    }

    /// East and north (m) of the origin → the local frame's x and y.
    fn local_from_east_north(&self, east_m: f64, north_m: f64) -> Point {
        let (s, c) = self.rotation_deg.to_radians().sin_cos();
        Point::new(c * east_m + s * north_m, -s * east_m + c * north_m)
    }

    fn east_north(&self, p: Point) -> (f64, f64) {
        let (s, c) = self.rotation_deg.to_radians().sin_cos();
        (c * p.x_m - s * p.y_m, s * p.x_m + c * p.y_m)
    }

    /// Where a WGS84 position is in the local frame (m).
    pub fn local(&self, lat_deg: f64, lon_deg: f64) -> Result<Point, GeoError> {
        check_lat_lon(lat_deg, lon_deg)?;
        let g = Geodesic::wgs84();
        let (s12, azi1, _azi2, _a12): (f64, f64, f64, f64) =
            g.inverse(self.origin_lat_deg, self.origin_lon_deg, lat_deg, lon_deg);
        let (sin, cos) = azi1.to_radians().sin_cos();
        Ok(self.local_from_east_north(s12 * sin, s12 * cos))
    }

    /// The WGS84 latitude and longitude (degrees, longitude in [-180, 180]) of a point of
    /// the local frame.
    pub fn geographic(&self, p: Point) -> (f64, f64) {
        let (east, north) = self.east_north(p);
        let s12 = east.hypot(north);
        let azi1 = east.atan2(north).to_degrees();
        Geodesic::wgs84().direct(self.origin_lat_deg, self.origin_lon_deg, azi1, s12)
    }

    /// Velocity components along the frame's axes → east and north.
    pub fn east_north_mps(&self, u_mps: f64, v_mps: f64) -> (f64, f64) {
        self.east_north(Point::new(u_mps, v_mps))
    }

    /// East and north velocity components → along the frame's axes.
    pub fn grid_mps(&self, east_mps: f64, north_mps: f64) -> (f64, f64) {
        let p = self.local_from_east_north(east_mps, north_mps);
        (p.x_m, p.y_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Known values from GeographicLib (pyproj's Geod, which is Karney's C library, and the
    // GeodSolve documentation's JFK → LHR example).
    const BERGEN: (f64, f64) = (60.4, 5.3);

    #[test]
    fn positions_land_where_geodesics_put_them() {
        let f = GeoFrame::new(BERGEN.0, BERGEN.1, 0.0).unwrap();
        // 500 m at azimuth 30° (GeodSolve: 60.403886264855906 N, 5.304535685559735 E).
        let p = f.local(60.403886264855906, 5.304535685559735).unwrap();
        assert!((p.x_m - 250.0).abs() < 1e-6, "{p:?}");
        assert!((p.y_m - 433.01270189221935).abs() < 1e-6, "{p:?}");
        // 1000 m due north.
        let p = f.local(60.40897511912532, 5.3).unwrap();
        assert!(p.x_m.abs() < 1e-9 && (p.y_m - 1000.0).abs() < 1e-6, "{p:?}");
        // 783.700001 m at azimuth 44.691291894° to (60.405 N, 5.31 E).
        let p = f.local(60.405, 5.31).unwrap();
        let az = 44.69129189451674_f64.to_radians();
        assert!((p.x_m - 783.7000014316599 * az.sin()).abs() < 1e-6, "{p:?}");
        assert!((p.y_m - 783.7000014316599 * az.cos()).abs() < 1e-6, "{p:?}");
        // A long one: JFK (40.6 N, 73.8 W) to LHR (51.6 N, 0.5 W) is 5,551,759.400 m at
        // azimuth 51.198882845°.
        let jfk = GeoFrame::new(40.6, -73.8, 0.0).unwrap();
        let p = jfk.local(51.6, -0.5).unwrap();
        assert!((p.x_m.hypot(p.y_m) - 5_551_759.400_318_678_5).abs() < 1e-4, "{p:?}");
        assert!((p.x_m.atan2(p.y_m).to_degrees() - 51.19888284557983).abs() < 1e-9);
    }

    #[test]
    fn a_rotated_frame_turns_positions_and_velocities_alike() {
        let f = GeoFrame::new(BERGEN.0, BERGEN.1, 90.0).unwrap();
        // x is north, y is west: 1000 m north is x = 1000.
        let p = f.local(60.40897511912532, 5.3).unwrap();
        assert!((p.x_m - 1000.0).abs() < 1e-6 && p.y_m.abs() < 1e-6, "{p:?}");
        let (u, v) = f.grid_mps(0.0, 0.3);
        assert!((u - 0.3).abs() < 1e-15 && v.abs() < 1e-15);
        let (e, n) = f.east_north_mps(u, v);
        assert!(e.abs() < 1e-15 && (n - 0.3).abs() < 1e-15);
    }

    #[test]
    fn round_trips_are_within_a_micrometre_over_the_region_and_beyond() {
        for rot in [0.0, 24.7, -65.3] {
            let f = GeoFrame::new(BERGEN.0, BERGEN.1, rot).unwrap();
            for (x, y) in [(0.0, 0.0), (775.0, 500.0), (-3.0, 12_000.0), (15_000.0, -15_000.0)] {
                let (lat, lon) = f.geographic(Point::new(x, y));
                let q = f.local(lat, lon).unwrap();
                assert!(
                    (q.x_m - x).abs() < 1e-6 && (q.y_m - y).abs() < 1e-6,
                    "{rot}: {x},{y} -> {q:?}"
                );
            }
        }
    }

    #[test]
    fn distances_across_the_default_region_are_geodesic_within_a_millimetre() {
        // The projection's scale error, between points away from the origin: the default
        // region's diagonals (775 m × 500 m), and a 1.4 km chord 0.7 km out (3 µm by the
        // formula (s/R)²/6 · length).
        let f = GeoFrame::new(BERGEN.0, BERGEN.1, 24.7).unwrap();
        let g = Geodesic::wgs84();
        let mut worst: f64 = 0.0;
        for (a, b) in [
            ((0.0, 0.0), (775.0, 500.0)),
            ((775.0, 0.0), (0.0, 500.0)),
            ((1000.0, 0.0), (0.0, 1000.0)),
        ] {
            let (pa, pb) = (Point::new(a.0, a.1), Point::new(b.0, b.1));
            let ((la, oa), (lb, ob)) = (f.geographic(pa), f.geographic(pb));
            let s: f64 = g.inverse(la, oa, lb, ob);
            let err = (s - pa.distance_m(pb)).abs();
            assert!(err < 1e-3, "{a:?}–{b:?}: {err} m");
            worst = worst.max(err);
        }
        assert!(worst > 0.0, "a projection has some scale error");
    }

    #[test]
    fn impossible_coordinates_are_named() {
        let f = GeoFrame::new(BERGEN.0, BERGEN.1, 0.0).unwrap();
        for (lat, lon, what) in [
            (91.0, 5.0, "latitude 91"),
            (f64::NAN, 5.0, "latitude NaN"),
            (60.0, 400.0, "longitude 400"),
            (60.0, f64::INFINITY, "longitude inf"),
        ] {
            let e = f.local(lat, lon).unwrap_err().to_string();
            assert!(e.contains(what), "{e}");
        }
        assert!(GeoFrame::new(90.0, 0.0, 0.0).unwrap_err().to_string().contains("pole"));
        assert!(GeoFrame::new(60.0, 5.0, f64::NAN).is_err());
    }
}
