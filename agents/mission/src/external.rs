//! Real drifters: the fix an external peer publishes (a GPS drifter's firmware, a Python
//! script, a replayed track), how its time becomes mission time, and the gate every fix
//! passes before it reaches the drifter agent. docs/real-drifters.md documents the format.
//!
//! The gate is pure: the driver that owns the wire (the Zenoh runtime, or the in-memory
//! driver feeding a recorded track) parses and gates; the drifter agent gets accepted fixes
//! as [`Body::Fix`](crate::msg::Body::Fix) and a notice for each rejected one, so both
//! drivers count the same rejections.

use driftfleet_ocean::{GeoError, GeoFrame};
use driftfleet_wire::{AgentId, ExternalFix};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::msg::{Body, Envelope, FixMsg, Xy};

/// Why a fix was refused. Every class is counted per drifter.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FixRejection {
    #[error("not a fix: {0} (expected JSON with time, lat, lon and optional accuracy_m and scalars)")]
    Malformed(String),
    #[error("time {0} is not a time: expected RFC 3339 UTC or seconds since the Unix epoch")]
    Time(String),
    #[error(transparent)]
    Coordinates(#[from] GeoError),
    #[error("accuracy_m = {0}: expected a positive number of metres")]
    Accuracy(f64),
    #[error("scalar `{name}` = {value}: expected a finite number")]
    Scalar { name: String, value: f64 },
    #[error("time goes backwards: t = {t_s} s after a fix at {last_s} s")]
    Backwards { t_s: f64, last_s: f64 },
    #[error("a duplicate of the fix at t = {t_s} s")]
    Duplicate { t_s: f64 },
    #[error("from the future: t = {t_s} s when the run is at {now_s} s")]
    Future { t_s: f64, now_s: f64 },
    #[error("before the run started: t = {t_s} s (a fix on deck, before the clock's epoch)")]
    BeforeStart { t_s: f64 },
    #[error(
        "implausible: {moved_m:.1} m in {dt_s} s from the last accepted fix, more than {PLAUSIBLE_SPEED_MPS} m/s × {dt_s} s + {PLAUSIBLE_SIGMAS} × ({sd_a_m:.1} + {sd_b_m:.1}) m (a spoofed or glitched GPS)"
    )]
    Implausible {
        moved_m: f64,
        dt_s: f64,
        sd_a_m: f64,
        sd_b_m: f64,
    },
}

/// The fastest a drifter moves over ground: the strongest surface currents on this coast
/// (NorKyst-800m's fields peak near 2 m/s) plus wind and wave drift.
pub const PLAUSIBLE_SPEED_MPS: f64 = 3.0;
/// How many standard deviations of both fixes' position error a jump may add to it.
pub const PLAUSIBLE_SIGMAS: f64 = 3.0;
/// A fix's standard deviation when it states no accuracy (a consumer receiver's, with room).
pub const UNSTATED_SD_M: f64 = 10.0;
/// The most a fix's σ widens the bound, whatever accuracy it states: a spoofer cannot
/// open the bound by claiming a bad fix (the fix keeps its stated accuracy for the GP).
pub const PLAUSIBLE_SD_MAX_M: f64 = 50.0;
/// How many refused fixes in a row that agree with each other (each plausible from the
/// one before) make the gate take the last as the track: then the fix accepted before them
/// was the glitch (a first fix far off), not they.
pub const REANCHOR_AFTER: u32 = 5;

/// Whether `b` is within the reach of `a` ((time, place, σ) each), and how far it moved.
fn plausible(a: (f64, Xy, f64), b: (f64, Xy, f64)) -> (bool, f64, f64) {
    let moved_m = (b.1.x_m - a.1.x_m).hypot(b.1.y_m - a.1.y_m);
    let dt_s = b.0 - a.0;
    (
        moved_m <= PLAUSIBLE_SPEED_MPS * dt_s + PLAUSIBLE_SIGMAS * (a.2 + b.2),
        moved_m,
        dt_s,
    )
}

impl FixRejection {
    /// The class, for counting.
    pub fn kind(&self) -> &'static str {
        match self {
            FixRejection::Malformed(_) => "malformed",
            FixRejection::Time(_) => "time",
            FixRejection::Coordinates(_) => "coordinates",
            FixRejection::Accuracy(_) => "accuracy",
            FixRejection::Scalar { .. } => "scalar",
            FixRejection::Backwards { .. } => "backwards",
            FixRejection::Duplicate { .. } => "duplicate",
            FixRejection::Future { .. } => "future",
            FixRejection::BeforeStart { .. } => "before-start",
            FixRejection::Implausible { .. } => "implausible",
        }
    }
}

/// Parses a fix as published. Missing fields and wrong types are `Malformed`.
pub fn parse_fix(bytes: &[u8]) -> Result<ExternalFix, FixRejection> {
    serde_json::from_slice(bytes).map_err(|e| FixRejection::Malformed(e.to_string()))
}

/// Mission time is kept to 1/1024 s for external fixes: finer than any GPS reports, and a
/// grid on which differences of times are exact, so a track's samples do not depend on
/// the offset it was replayed at.
pub fn quantize_s(t_s: f64) -> f64 {
    (t_s * 1024.0).round() / 1024.0
}

/// How a UTC instant becomes mission time in a run: t = (T − epoch) × speed, quantized.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RunEpoch {
    /// The UTC second mission time 0 is (seconds since the Unix epoch, whole).
    pub epoch_unix_s: f64,
    /// Mission seconds per second of UTC (1 with real drifters; more to rehearse).
    pub speed: f64,
}

impl RunEpoch {
    pub fn mission_s(&self, unix_s: f64) -> f64 {
        quantize_s((unix_s - self.epoch_unix_s) * self.speed)
    }

    /// The UTC instant of a mission time (for stamping replayed fixes).
    pub fn unix_s(&self, mission_s: f64) -> f64 {
        self.epoch_unix_s + mission_s / self.speed
    }

    /// The run's clock at UTC `unix_s`: mission seconds, not quantized, never before 0.
    pub fn elapsed_s(&self, unix_s: f64) -> f64 {
        ((unix_s - self.epoch_unix_s) * self.speed).max(0.0)
    }
}

/// How far ahead of the run's clock a fix may be stamped before it is "from the future"
/// (clocks of a GPS and a laptop disagree by a little; more is a wrong clock).
pub const FUTURE_TOLERANCE_S: f64 = 2.0;

/// One peer's gate: converts to the local frame and refuses what cannot be a new fix: a
/// fix older than the last, from the future, or further from the last accepted one than a
/// drifter moves: |Δx| > v_max Δt + k (σa + σb) ([`PLAUSIBLE_SPEED_MPS`],
/// [`PLAUSIBLE_SIGMAS`]; σ the fixes' stated accuracy / √2, or [`UNSTATED_SD_M`], at
/// most [`PLAUSIBLE_SD_MAX_M`]); [`REANCHOR_AFTER`] refused fixes in a row that agree
/// with each other re-anchor it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FixGate {
    frame: GeoFrame,
    last_s: Option<f64>,
    /// The last accepted fix's time, place and σ (m), for the plausibility of the next.
    last_fix: Option<(f64, Xy, f64)>,
    /// The last refused-as-implausible fix and how many in a row agree with it.
    refused_run: Option<((f64, Xy, f64), u32)>,
}

impl FixGate {
    pub fn new(frame: GeoFrame) -> Self {
        Self {
            frame,
            last_s: None,
            last_fix: None,
            refused_run: None,
        }
    }

    /// `fix` passed this gate before (a process started again reads it back from its
    /// journal): what comes next must be newer, and plausible from it.
    pub fn accepted(&mut self, fix: &FixMsg) {
        if self.last_s.is_none_or(|last| fix.t_s > last) {
            self.last_s = Some(fix.t_s);
            self.last_fix = Some((
                fix.t_s,
                fix.at,
                fix.sd_m.unwrap_or(UNSTATED_SD_M).min(PLAUSIBLE_SD_MAX_M),
            ));
            self.refused_run = None;
        }
    }

    /// Checks `fix`, stamped at mission time `t_s`, arriving when the run is at `now_s`.
    pub fn check(&mut self, fix: &ExternalFix, t_s: f64, now_s: f64) -> Result<FixMsg, FixRejection> {
        let at = self.frame.local(fix.lat, fix.lon)?;
        let sd_m = match fix.accuracy_m {
            Some(a) if !(a.is_finite() && a > 0.0) => return Err(FixRejection::Accuracy(a)),
            Some(a) => Some(a / std::f64::consts::SQRT_2),
            None => None,
        };
        if let Some((name, value)) = fix.scalars.iter().find(|(_, v)| !v.is_finite()) {
            return Err(FixRejection::Scalar {
                name: name.clone(),
                value: *value,
            });
        }
        if t_s > now_s + FUTURE_TOLERANCE_S {
            return Err(FixRejection::Future { t_s, now_s });
        }
        if t_s < 0.0 {
            return Err(FixRejection::BeforeStart { t_s });
        }
        match self.last_s {
            Some(last_s) if t_s == last_s => return Err(FixRejection::Duplicate { t_s }),
            Some(last_s) if t_s < last_s => return Err(FixRejection::Backwards { t_s, last_s }),
            _ => {}
        }
        let here = Xy {
            x_m: at.x_m,
            y_m: at.y_m,
        };
        let sd_b_m = sd_m.unwrap_or(UNSTATED_SD_M).min(PLAUSIBLE_SD_MAX_M);
        let this = (t_s, here, sd_b_m);
        if let Some(last) = self.last_fix {
            let (ok, moved_m, dt_s) = plausible(last, this);
            if !ok {
                let in_a_row = match self.refused_run {
                    Some((before, n)) if plausible(before, this).0 => n + 1,
                    _ => 1,
                };
                self.refused_run = Some((this, in_a_row));
                if in_a_row < REANCHOR_AFTER {
                    return Err(FixRejection::Implausible {
                        moved_m,
                        dt_s,
                        sd_a_m: last.2,
                        sd_b_m,
                    });
                }
            }
        }
        self.refused_run = None;
        self.last_s = Some(t_s);
        self.last_fix = Some(this);
        Ok(FixMsg {
            t_s,
            at: here,
            sd_m,
            scalars: fix.scalars.iter().map(|(k, v)| (k.clone(), *v)).collect(),
        })
    }
}

/// What real drifter `id`'s agent gets from the driver for a fix that passed the gate or
/// was refused, delivered at `deliver_s`.
fn to_device(id: u32, seq: u64, deliver_s: f64, checked: Result<FixMsg, FixRejection>) -> Envelope {
    let body = match checked {
        Ok(fix) => Body::Fix(fix),
        Err(e) => Body::FixRejected { kind: e.kind().into() },
    };
    Envelope {
        from: AgentId::Driver,
        to: AgentId::Drifter(id),
        seq,
        step: 0,
        sent_s: deliver_s,
        deliver_s,
        body,
    }
}

/// A fix's bytes as a device published them, arriving when the run is at mission time
/// `now_s`, through real drifter `id`'s gate: the envelope its agent gets and, when it was
/// refused, why. The one place a live run and a replay of its recording place fixes.
pub fn gate_published(
    gate: &mut FixGate,
    id: u32,
    seq: u64,
    payload: &[u8],
    epoch: RunEpoch,
    now_s: f64,
) -> (Envelope, Option<FixRejection>) {
    let checked = parse_fix(payload).and_then(|f| {
        let t_s = epoch.mission_s(f.time.unix_s().map_err(FixRejection::Time)?);
        gate.check(&f, t_s, now_s)
    });
    let refused = checked.as_ref().err().cloned();
    (to_device(id, seq, now_s, checked), refused)
}

/// A recorded track as the in-memory driver feeds it to real drifter `drifter`: each fix
/// through the gate at mission time `start_s` + (its time − the first fix's time), as the
/// drifter's device would get it live.
pub fn track_feed(drifter: u32, track: &[ExternalFix], frame: GeoFrame, start_s: f64) -> Vec<Envelope> {
    let mut gate = FixGate::new(frame);
    let first = track.iter().find_map(|f| f.time.unix_s().ok());
    let mut last_s = start_s;
    track
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let checked = f.time.unix_s().map_err(FixRejection::Time).and_then(|unix_s| {
                let t_s = quantize_s(start_s + (unix_s - first.unwrap_or(unix_s)));
                last_s = last_s.max(t_s);
                gate.check(f, t_s, t_s)
            });
            // A refused fix reaches the device when the last placed one did.
            let deliver_s = checked.as_ref().map_or(last_s, |fix| fix.t_s);
            to_device(drifter, k as u64, deliver_s, checked)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> GeoFrame {
        GeoFrame::new(60.4, 5.3, 0.0).unwrap()
    }

    fn fix(json: &str) -> Result<ExternalFix, FixRejection> {
        parse_fix(json.as_bytes())
    }

    #[test]
    fn both_time_forms_parse_and_map_to_mission_time() {
        let a = fix(r#"{"time": "2026-12-15T10:00:05.5Z", "lat": 60.4, "lon": 5.3}"#).unwrap();
        let b = fix(r#"{"time": "2026-12-15T11:00:05.5+01:00", "lat": 60.4, "lon": 5.3}"#).unwrap();
        let c = fix(r#"{"time": 1797328805.5, "lat": 60.4, "lon": 5.3, "accuracy_m": 2.0}"#).unwrap();
        let (ta, tb, tc) = (
            a.time.unix_s().unwrap(),
            b.time.unix_s().unwrap(),
            c.time.unix_s().unwrap(),
        );
        assert_eq!(ta, tb);
        assert_eq!(ta, tc);
        let epoch = RunEpoch {
            epoch_unix_s: 1_797_328_800.0,
            speed: 1.0,
        };
        assert_eq!(epoch.mission_s(ta), 5.5);
        let fast = RunEpoch { speed: 20.0, ..epoch };
        assert_eq!(fast.mission_s(fast.unix_s(1234.0)), 1234.0);
    }

    #[test]
    fn every_class_of_bad_fix_is_refused_and_named() {
        let mut gate = FixGate::new(frame());
        let check = |gate: &mut FixGate, json: &str, t_s: f64| -> Result<FixMsg, FixRejection> {
            let f = fix(json)?;
            f.time.unix_s().map_err(FixRejection::Time)?;
            gate.check(&f, t_s, 100.0)
        };
        let good = r#"{"time": 0, "lat": 60.401, "lon": 5.301, "accuracy_m": 3.0}"#;
        let accepted = check(&mut gate, good, 10.0).unwrap();
        assert!((accepted.sd_m.unwrap() - 3.0 / 2f64.sqrt()).abs() < 1e-12);
        assert!(accepted.at.x_m > 50.0 && accepted.at.y_m > 100.0, "{accepted:?}");
        for (json, t_s, kind, says) in [
            (
                r#"{"lat": 60.4, "lon": 5.3}"#,
                20.0,
                "malformed",
                "missing field `time`",
            ),
            (
                r#"{"time": 0, "lat": "60.4", "lon": 5.3}"#,
                20.0,
                "malformed",
                "invalid type",
            ),
            (r#"not json"#, 20.0, "malformed", "expected"),
            (
                r#"{"time": "yesterday", "lat": 60.4, "lon": 5.3}"#,
                20.0,
                "time",
                "yesterday",
            ),
            (
                r#"{"time": 0, "lat": 95.0, "lon": 5.3}"#,
                20.0,
                "coordinates",
                "latitude 95",
            ),
            (
                r#"{"time": 0, "lat": 60.4, "lon": -200.0}"#,
                20.0,
                "coordinates",
                "longitude -200",
            ),
            (
                r#"{"time": 0, "lat": 60.4, "lon": 5.3, "accuracy_m": -1}"#,
                20.0,
                "accuracy",
                "-1",
            ),
            (
                r#"{"time": 0, "lat": 60.4, "lon": 5.3, "scalars": {"t": "warm"}}"#,
                20.0,
                "malformed",
                "invalid type",
            ),
            (good, 10.0, "duplicate", "t = 10"),
            (good, 5.0, "backwards", "after a fix at 10"),
            (good, 103.0, "future", "run is at 100"),
            (good, -0.5, "before-start", "t = -0.5"),
        ] {
            let e = check(&mut gate, json, t_s).unwrap_err();
            assert_eq!(e.kind(), kind, "{json}: {e}");
            assert!(e.to_string().contains(says), "{json}: {e}");
        }
        // None of them moved the gate: the next good fix is accepted.
        assert!(check(&mut gate, good, 11.0).is_ok());
    }

    #[test]
    fn a_jump_no_drifter_makes_is_refused_as_implausible_and_the_track_goes_on() {
        let f = frame();
        let at = |x_m: f64, y_m: f64, accuracy_m: Option<f64>| {
            let (lat, lon) = f.geographic(driftfleet_ocean::Point::new(x_m, y_m));
            ExternalFix {
                time: driftfleet_wire::FixTime::UnixS(0.0),
                lat,
                lon,
                accuracy_m,
                scalars: Default::default(),
            }
        };
        let mut gate = FixGate::new(f);
        // A drifter at 0.5 m/s, a fix every 5 s with 2.5 m accuracy.
        for k in 0..10 {
            let t = 5.0 * k as f64;
            assert!(gate.check(&at(0.5 * t, 0.0, Some(2.5)), t, t).is_ok(), "fix {k}");
        }
        // A spoofed fix 500 m off: refused, by the bound it broke.
        let e = gate.check(&at(22.5 + 500.0, 0.0, Some(2.5)), 50.0, 50.0).unwrap_err();
        assert_eq!(e.kind(), "implausible", "{e}");
        let bound = PLAUSIBLE_SPEED_MPS * 5.0 + PLAUSIBLE_SIGMAS * 2.0 * 2.5 / 2f64.sqrt();
        let FixRejection::Implausible { moved_m, dt_s, .. } = e else {
            unreachable!()
        };
        assert!((moved_m - 500.0).abs() < 0.5 && dt_s == 5.0 && moved_m > bound, "{e}");
        // The true track goes on from the last accepted fix.
        assert!(gate.check(&at(27.5, 0.0, Some(2.5)), 55.0, 55.0).is_ok());
        // Just within the bound passes, just beyond it does not (σ unstated: 10 m).
        let within = 27.5 + PLAUSIBLE_SPEED_MPS * 5.0 + PLAUSIBLE_SIGMAS * (2.5 / 2f64.sqrt() + UNSTATED_SD_M);
        assert!(gate.clone().check(&at(within - 0.1, 0.0, None), 60.0, 60.0).is_ok());
        assert_eq!(
            gate.check(&at(within + 0.1, 0.0, None), 60.0, 60.0).unwrap_err().kind(),
            "implausible"
        );
        // A drifter heard of again after a long silence may have gone far.
        assert!(gate.check(&at(27.5 + 3000.0, 0.0, Some(2.5)), 1055.0, 1055.0).is_ok());
        // Claiming a bad accuracy does not open the bound: σ counts at most 50 m.
        let e = gate
            .check(&at(27.5 + 3500.0, 0.0, Some(1e6)), 1060.0, 1060.0)
            .unwrap_err();
        assert_eq!(e.kind(), "implausible", "{e}");
    }

    #[test]
    fn a_first_fix_far_off_gives_way_to_the_track_that_follows_it() {
        let f = frame();
        let at = |x_m: f64| {
            let (lat, lon) = f.geographic(driftfleet_ocean::Point::new(x_m, 0.0));
            ExternalFix {
                time: driftfleet_wire::FixTime::UnixS(0.0),
                lat,
                lon,
                accuracy_m: Some(2.5),
                scalars: Default::default(),
            }
        };
        let mut gate = FixGate::new(f);
        // A glitched first fix 5 km off, then the drifter's true track at 0.5 m/s.
        assert!(gate.check(&at(5000.0), 0.0, 0.0).is_ok());
        let kinds: Vec<&str> = (1..=8)
            .map(|k| {
                let t = 5.0 * k as f64;
                gate.check(&at(0.5 * t), t, t).map_or_else(|e| e.kind(), |_| "ok")
            })
            .collect();
        // Four refused, the fifth in a row that agree with each other re-anchors the gate.
        assert_eq!(
            kinds,
            [
                "implausible",
                "implausible",
                "implausible",
                "implausible",
                "ok",
                "ok",
                "ok",
                "ok"
            ]
        );
        // Spoofed fixes that do not agree with each other never re-anchor it.
        let mut spoofed = 0;
        for k in 0..20 {
            let t = 100.0 + 5.0 * k as f64;
            let off = if k % 2 == 0 { 2000.0 } else { -2000.0 };
            if gate.check(&at(off), t, t).is_err() {
                spoofed += 1;
            }
        }
        assert_eq!(spoofed, 20);
    }

    #[test]
    fn differences_of_quantized_times_are_exact() {
        for offset in [0.0, 0.3, 1234.56789, 86_399.9] {
            let a = quantize_s(offset + 10.0);
            let b = quantize_s(offset + 15.0);
            assert_eq!(b - a, 5.0, "{offset}");
        }
    }
}
