use thiserror::Error;

/// Everything that can be wrong with a grid, a field or an advection request.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum OceanError {
    #[error("invalid grid: {0}")]
    Grid(String),
    #[error("field array `{name}` has {got} values, expected {expected} ({cols} columns × {rows} rows)")]
    ArrayLength {
        name: &'static str,
        got: usize,
        expected: usize,
        cols: usize,
        rows: usize,
    },
    #[error(
        "field value `{name}` at cell (i={i}, j={j}) is {value}, expected a finite velocity in m/s on a water cell"
    )]
    NonFinite {
        name: &'static str,
        i: usize,
        j: usize,
        value: f64,
    },
    /// A parameter of advection, the drifter model or a synthetic field out of range.
    #[error("invalid setting `{name}` = {value}: expected {expected}")]
    Setting {
        name: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("unknown field `{spec}`: {reason}")]
    UnknownField { spec: String, reason: String },
    #[error("packed field set is corrupt: {0}")]
    Packed(String),
}
