//! What CF netCDF readers share: error context, attributes read as numbers or text, and CF
//! time coordinates ("UNIT since DATE") as seconds since the Unix epoch.

use std::path::Path;

use netcdf::{AttributeValue, Variable};

use crate::FormatError;

/// Opens a netCDF file, saying which when it is missing or not netCDF.
pub(crate) fn open(path: &Path) -> Result<netcdf::File, FormatError> {
    if !path.exists() {
        return Err(FormatError::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file"),
        ));
    }
    netcdf::open(path).map_err(|e| nc_err(path, "not a readable netCDF file", e))
}

pub(crate) fn nc_err(path: &Path, what: impl std::fmt::Display, e: netcdf::Error) -> FormatError {
    FormatError::content(path, format!("{what}: {e}"))
}

pub(crate) fn attr_f64(var: &Variable<'_>, name: &str) -> Option<f64> {
    match var.attribute_value(name)?.ok()? {
        AttributeValue::Double(x) => Some(x),
        AttributeValue::Float(x) => Some(x as f64),
        AttributeValue::Short(x) => Some(x as f64),
        AttributeValue::Int(x) => Some(x as f64),
        AttributeValue::Doubles(x) => x.first().copied(),
        AttributeValue::Floats(x) => x.first().map(|&v| v as f64),
        AttributeValue::Shorts(x) => x.first().map(|&v| v as f64),
        _ => None,
    }
}

pub(crate) fn attr_str(var: &Variable<'_>, name: &str) -> Option<String> {
    match var.attribute_value(name)?.ok()? {
        AttributeValue::Str(s) => Some(s),
        _ => None,
    }
}

/// A CF time variable's values as seconds since 1970-01-01T00:00:00Z: its `units` must be
/// `seconds|minutes|hours|days since YYYY-MM-DD[ HH:MM[:SS]][Z]` (the Gregorian calendar,
/// UTC, as OpenDrift and NorKyst write them).
pub(crate) fn unix_times(path: &Path, var: &Variable<'_>) -> Result<Vec<f64>, FormatError> {
    let name = var.name();
    let units = attr_str(var, "units").ok_or_else(|| {
        FormatError::content(
            path,
            format!("`{name}` has no units; expected e.g. \"seconds since 1970-01-01 00:00:00\""),
        )
    })?;
    let (scale_s, reference) = cf_time_unit(&units).ok_or_else(|| {
        FormatError::content(
            path,
            format!("`{name}` has units {units:?}; expected \"seconds|minutes|hours|days since YYYY-MM-DD hh:mm:ss\""),
        )
    })?;
    let values: Vec<f64> = var
        .get_values(..)
        .map_err(|e| nc_err(path, format!("reading `{name}`"), e))?;
    Ok(values.into_iter().map(|t| reference + t * scale_s).collect())
}

/// The length of a CF time unit in seconds and its reference instant (Unix seconds).
fn cf_time_unit(units: &str) -> Option<(f64, f64)> {
    let (unit, date) = units.trim().split_once(" since ")?;
    let scale_s = match unit.trim() {
        "seconds" | "second" | "s" | "sec" => 1.0,
        "minutes" | "minute" | "min" => 60.0,
        "hours" | "hour" | "h" => 3600.0,
        "days" | "day" | "d" => 86_400.0,
        _ => return None,
    };
    let date = date
        .trim()
        .trim_end_matches('Z')
        .trim_end_matches(" UTC")
        .replace('T', " ");
    let reference = ["%Y-%m-%d %H:%M:%S%.f", "%Y-%m-%d %H:%M"]
        .iter()
        .find_map(|f| chrono::NaiveDateTime::parse_from_str(&date, f).ok())
        .or_else(|| {
            chrono::NaiveDate::parse_from_str(&date, "%Y-%m-%d")
                .ok()?
                .and_hms_opt(0, 0, 0)
        })?;
    Some((scale_s, reference.and_utc().timestamp_millis() as f64 / 1000.0))
}

#[cfg(test)]
mod tests {
    use super::cf_time_unit;

    #[test]
    fn cf_time_units_read_as_unix_seconds() {
        assert_eq!(cf_time_unit("seconds since 1970-01-01 00:00:00"), Some((1.0, 0.0)));
        assert_eq!(cf_time_unit("hours since 2015-11-16"), Some((3600.0, 1_447_632_000.0)));
        assert_eq!(
            cf_time_unit("days since 2000-02-29T01:00:00Z"),
            Some((86_400.0, 951_786_000.0))
        );
        assert_eq!(
            cf_time_unit("seconds since 2015-11-16 00:00"),
            Some((1.0, 1_447_632_000.0))
        );
        assert_eq!(cf_time_unit("fortnights since 1970-01-01"), None);
        assert_eq!(cf_time_unit("seconds since the start"), None);
    }
}
