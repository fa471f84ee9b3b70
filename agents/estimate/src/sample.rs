//! Samples, the noise model that gives each its variance, and their validation: NaN
//! values, positions outside the grid or on land, and impossible noise variances are
//! rejected with the row, or skipped and counted.

use driftfleet_ocean::{Grid, Point};
use thiserror::Error;

/// One observation: position (m), the sampled components and how noisy they are.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Sample {
    pub p: Point,
    pub u_mps: f64,
    pub v_mps: f64,
    /// The scalar phenomenon I, where configured.
    pub scalar: Option<f64>,
    /// Observation noise variance of each component ((m/s)²), from how the sample was made
    /// (see [`NoiseModel`]).
    pub noise_var: f64,
    /// For a drifter sample, the time between the two fixes it is the displacement of (s):
    /// the sample observes the mean flow along the path from p − (u, v)·dt/2 to
    /// p + (u, v)·dt/2. 0 for a reading at a point (the ASV's).
    pub dt_s: f64,
}

impl Sample {
    /// A reading of the flow at a point.
    pub fn flow(x_m: f64, y_m: f64, u_mps: f64, v_mps: f64, noise_var: f64) -> Self {
        Self {
            p: Point::new(x_m, y_m),
            u_mps,
            v_mps,
            scalar: None,
            noise_var,
            dt_s: 0.0,
        }
    }

    /// A displacement over `dt_s`, (u, v) = Δp/Δt, at the path's midpoint (x_m, y_m).
    pub fn displacement(x_m: f64, y_m: f64, u_mps: f64, v_mps: f64, noise_var: f64, dt_s: f64) -> Self {
        Self {
            dt_s,
            ..Self::flow(x_m, y_m, u_mps, v_mps, noise_var)
        }
    }

    /// The straight path a displacement sample was made along (None for a point reading).
    pub fn path(&self) -> Option<(Point, Point)> {
        (self.dt_s > 0.0).then(|| {
            let (hx, hy) = (0.5 * self.u_mps * self.dt_s, 0.5 * self.v_mps * self.dt_s);
            (
                Point::new(self.p.x_m - hx, self.p.y_m - hy),
                Point::new(self.p.x_m + hx, self.p.y_m + hy),
            )
        })
    }

    /// The length of that path (m; 0 for a point reading).
    pub fn path_length_m(&self) -> f64 {
        self.dt_s.max(0.0) * self.u_mps.hypot(self.v_mps)
    }
}

/// What the planner assumes about its sensors, from which every sample's noise variance
/// follows (SPEC §4, §5). The drifter terms are the planner's *assumed* diffusivity and
/// GPS noise, which a study may set apart from the truth's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NoiseModel {
    /// σ_floor (m/s): what the GP cannot resolve (structure below the kernel's length
    /// scale, model error), added to every sample. Must be positive.
    pub floor_mps: f64,
    /// σ_asv (m/s): the ASV's current sensor.
    pub asv_sd_mps: f64,
    /// K̂ (m²/s): the drifters' horizontal diffusivity.
    pub diffusivity_m2ps: f64,
    /// σ̂_gps (m, per axis): a drifter fix's error, for fixes that report none.
    pub gps_sd_m: f64,
}

impl Default for NoiseModel {
    /// σ_floor = 0.01 m/s; the truth model's defaults for the rest: σ_asv = 0, K = 0.01
    /// m²/s, σ_gps = 0.
    fn default() -> Self {
        Self {
            floor_mps: 0.01,
            asv_sd_mps: 0.0,
            diffusivity_m2ps: 0.01,
            gps_sd_m: 0.0,
        }
    }
}

impl NoiseModel {
    /// σ_asv² + σ_floor².
    pub fn asv_var(&self) -> f64 {
        self.asv_sd_mps.powi(2) + self.floor_mps.powi(2)
    }

    /// The variance of Δp/Δt from two fixes `dt_s` apart with per-axis errors `sd_a_m`,
    /// `sd_b_m`: the random walk's 2K̂/Δt, the fixes' (σa² + σb²)/Δt² (2σ̂_gps²/Δt² for
    /// equal fixes) and σ_floor².
    pub fn drifter_var(&self, dt_s: f64, sd_a_m: f64, sd_b_m: f64) -> f64 {
        2.0 * self.diffusivity_m2ps / dt_s + (sd_a_m.powi(2) + sd_b_m.powi(2)) / (dt_s * dt_s) + self.floor_mps.powi(2)
    }

    /// Every term finite and non-negative, the floor positive (so no sample is noiseless).
    pub fn validate(&self) -> Result<(), SampleError> {
        for (name, value, positive) in [
            ("noise.floor_mps", self.floor_mps, true),
            ("noise.asv_sd_mps", self.asv_sd_mps, false),
            ("noise.diffusivity_m2ps", self.diffusivity_m2ps, false),
            ("noise.gps_sd_m", self.gps_sd_m, false),
        ] {
            let ok = value.is_finite() && if positive { value > 0.0 } else { value >= 0.0 };
            if !ok {
                return Err(SampleError::NoiseModel {
                    name,
                    value,
                    expected: if positive {
                        "a positive finite number"
                    } else {
                        "a finite number ≥ 0"
                    },
                });
            }
        }
        Ok(())
    }
}

/// A drifter's GPS fix: when, where, and (for a real receiver that reports it) its
/// per-axis horizontal error.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Fix {
    pub t_s: f64,
    pub p: Point,
    /// Per-axis standard deviation (m); `None` takes the noise model's σ̂_gps.
    pub sd_m: Option<f64>,
}

impl Fix {
    pub fn new(t_s: f64, p: Point) -> Self {
        Self { t_s, p, sd_m: None }
    }
}

/// A drifter flow sample and when it became complete (its later fix's time).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrifterSample {
    pub known_s: f64,
    pub sample: Sample,
}

/// How long a drifter sample's window is.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum SampleWindow {
    /// Fixes at least this far apart (s).
    Fixed(f64),
    /// Chosen per window from the fixes' accuracy and the diffusivity
    /// ([`SampleWindow::auto_s`]), closed early once the path is `max_path_m` long.
    Auto { max_path_m: f64 },
}

impl SampleWindow {
    /// The window that gathers the most information per second of track: a sample over W
    /// has variance 2K̂/W + (σa² + σb²)/W² + σ_floor², and a drifter makes one every W + gap
    /// (gap: one fix period when the fixes carry GPS error and windows are disjoint, else
    /// 0), so W minimises (W + gap)·var(W). Without GPS error that is the shortest window
    /// (one fix period); with 2.5 m fixes every 5 s and the defaults it is about 6 min,
    /// which [`SampleWindow::Auto`]'s path cap cuts to about l of track.
    pub fn auto_s(model: &NoiseModel, sd_a_m: f64, sd_b_m: f64, period_s: f64) -> f64 {
        let gps = sd_a_m.powi(2) + sd_b_m.powi(2);
        if gps <= 0.0 {
            return 0.0;
        }
        let gap = period_s.max(0.0);
        let cost = |w: f64| (w + gap) * model.drifter_var(w, sd_a_m, sd_b_m);
        // On a log grid from 0.1 s to 3 h, then golden-section in the best cell.
        let (lo, hi) = (0.1f64.ln(), (3.0f64 * 3600.0).ln());
        let n = 240;
        let at = |k: usize| (lo + (hi - lo) * k as f64 / n as f64).exp();
        let best = (0..=n)
            .min_by(|&a, &b| cost(at(a)).total_cmp(&cost(at(b))))
            .unwrap_or(0);
        let (mut a, mut b) = (at(best.saturating_sub(1)), at((best + 1).min(n)));
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..60 {
            let (c, d) = (b - g * (b - a), a + g * (b - a));
            if cost(c) < cost(d) { b = d } else { a = c }
        }
        0.5 * (a + b)
    }
}

/// Flow samples from one drifter's GPS fixes, the one place fixes become samples, so a
/// real GPS-only drifter feeds the same pipeline as a simulated one.
///
/// Each sample is Δposition / Δt of two fixes at least a window apart (the first later fix
/// that far on), at their midpoint, with the noise variance [`NoiseModel::drifter_var`] of
/// its Δt, and its Δt (an observation of the mean flow along the path). Windows follow one
/// another: the next starts at this one's later fix, except when the fixes carry GPS error
/// (σ̂_gps > 0 or a fix reporting its own): then two samples sharing a fix would have
/// correlated errors (−½ of the GPS part), which a diagonal noise model cannot express,
/// so the next window starts at the fix after (disjoint windows, each fix used once).
/// Fixes must come in time order; pairs with Δt ≤ 0 are skipped.
pub fn flow_samples_from_fixes(fixes: &[Fix], model: &NoiseModel, window: SampleWindow) -> Vec<DrifterSample> {
    let mut sampler = FixSampler::new(*model, window);
    fixes.iter().filter_map(|&f| sampler.push(f)).collect()
}

/// [`flow_samples_from_fixes`] one fix at a time, for a drifter that makes its samples as
/// its fixes come: after the same fixes, it has made the same samples.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct FixSampler {
    model: NoiseModel,
    window: SampleWindow,
    /// The window's first fix and its length (s), once there is one.
    start: Option<(Fix, f64)>,
    /// The fix before the latest (for the fix period an auto window needs).
    last_t_s: Option<f64>,
}

impl FixSampler {
    pub fn new(model: NoiseModel, window: SampleWindow) -> Self {
        Self {
            model,
            window,
            start: None,
            last_t_s: None,
        }
    }

    /// The window a sample starting at `fix` takes, `period_s` after the fix before.
    fn window_for(&self, fix: &Fix, period_s: f64) -> f64 {
        match self.window {
            SampleWindow::Fixed(w) => w,
            SampleWindow::Auto { .. } => {
                let sd = fix.sd_m.unwrap_or(self.model.gps_sd_m);
                SampleWindow::auto_s(&self.model, sd, sd, period_s)
            }
        }
    }

    /// Takes the next fix (in time order); returns the sample it completes, if any.
    pub fn push(&mut self, fix: Fix) -> Option<DrifterSample> {
        let period_s = self.last_t_s.map_or(0.0, |t| fix.t_s - t);
        self.last_t_s = Some(fix.t_s);
        let Some((start, window_s)) = self.start else {
            self.start = Some((fix, self.window_for(&fix, period_s)));
            return None;
        };
        let path_m = (fix.p.x_m - start.p.x_m).hypot(fix.p.y_m - start.p.y_m);
        let long_enough = matches!(self.window, SampleWindow::Auto { max_path_m } if path_m >= max_path_m);
        // Fixes within a hair of the window count as there: fix times carry rounding.
        if fix.t_s < start.t_s + window_s * (1.0 - 1e-9) && !long_enough {
            return None;
        }
        let dt = fix.t_s - start.t_s;
        let (sa, sb) = (
            start.sd_m.unwrap_or(self.model.gps_sd_m),
            fix.sd_m.unwrap_or(self.model.gps_sd_m),
        );
        let gps_error = sa > 0.0 || sb > 0.0;
        // With GPS error the next window starts at the fix after this one (disjoint).
        self.start = if gps_error {
            None
        } else {
            Some((fix, self.window_for(&fix, period_s)))
        };
        (dt > 0.0).then(|| DrifterSample {
            known_s: fix.t_s,
            sample: Sample::displacement(
                0.5 * (start.p.x_m + fix.p.x_m),
                0.5 * (start.p.y_m + fix.p.y_m),
                (fix.p.x_m - start.p.x_m) / dt,
                (fix.p.y_m - start.p.y_m) / dt,
                self.model.drifter_var(dt, sa, sb),
                dt,
            ),
        })
    }
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum SampleError {
    #[error("sample row {row}: `{column}` is {value}, expected a finite number")]
    NotFinite {
        row: usize,
        column: &'static str,
        value: f64,
    },
    #[error(
        "sample row {row}: position ({x_m}, {y_m}) m is outside the grid ({width_m} m × {height_m} m from ({x0_m}, {y0_m}))"
    )]
    OutsideGrid {
        row: usize,
        x_m: f64,
        y_m: f64,
        x0_m: f64,
        y0_m: f64,
        width_m: f64,
        height_m: f64,
    },
    #[error("sample row {row}: position ({x_m}, {y_m}) m is on land (cell i={i}, j={j})")]
    OnLand {
        row: usize,
        x_m: f64,
        y_m: f64,
        i: usize,
        j: usize,
    },
    #[error("sample row {row}: no scalar value, but the assimilation is configured with a scalar")]
    MissingScalar { row: usize },
    #[error("sample row {row}: `noise_var` is {value}, expected a positive finite variance in (m/s)²")]
    NoiseVar { row: usize, value: f64 },
    #[error("invalid noise model setting `{name}` = {value}: expected {expected}")]
    NoiseModel {
        name: &'static str,
        value: f64,
        expected: &'static str,
    },
}

impl SampleError {
    /// The sample row the error is about, if any.
    pub fn row(&self) -> Option<usize> {
        match self {
            SampleError::NotFinite { row, .. }
            | SampleError::OutsideGrid { row, .. }
            | SampleError::OnLand { row, .. }
            | SampleError::MissingScalar { row }
            | SampleError::NoiseVar { row, .. } => Some(*row),
            SampleError::NoiseModel { .. } => None,
        }
    }
}

/// What to do with a bad sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RejectPolicy {
    /// Stop at the first bad sample with an error naming its row.
    #[default]
    Error,
    /// Leave bad samples out and count them.
    Skip,
}

/// Counts of what validation left out, and which rows it kept.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SampleReport {
    pub accepted: usize,
    pub not_finite: usize,
    pub outside_grid: usize,
    pub on_land: usize,
    /// Samples whose noise variance was not a positive finite number.
    pub bad_noise: usize,
    /// The input row of each accepted sample, in order (to name a row in later errors).
    pub kept_rows: Vec<usize>,
}

/// Checks samples against the grid and water mask; rows are numbered from 0 in `samples`
/// order (callers reading files add their header offset).
pub fn validate_samples(
    samples: &[Sample],
    grid: &Grid,
    water: &[bool],
    with_scalar: bool,
    policy: RejectPolicy,
) -> Result<(Vec<Sample>, SampleReport), SampleError> {
    let mut out = Vec::with_capacity(samples.len());
    let mut report = SampleReport::default();
    for (row, s) in samples.iter().enumerate() {
        let check = || -> Result<(), SampleError> {
            for (column, value) in [
                ("x_m", s.p.x_m),
                ("y_m", s.p.y_m),
                ("u_mps", s.u_mps),
                ("v_mps", s.v_mps),
            ] {
                if !value.is_finite() {
                    return Err(SampleError::NotFinite { row, column, value });
                }
            }
            if !(s.noise_var.is_finite() && s.noise_var > 0.0) {
                return Err(SampleError::NoiseVar {
                    row,
                    value: s.noise_var,
                });
            }
            match (with_scalar, s.scalar) {
                (true, None) => return Err(SampleError::MissingScalar { row }),
                (true, Some(v)) if !v.is_finite() => {
                    return Err(SampleError::NotFinite {
                        row,
                        column: "scalar",
                        value: v,
                    });
                }
                _ => {}
            }
            let Some((i, j)) = grid.cell_of(s.p) else {
                return Err(SampleError::OutsideGrid {
                    row,
                    x_m: s.p.x_m,
                    y_m: s.p.y_m,
                    x0_m: grid.origin.x_m,
                    y0_m: grid.origin.y_m,
                    width_m: grid.width_m(),
                    height_m: grid.height_m(),
                });
            };
            if !water[grid.index(i, j)] {
                return Err(SampleError::OnLand {
                    row,
                    x_m: s.p.x_m,
                    y_m: s.p.y_m,
                    i,
                    j,
                });
            }
            Ok(())
        };
        match check() {
            Ok(()) => {
                out.push(*s);
                report.kept_rows.push(row);
            }
            Err(e) if policy == RejectPolicy::Error => return Err(e),
            Err(SampleError::OutsideGrid { .. }) => report.outside_grid += 1,
            Err(SampleError::OnLand { .. }) => report.on_land += 1,
            Err(SampleError::NoiseVar { .. }) => report.bad_noise += 1,
            Err(_) => report.not_finite += 1,
        }
    }
    report.accepted = out.len();
    Ok((out, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_samples_are_named_or_counted() {
        let g = Grid::new(4, 4, 5.0, Point::default()).unwrap();
        let mut water = vec![true; 16];
        water[5] = false;
        let samples = [
            Sample::flow(2.0, 2.0, 0.1, 0.0, 1e-3),
            Sample::flow(f64::NAN, 2.0, 0.1, 0.0, 1e-3),
            Sample::flow(30.0, 2.0, 0.1, 0.0, 1e-3),
            Sample::flow(7.0, 7.0, 0.1, 0.0, 1e-3),
            Sample::flow(2.0, 2.0, 0.1, 0.0, -1e-3),
            Sample::flow(2.0, 2.0, 0.1, 0.0, f64::NAN),
        ];
        let e = validate_samples(&samples, &g, &water, false, RejectPolicy::Error).unwrap_err();
        assert!(e.to_string().contains("row 1: `x_m` is NaN"), "{e}");
        let e = validate_samples(&samples[2..], &g, &water, false, RejectPolicy::Error).unwrap_err();
        assert!(e.to_string().contains("outside the grid"), "{e}");
        let e = validate_samples(&samples[3..], &g, &water, false, RejectPolicy::Error).unwrap_err();
        assert!(e.to_string().contains("on land (cell i=1, j=1)"), "{e}");
        let e = validate_samples(&samples[4..], &g, &water, false, RejectPolicy::Error).unwrap_err();
        assert!(e.to_string().contains("row 0: `noise_var` is -0.001"), "{e}");
        let e = validate_samples(&samples[5..], &g, &water, false, RejectPolicy::Error).unwrap_err();
        assert!(e.to_string().contains("`noise_var` is NaN"), "{e}");
        let (ok, r) = validate_samples(&samples, &g, &water, false, RejectPolicy::Skip).unwrap();
        assert_eq!(ok.len(), 1);
        assert_eq!(
            r,
            SampleReport {
                accepted: 1,
                not_finite: 1,
                outside_grid: 1,
                on_land: 1,
                bad_noise: 2,
                kept_rows: vec![0],
            }
        );
    }

    fn track(period_s: f64, n: usize, speed: f64) -> Vec<Fix> {
        (0..n)
            .map(|k| {
                Fix::new(
                    k as f64 * period_s,
                    Point::new(10.0 + speed * period_s * k as f64, 20.0),
                )
            })
            .collect()
    }

    #[test]
    fn drifter_samples_carry_the_noise_of_how_they_were_made() {
        let model = NoiseModel::default();
        let fixes = track(5.0, 11, 0.3);
        // One period: every consecutive pair, chained, at the midpoint.
        let s = flow_samples_from_fixes(&fixes, &model, SampleWindow::Fixed(5.0));
        assert_eq!(s.len(), 10);
        assert_eq!(s[0].known_s, 5.0);
        assert!((s[0].sample.u_mps - 0.3).abs() < 1e-12 && s[0].sample.v_mps == 0.0);
        assert!((s[0].sample.p.x_m - (10.0 + 0.75)).abs() < 1e-12);
        // 2K/Δt + σ_floor² = 0.02/5 + 1e-4.
        assert!((s[0].sample.noise_var - (0.004 + 1e-4)).abs() < 1e-15);
        // A window of 4 periods: samples 20 s apart, a quarter of the random-walk noise.
        let s = flow_samples_from_fixes(&fixes, &model, SampleWindow::Fixed(20.0));
        assert_eq!(s.iter().map(|d| d.known_s).collect::<Vec<_>>(), vec![20.0, 40.0]);
        assert!((s[0].sample.noise_var - (0.001 + 1e-4)).abs() < 1e-15);
        // With GPS error the windows are disjoint: no fix serves two samples.
        let gps = NoiseModel { gps_sd_m: 0.5, ..model };
        let s = flow_samples_from_fixes(&fixes, &gps, SampleWindow::Fixed(5.0));
        assert_eq!(
            s.iter().map(|d| d.known_s).collect::<Vec<_>>(),
            vec![5.0, 15.0, 25.0, 35.0, 45.0]
        );
        assert!((s[0].sample.noise_var - (0.004 + 2.0 * 0.25 / 25.0 + 1e-4)).abs() < 1e-15);
        // A fix reporting its own accuracy overrides σ̂_gps.
        let mut own = fixes.clone();
        own[0].sd_m = Some(2.0);
        let s = flow_samples_from_fixes(&own, &model, SampleWindow::Fixed(5.0));
        assert!((s[0].sample.noise_var - (0.004 + 4.0 / 25.0 + 1e-4)).abs() < 1e-15);
        assert_eq!(s[1].known_s, 15.0, "the fix with error is not shared");
        // Irregular fixes: the first later fix at least a window away; repeated times skipped.
        let odd = [
            Fix::new(0.0, Point::new(0.0, 0.0)),
            Fix::new(0.0, Point::new(0.0, 0.0)),
            Fix::new(3.0, Point::new(1.0, 0.0)),
            Fix::new(7.0, Point::new(2.0, 0.0)),
        ];
        let s = flow_samples_from_fixes(&odd, &model, SampleWindow::Fixed(5.0));
        assert_eq!(s.len(), 1);
        assert!((s[0].sample.u_mps - 2.0 / 7.0).abs() < 1e-12 && s[0].known_s == 7.0);
    }

    #[test]
    fn the_auto_window_follows_the_fixes_accuracy_and_caps_the_path() {
        let model = NoiseModel::default();
        // Without GPS error the shortest window gathers the most: one fix period.
        assert_eq!(SampleWindow::auto_s(&model, 0.0, 0.0, 5.0), 0.0);
        let fixes = track(5.0, 41, 0.3);
        let auto = SampleWindow::Auto { max_path_m: 20.0 };
        let s = flow_samples_from_fixes(&fixes, &model, auto);
        assert_eq!(s.len(), 40, "every consecutive pair");
        assert!(s.iter().all(|d| d.sample.dt_s == 5.0));
        // 2.5 m fixes every 5 s: the window minimising (W + 5)·var(W) is about 6 min, and
        // the path cap (20 m at 0.3 m/s) closes it at 70 s, where the noise is well below
        // σ² (a 5 s window's is twenty times σ²).
        let gps = NoiseModel { gps_sd_m: 2.5, ..model };
        let w = SampleWindow::auto_s(&gps, 2.5, 2.5, 5.0);
        assert!((300.0..420.0).contains(&w), "{w}");
        let cost = |w: f64| (w + 5.0) * gps.drifter_var(w, 2.5, 2.5);
        assert!(cost(w) <= cost(0.9 * w) && cost(w) <= cost(1.1 * w), "a minimum");
        let fixes = track(5.0, 400, 0.3);
        let s = flow_samples_from_fixes(&fixes, &gps, auto);
        assert!(
            s.iter().all(|d| (d.sample.dt_s - 70.0).abs() < 1e-9),
            "{:?}",
            s[0].sample.dt_s
        );
        assert!(
            s.iter().all(|d| d.sample.noise_var < 0.025),
            "{}",
            s[0].sample.noise_var
        );
        assert!(gps.drifter_var(5.0, 2.5, 2.5) > 20.0 * 0.025);
        // Slow drift: the optimum, not the cap, closes the window.
        let slow = track(5.0, 400, 0.02);
        let s = flow_samples_from_fixes(&slow, &gps, auto);
        assert!(
            s.iter().all(|d| (d.sample.dt_s - w).abs() <= 5.0),
            "{} vs {w}",
            s[0].sample.dt_s
        );
    }

    #[test]
    fn an_impossible_noise_model_is_named() {
        let e = NoiseModel {
            floor_mps: 0.0,
            ..NoiseModel::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("`noise.floor_mps` = 0"), "{e}");
        let e = NoiseModel {
            gps_sd_m: f64::NAN,
            ..NoiseModel::default()
        }
        .validate()
        .unwrap_err();
        assert!(e.to_string().contains("gps_sd_m"), "{e}");
    }
}
