//! What a run takes from the bus, bounded, so that a member device that misbehaves (or a
//! stranger on an open router) cannot make an agent copy, decode or keep without end: the
//! largest frame an agent takes, derived from the largest message the mission itself
//! sends; the largest fix; and each real drifter device's rate, in fixes and bytes per
//! second. What is refused is counted like every other refusal (bus.json), by sender and
//! class: `too-large`, `rate-limited`.

use driftfleet_mission::MissionConfig;
use driftfleet_ocean::FlowField;

/// The largest fix a device may put (JSON): an [`driftfleet_wire::ExternalFix`] is under
/// 200 bytes with its accuracy; this leaves room for a hundred named scalars
/// (temperature, salinity, …) of up to 60 characters' name each.
pub const FIX_MAX_BYTES: usize = 16 * 1024;

/// A device's sustained rate: a GPS reports at 1–10 Hz; faster is a fault or a flood.
pub const FIXES_PER_S: f64 = 10.0;
/// A device's sustained bytes per second (ten fixes of the largest size).
pub const FIX_BYTES_PER_S: f64 = FIXES_PER_S * FIX_MAX_BYTES as f64;
/// How long a device may go at its peak before its rate counts: a burst of fixes held
/// back by a WiFi outage and sent together when it returns.
pub const BURST_S: f64 = 30.0;

/// The postcard bytes of one value of each of the message parts a frame's size grows by,
/// at their largest (f64: 8 bytes; a varint-coded u32 5, u64 10; an option's tag 1; a
/// sequence's length 10): what [`max_frame_bytes`] multiplies by the mission's counts.
mod sizes {
    /// One grid cell in a message that carries fields (mean u, v, variance, reward: the
    /// planner's report; an estimate carries two of them).
    pub const CELL_FIELDS: usize = 4 * 8;
    /// One sample as a report or a sharing increment carries it: its time, source, and
    /// the sample (position, two components, two noises, time, number, origin).
    pub const SAMPLE: usize = 8 + 2 * 5 + 10 + 8 * 8 + 2 * 10 + 16;
    /// One position of a track (x, y, time, flags).
    pub const POSITION: usize = 3 * 8 + 2;
    /// What else a frame holds (its header, a payload's tags, link tables).
    pub const HEAD: usize = 1 << 20;
    /// A decision's own fields (times, the ASV's cell, its two paths).
    pub const DECISION_HEAD: usize = 64 << 10;
}

/// [`max_frame_bytes`] of a mission on `truth`'s grid.
pub fn frame_cap(cfg: &MissionConfig, truth: &FlowField) -> usize {
    let g = truth.grid();
    max_frame_bytes(cfg, g.cols * g.rows, g.cell_size_m)
}

/// The largest frame an agent of this mission takes: four times a bound on the largest
/// message the mission's own agents can send (the planner's report: its every sample, its
/// final fields over the `cells` of the grid and, with the paper's strategy, a decision
/// per drifter dropped, each with three fields, its proposals' tracks and every deployed
/// drifter's predicted track; the environment's: every track; an estimate), from the
/// mission's counts (cells, the most samples and positions its vehicles and drifters can
/// make) at each part's largest encoding. A frame above it is refused unread: not copied,
/// not decoded, counted `too-large`.
pub fn max_frame_bytes(cfg: &MissionConfig, cells: usize, cell_m: f64) -> usize {
    // A vehicle samples at most once a cell it enters (a cell's width at its speed), a
    // drifter once a fix; every fix is a position too.
    let asv_samples = cfg.asvs.max(1) as f64 * cfg.asv_time_s * cfg.asv_speed_mps / cell_m.max(1e-3);
    let track_points = (cfg.drifter_life_s / cfg.fix_period_s.max(1e-3)).ceil() as usize;
    let fixes = cfg.drifters * track_points;
    let asv_samples = asv_samples.ceil() as usize;
    let decisions = match cfg.strategy {
        driftfleet_mission::Strategy::AdaptiveDrifters => cfg.drifters,
        _ => 0,
    };
    let decision = 3 * cells * 8
        + cfg.proposals.top.max(cfg.proposals.nms_keep) * track_points.min(cells) * 10
        + cfg.drifters * track_points * sizes::POSITION
        + sizes::DECISION_HEAD;
    let largest = sizes::HEAD
        + cells * sizes::CELL_FIELDS
        + (asv_samples + fixes) * sizes::SAMPLE
        + (asv_samples + fixes) * sizes::POSITION
        + decisions * decision;
    4 * largest
}

/// A token bucket: `rate` a second, up to `capacity` saved.
#[derive(Debug, Clone)]
struct Bucket {
    rate: f64,
    capacity: f64,
    level: f64,
    at_s: Option<f64>,
}

impl Bucket {
    fn new(rate: f64) -> Self {
        Self {
            rate,
            capacity: rate * BURST_S,
            level: rate * BURST_S,
            at_s: None,
        }
    }

    /// What was saved up by wall time `now_s`.
    fn refill(&mut self, now_s: f64) {
        if let Some(at) = self.at_s {
            self.level = (self.level + (now_s - at).max(0.0) * self.rate).min(self.capacity);
        }
        self.at_s = Some(now_s);
    }
}

/// One real drifter device's allowance: [`FIXES_PER_S`] fixes and [`FIX_BYTES_PER_S`]
/// bytes a second sustained, [`BURST_S`] of either saved up. What is over is refused
/// before it is parsed.
#[derive(Debug, Clone)]
pub struct DeviceRate {
    fixes: Bucket,
    bytes: Bucket,
}

impl Default for DeviceRate {
    fn default() -> Self {
        Self {
            fixes: Bucket::new(FIXES_PER_S),
            bytes: Bucket::new(FIX_BYTES_PER_S),
        }
    }
}

impl DeviceRate {
    /// Whether a fix of `bytes` arriving at wall time `now_unix_s` is within the allowance.
    pub fn admit(&mut self, bytes: usize, now_unix_s: f64) -> Result<(), String> {
        self.fixes.refill(now_unix_s);
        self.bytes.refill(now_unix_s);
        // Charged only when both have room.
        if self.fixes.level >= 1.0 && self.bytes.level >= bytes as f64 {
            self.fixes.level -= 1.0;
            self.bytes.level -= bytes as f64;
            return Ok(());
        }
        Err(format!(
            "over {FIXES_PER_S} fixes or {FIX_BYTES_PER_S} bytes a second (sustained; {BURST_S} s of either may be saved up)"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_device_at_a_gps_rate_passes_and_a_flood_is_cut_to_the_allowance() {
        let mut r = DeviceRate::default();
        // 10 Hz for ten minutes: every fix passes.
        for k in 0..6000 {
            assert!(r.admit(200, 1000.0 + k as f64 * 0.1).is_ok(), "fix {k}");
        }
        // 1000 fixes a second for 10 s: the saved-up burst, then the sustained rate.
        let mut r = DeviceRate::default();
        let passed = (0..10_000)
            .filter(|k| r.admit(200, 1000.0 + *k as f64 * 1e-3).is_ok())
            .count();
        let most = (FIXES_PER_S * (BURST_S + 10.0)) as usize + 1;
        assert!(
            passed <= most && passed >= most - 2,
            "{passed} passed, expected about {most}"
        );
        // A burst held back by an outage (30 s of fixes at once) passes.
        let mut r = DeviceRate::default();
        assert!((0..300).all(|_| r.admit(200, 5000.0).is_ok()));
        assert!(r.admit(200, 5000.0).is_err());
        // Bytes count too: fixes of the largest size at the sustained fix rate pass, a
        // larger payload each second does not for long.
        let mut r = DeviceRate::default();
        let big = (0..1000)
            .filter(|k| r.admit(4 * FIX_MAX_BYTES, 1000.0 + *k as f64 * 0.1).is_ok())
            .count();
        assert!(big < 400, "{big} of 1000 oversized-rate fixes passed");
    }

    #[test]
    fn the_frame_cap_sits_above_the_default_missions_messages_and_under_a_flood() {
        use driftfleet_mission::Strategy;
        let asv_only = max_frame_bytes(&MissionConfig::paper(Strategy::Adaptive, 200.0), 100 * 155, 200.0);
        let paper = max_frame_bytes(
            &MissionConfig::paper(Strategy::AdaptiveDrifters, 200.0),
            100 * 155,
            200.0,
        );
        assert!(asv_only > 4 * 15_500 * 32, "{asv_only}");
        // The paper's decisions carry three fields each: the cap grows by them.
        assert!(paper > asv_only + 4 * 5 * 3 * 15_500 * 8, "{paper} against {asv_only}");
        assert!(paper < 64 << 20, "{paper}: a 64 MB put must be refused");
    }
}
