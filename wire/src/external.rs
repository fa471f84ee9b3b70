//! The plain-JSON messages between a run and devices outside it: a real drifter's fix, the
//! order to put a drifter in the water, a realtime clock's epoch. docs/real-drifters.md
//! documents them for people writing a device's side.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// A fix as a peer publishes it on `driftfleet/v1/{run}/drifter/{id}/fix` (JSON, not
/// framed: the key names the version and the run).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ExternalFix {
    /// UTC: an RFC 3339 string (`"2026-12-15T10:00:05Z"`, `"…+01:00"`) or seconds since
    /// 1970-01-01T00:00:00Z.
    pub time: FixTime,
    /// WGS84 degrees.
    pub lat: f64,
    pub lon: f64,
    /// Horizontal accuracy (m): the 1-σ radial error (DRMS) the receiver reports; each
    /// axis then has σ = accuracy / √2. Left out: the noise model's σ̂_gps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accuracy_m: Option<f64>,
    /// Other measurements at the fix (e.g. `"temperature_c": 7.9`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub scalars: BTreeMap<String, f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(untagged)]
pub enum FixTime {
    UnixS(f64),
    Rfc3339(String),
}

impl FixTime {
    /// Seconds since the Unix epoch; the error says what the time was instead.
    pub fn unix_s(&self) -> Result<f64, String> {
        match self {
            FixTime::UnixS(s) if s.is_finite() => Ok(*s),
            FixTime::UnixS(s) => Err(s.to_string()),
            FixTime::Rfc3339(text) => chrono::DateTime::parse_from_rfc3339(text)
                .map(|t| t.timestamp() as f64 + t.timestamp_subsec_nanos() as f64 * 1e-9)
                .map_err(|e| format!("`{text}`: {e}")),
        }
    }
}

/// The order to put a real drifter in the water, for the crew or a release mechanism:
/// JSON on `driftfleet/v1/{run}/drifter/{id}/deploy`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct DeployOrder {
    pub drifter: u32,
    /// When the ASV reached the spot (mission seconds, and UTC when the run has an epoch).
    pub t_s: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time: Option<String>,
    pub lat: f64,
    pub lon: f64,
    /// The spot in the run's local frame (m).
    pub x_m: f64,
    pub y_m: f64,
}

/// What a realtime clock serves on `…/clock/epoch` (JSON): mission time t is
/// (UTC − `epoch_unix_s`) × `speed`. A replayed track stamps its fixes by it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct EpochInfo {
    pub epoch_unix_s: f64,
    pub speed: f64,
    /// The same instant in RFC 3339.
    pub epoch: String,
}

/// RFC 3339 UTC with milliseconds.
pub fn rfc3339(unix_s: f64) -> String {
    let ms = (unix_s * 1000.0).round() as i64;
    chrono::DateTime::from_timestamp_millis(ms)
        .map(|t| t.to_rfc3339_opts(chrono::SecondsFormat::Millis, true))
        .unwrap_or_else(|| format!("{unix_s}"))
}
