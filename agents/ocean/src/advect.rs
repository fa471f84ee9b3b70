//! Particle advection through a steady field: the integration schemes, a lazy
//! trajectory (`Track`) and parallel batches of them, the fast path the planner calls
//! hundreds of times per mission.
//!
//! A trajectory yields its start point and then one point per step (`t = k·dt`). It ends at
//! its duration, at its first point outside the domain (that point is yielded with
//! `inside = false`, as OpenDrift writes it), or at its first point in a land cell
//! (stranded; that point is yielded too).
//!
//! The one stop rule for every body and prediction: a drifter is where a track's points
//! are `afloat` (in the domain and in water). The point where a track leaves the domain
//! or strands is yielded (OpenDrift's files have it) but is not afloat, so a true body
//! under the environment and its prediction under the same field stop at the same point.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::{DrifterPhysics, FlowField, OceanError, Point, PointStatus};

/// Integration scheme for `dp/dt = v(p)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Scheme {
    /// `p += dt·v(p)`; first order.
    Euler,
    /// Explicit midpoint; second order.
    Midpoint,
    /// OpenDrift's `runge-kutta4`: classic RK4 weights but k4 sampled at `p + ½dt·k3`
    /// (a half step, not a full one), so only first-order accurate. Kept to reproduce
    /// OpenDrift's trajectories exactly.
    OpenDriftRk4,
    /// Classic fourth-order Runge–Kutta.
    #[default]
    Rk4,
}

impl Scheme {
    pub const ALL: [Scheme; 4] = [Scheme::Euler, Scheme::Midpoint, Scheme::OpenDriftRk4, Scheme::Rk4];

    /// The name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Scheme::Euler => "euler",
            Scheme::Midpoint => "midpoint",
            Scheme::OpenDriftRk4 => "opendrift-rk4",
            Scheme::Rk4 => "rk4",
        }
    }

    pub fn parse(s: &str) -> Result<Self, OceanError> {
        Scheme::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| OceanError::Setting {
                name: "scheme",
                value: s.to_string(),
                expected: "one of euler, midpoint, opendrift-rk4, rk4",
            })
    }

    /// One step of length `dt_s` from `p` under the velocity function `vel`.
    #[inline(always)]
    pub fn step(self, p: Point, dt_s: f64, vel: impl Fn(Point) -> [f64; 2]) -> Point {
        let at = |p: Point, k: [f64; 2], h: f64| Point::new(p.x_m + h * k[0], p.y_m + h * k[1]);
        match self {
            Scheme::Euler => at(p, vel(p), dt_s),
            Scheme::Midpoint => {
                let k1 = vel(p);
                at(p, vel(at(p, k1, 0.5 * dt_s)), dt_s)
            }
            Scheme::OpenDriftRk4 | Scheme::Rk4 => {
                let h = 0.5 * dt_s;
                let k1 = vel(p);
                let k2 = vel(at(p, k1, h));
                let k3 = vel(at(p, k2, h));
                let k4 = vel(at(p, k3, if self == Scheme::Rk4 { dt_s } else { h }));
                let s = dt_s / 6.0;
                Point::new(
                    p.x_m + s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
                    p.y_m + s * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
                )
            }
        }
    }
}

/// How to integrate: scheme, step and duration.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Advection {
    pub scheme: Scheme,
    pub dt_s: f64,
    pub duration_s: f64,
}

/// The most trajectory points one call that keeps every point (`driftfleet advect`, the
/// Python `advect`) computes: ≈ 3 GB in memory, 5 GB of CSV.
pub const MAX_KEPT_POINTS: f64 = 1e8;

impl Advection {
    /// The most steps one trajectory may take (duration / dt): 579 days at 5 s. Bounding
    /// it keeps the step counter exact and a stored trajectory allocatable.
    pub const MAX_STEPS: u32 = 10_000_000;

    pub fn new(scheme: Scheme, dt_s: f64, duration_s: f64) -> Result<Self, OceanError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(OceanError::Setting {
                name: "dt_s",
                value: dt_s.to_string(),
                expected: "a positive number of seconds",
            });
        }
        if !(duration_s.is_finite() && duration_s >= 0.0) {
            return Err(OceanError::Setting {
                name: "duration_s",
                value: duration_s.to_string(),
                expected: "a non-negative number of seconds",
            });
        }
        if (duration_s / dt_s).round() > Self::MAX_STEPS as f64 {
            return Err(OceanError::Setting {
                name: "duration_s",
                value: format!("{duration_s} s at a step of {dt_s} s ({:.3e} steps)", duration_s / dt_s),
                expected: "at most 10,000,000 steps",
            });
        }
        Ok(Self {
            scheme,
            dt_s,
            duration_s,
        })
    }

    /// Number of steps: the duration rounded to whole steps.
    pub fn steps(&self) -> u32 {
        (self.duration_s / self.dt_s).round() as u32
    }
}

/// Why a trajectory ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum TrackEnd {
    /// It ran for the whole duration (or drifter life).
    Duration,
    /// Its last point is outside the domain.
    LeftDomain,
    /// Its last point is in a land cell.
    Stranded,
}

impl TrackEnd {
    pub fn name(self) -> &'static str {
        match self {
            TrackEnd::Duration => "duration",
            TrackEnd::LeftDomain => "left-domain",
            TrackEnd::Stranded => "stranded",
        }
    }
}

/// One point of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    pub t_s: f64,
    pub p: Point,
    /// In the domain (hull of the cell centres).
    pub inside: bool,
    /// In the domain and in water: where a drifter can be (the stop rule).
    pub afloat: bool,
}

/// A whole trajectory and why it ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    pub points: Vec<TrackPoint>,
    pub end: TrackEnd,
}

/// Random walk with diffusivity K: a step of dt adds N(0, 2·K·dt) to each coordinate.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
struct RandomWalk {
    sigma_m: f64,
    rng: ChaCha8Rng,
}

/// A trajectory's state without the field it moves in: what an owner that outlives any
/// borrow (the environment agent stepping a drifter's body as simulated time passes)
/// keeps, handing the field to each [`TrackState::step`]. [`Track`] is the same state
/// with the field borrowed, as an iterator.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct TrackState {
    cfg: Advection,
    velocity_factor: f64,
    slip_mps: [f64; 2],
    walk: Option<RandomWalk>,
    p: Point,
    k: u32,
    steps: u32,
    started: bool,
    end: Option<TrackEnd>,
}

impl TrackState {
    /// A pure-advection trajectory (the planner's prediction: no slip, no diffusion).
    pub fn new(start: Point, cfg: Advection) -> Self {
        Self {
            cfg,
            velocity_factor: 1.0,
            slip_mps: [0.0, 0.0],
            walk: None,
            p: start,
            k: 0,
            steps: cfg.steps(),
            started: false,
            end: None,
        }
    }

    /// A true-drifter trajectory: advection plus slip and horizontal diffusion, random
    /// walk seeded by `seed` (the same seed gives the same track).
    pub fn drifter(start: Point, cfg: Advection, physics: &DrifterPhysics, seed: u64) -> Self {
        let mut t = Self::new(start, cfg);
        t.velocity_factor = 1.0 + physics.slip_factor;
        t.slip_mps = physics.slip_velocity_mps;
        if physics.diffusivity_m2ps > 0.0 {
            t.walk = Some(RandomWalk {
                sigma_m: (2.0 * physics.diffusivity_m2ps * cfg.dt_s).sqrt(),
                rng: ChaCha8Rng::seed_from_u64(seed),
            });
        }
        t
    }

    /// Why the trajectory ended, once it has.
    pub fn end(&self) -> Option<TrackEnd> {
        self.end
    }

    /// The current position.
    pub fn position(&self) -> Point {
        self.p
    }

    /// The next point in `field` (which must be the same field every call), or None once
    /// the track has ended.
    #[inline]
    pub fn step(&mut self, field: &FlowField) -> Option<TrackPoint> {
        if !self.started {
            self.started = true;
            return Some(self.emit(field));
        }
        if self.end.is_some() {
            return None;
        }
        let (f, s) = (self.velocity_factor, self.slip_mps);
        self.p = if f == 1.0 && s == [0.0, 0.0] {
            self.cfg.scheme.step(self.p, self.cfg.dt_s, |p| field.velocity(p))
        } else {
            self.cfg.scheme.step(self.p, self.cfg.dt_s, |p| {
                let [u, v] = field.velocity(p);
                [f * u + s[0], f * v + s[1]]
            })
        };
        if let Some(w) = &mut self.walk {
            let dx: f64 = StandardNormal.sample(&mut w.rng);
            let dy: f64 = StandardNormal.sample(&mut w.rng);
            self.p = Point::new(self.p.x_m + w.sigma_m * dx, self.p.y_m + w.sigma_m * dy);
        }
        self.k += 1;
        Some(self.emit(field))
    }

    /// The point at the current position, ending the track if it is outside or on land.
    #[inline]
    fn emit(&mut self, field: &FlowField) -> TrackPoint {
        let (point, end) = judge(field, self.p, self.k, self.steps, self.cfg.dt_s);
        self.end = end;
        point
    }
}

/// A trajectory computed lazily, one step per `next()`. After it is exhausted, `end()`
/// says why it ended.
#[derive(Debug, Clone)]
pub struct Track<'a> {
    field: &'a FlowField,
    state: TrackState,
}

impl<'a> Track<'a> {
    /// A pure-advection trajectory (the planner's prediction: no slip, no diffusion).
    pub fn new(field: &'a FlowField, start: Point, cfg: Advection) -> Self {
        Self {
            field,
            state: TrackState::new(start, cfg),
        }
    }

    /// A true-drifter trajectory: advection plus slip and horizontal diffusion, random
    /// walk seeded by `seed` (the same seed gives the same track).
    pub fn drifter(field: &'a FlowField, start: Point, cfg: Advection, physics: &DrifterPhysics, seed: u64) -> Self {
        Self {
            field,
            state: TrackState::drifter(start, cfg, physics, seed),
        }
    }

    /// Why the trajectory ended, once it has.
    pub fn end(&self) -> Option<TrackEnd> {
        self.state.end
    }

    /// The current position.
    pub fn position(&self) -> Point {
        self.state.p
    }

    /// Runs the track to its end and collects it.
    pub fn collect_trajectory(mut self) -> Trajectory {
        let points: Vec<TrackPoint> = self.by_ref().collect();
        Trajectory {
            points,
            end: self.state.end.unwrap_or(TrackEnd::Duration),
        }
    }
}

impl Iterator for Track<'_> {
    type Item = TrackPoint;

    #[inline]
    fn next(&mut self) -> Option<TrackPoint> {
        self.state.step(self.field)
    }
}

/// The point written at step `k` and whether the trajectory ends there.
#[inline(always)]
fn judge(field: &FlowField, p: Point, k: u32, steps: u32, dt_s: f64) -> (TrackPoint, Option<TrackEnd>) {
    judged(field.status(p), p, k, steps, dt_s)
}

/// [`judge`] for a point whose status is known. The one place the stop rules live, for
/// `Track` and for batches alike.
#[inline(always)]
fn judged(status: PointStatus, p: Point, k: u32, steps: u32, dt_s: f64) -> (TrackPoint, Option<TrackEnd>) {
    let end = match status {
        PointStatus::Outside => Some(TrackEnd::LeftDomain),
        PointStatus::Land => Some(TrackEnd::Stranded),
        PointStatus::Water if k >= steps => Some(TrackEnd::Duration),
        PointStatus::Water => None,
    };
    (
        TrackPoint {
            t_s: k as f64 * dt_s,
            p,
            inside: status != PointStatus::Outside,
            afloat: status == PointStatus::Water,
        },
        end,
    )
}

/// Receives one trajectory's points as a batch computes them, so the caller can score or
/// summarise a trajectory without storing it.
pub trait TrackSink {
    type Output;
    fn point(&mut self, point: TrackPoint);
    fn finish(self, end: TrackEnd) -> Self::Output;
}

/// The sink that keeps every point.
#[derive(Debug, Default)]
pub struct Collect(pub Vec<TrackPoint>);

impl TrackSink for Collect {
    type Output = Trajectory;

    fn point(&mut self, point: TrackPoint) {
        self.0.push(point);
    }

    fn finish(self, end: TrackEnd) -> Trajectory {
        Trajectory { points: self.0, end }
    }
}

/// Trajectories of many seeds at once, in parallel, in seed order.
pub fn advect_batch(field: &FlowField, seeds: &[Point], cfg: Advection) -> Vec<Trajectory> {
    advect_batch_into(field, seeds, cfg, |_| Collect::default())
}

/// Particles stepped together in one thread. Stepping them stage by stage (every lane's
/// k1, then every lane's k2, …) gives the CPU independent interpolations to overlap;
/// one particle alone is a chain of dependent ones.
const LANES: usize = 8;

/// The fast path: each seed's points go to the sink `make_sink(particle index)` built for
/// it; the sinks' outputs come back in seed order. Identical points to [`Track::new`].
pub fn advect_batch_into<S, F>(field: &FlowField, seeds: &[Point], cfg: Advection, make_sink: F) -> Vec<S::Output>
where
    S: TrackSink,
    S::Output: Send,
    F: Fn(usize) -> S + Sync,
{
    // Small batches are split evenly over the threads rather than filling lanes; large
    // ones in blocks of several lanes' worth, each block refilling a lane with its next
    // seed when a particle ends, and enough blocks per thread to even out the work.
    let threads = rayon::current_num_threads();
    let per_chunk = if seeds.len() <= threads * LANES {
        seeds.len().div_ceil(threads).clamp(1, LANES)
    } else {
        seeds.len().div_ceil(threads * 16).max(LANES)
    };
    let chunks: Vec<Vec<S::Output>> = seeds
        .par_chunks(per_chunk)
        .enumerate()
        .map(|(c, chunk)| {
            let sinks = (0..chunk.len()).map(|l| make_sink(c * per_chunk + l)).collect();
            run_scheme(field, cfg, chunk, sinks)
        })
        .collect();
    chunks.into_iter().flatten().collect()
}

type Lanes = [Point; LANES];
type Velocities = [[f64; 2]; LANES];

#[inline(always)]
fn velocities(field: &FlowField, p: &Lanes) -> Velocities {
    std::array::from_fn(|l| field.velocity(p[l]))
}

#[inline(always)]
fn offset(p: &Lanes, k: &Velocities, h: f64) -> Lanes {
    std::array::from_fn(|l| Point::new(p[l].x_m + h * k[l][0], p[l].y_m + h * k[l][1]))
}

/// One step of all lanes from their positions `p` and the velocities `k1` there (the
/// loop has them already, from judging `p`). A trait on zero-sized types rather than a
/// function value, so the step is inlined into the loop.
trait LaneStep {
    fn step(field: &FlowField, p: &Lanes, k1: &Velocities, dt: f64) -> Lanes;
}

struct EulerLanes;
struct MidpointLanes;
/// Classic RK4 when `CLASSIC`, else OpenDrift's variant (k4 at a half step).
struct Rk4Lanes<const CLASSIC: bool>;

impl LaneStep for EulerLanes {
    #[inline(always)]
    fn step(_: &FlowField, p: &Lanes, k1: &Velocities, dt: f64) -> Lanes {
        offset(p, k1, dt)
    }
}

impl LaneStep for MidpointLanes {
    #[inline(always)]
    fn step(field: &FlowField, p: &Lanes, k1: &Velocities, dt: f64) -> Lanes {
        offset(p, &velocities(field, &offset(p, k1, 0.5 * dt)), dt)
    }
}

/// The same arithmetic as [`Scheme::step`].
impl<const CLASSIC: bool> LaneStep for Rk4Lanes<CLASSIC> {
    #[inline(always)]
    fn step(field: &FlowField, p: &Lanes, k1: &Velocities, dt: f64) -> Lanes {
        let h = 0.5 * dt;
        let k2 = velocities(field, &offset(p, k1, h));
        let k3 = velocities(field, &offset(p, &k2, h));
        let k4 = velocities(field, &offset(p, &k3, if CLASSIC { dt } else { h }));
        let s = dt / 6.0;
        std::array::from_fn(|l| {
            Point::new(
                p[l].x_m + s * (k1[l][0] + 2.0 * k2[l][0] + 2.0 * k3[l][0] + k4[l][0]),
                p[l].y_m + s * (k1[l][1] + 2.0 * k2[l][1] + 2.0 * k3[l][1] + k4[l][1]),
            )
        })
    }
}

/// [`run_lanes`] with the scheme's step.
#[inline(always)]
fn run_scheme<S: TrackSink>(field: &FlowField, cfg: Advection, seeds: &[Point], sinks: Vec<S>) -> Vec<S::Output> {
    match cfg.scheme {
        Scheme::Euler => run_lanes::<S, EulerLanes>(field, cfg, seeds, sinks),
        Scheme::Midpoint => run_lanes::<S, MidpointLanes>(field, cfg, seeds, sinks),
        Scheme::OpenDriftRk4 => run_lanes::<S, Rk4Lanes<false>>(field, cfg, seeds, sinks),
        Scheme::Rk4 => run_lanes::<S, Rk4Lanes<true>>(field, cfg, seeds, sinks),
    }
}

/// Advects `seeds` through up to [`LANES`] lanes: each lane holds one particle, and when
/// it ends the lane takes the next seed, so lanes do not idle while one long-lived
/// particle finishes.
#[inline(always)]
fn run_lanes<S: TrackSink, St: LaneStep>(
    field: &FlowField,
    cfg: Advection,
    seeds: &[Point],
    sinks: Vec<S>,
) -> Vec<S::Output> {
    let steps = cfg.steps();
    let mut sinks: Vec<Option<S>> = sinks.into_iter().map(Some).collect();
    let mut outputs: Vec<Option<S::Output>> = (0..seeds.len()).map(|_| None).collect();
    // Empty lanes sit outside every domain (NaN) and are never judged.
    let mut p: Lanes = [Point::new(f64::NAN, f64::NAN); LANES];
    let mut k1: Velocities = [[0.0; 2]; LANES];
    // Per lane: the seed it carries and that particle's step.
    let mut carries: [Option<usize>; LANES] = [None; LANES];
    let mut step = [0u32; LANES];
    let mut next_seed = 0;
    // Judges lane l's particle at p[l] and its current step, keeping the velocity there for
    // the next step's first stage. Returns whether the particle goes on.
    let mut judge_lane = |l: usize, p: Point, k: u32, seed: usize, k1: &mut Velocities| -> bool {
        let (v, status) = field.velocity_and_status(p);
        k1[l] = v;
        let (point, end) = judged(status, p, k, steps, cfg.dt_s);
        if let Some(sink) = sinks[seed].as_mut() {
            sink.point(point);
        }
        match end {
            Some(e) => {
                if let Some(sink) = sinks[seed].take() {
                    outputs[seed] = Some(sink.finish(e));
                }
                false
            }
            None => true,
        }
    };
    loop {
        // Fill empty lanes with the next seeds (a seed may end at its start).
        for l in 0..LANES {
            while carries[l].is_none() && next_seed < seeds.len() {
                let seed = next_seed;
                next_seed += 1;
                p[l] = seeds[seed];
                step[l] = 0;
                if judge_lane(l, p[l], 0, seed, &mut k1) {
                    carries[l] = Some(seed);
                }
            }
            if carries[l].is_none() {
                p[l] = Point::new(f64::NAN, f64::NAN);
            }
        }
        if carries.iter().all(Option::is_none) {
            break;
        }
        let next = St::step(field, &p, &k1, cfg.dt_s);
        for l in 0..LANES {
            if let Some(seed) = carries[l] {
                p[l] = next[l];
                step[l] += 1;
                if !judge_lane(l, p[l], step[l], seed, &mut k1) {
                    carries[l] = None;
                }
            }
        }
    }
    outputs
        .into_iter()
        .map(|o| o.expect("every particle finishes"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Grid;

    fn uniform(u: f64, v: f64) -> FlowField {
        let g = Grid::new(20, 10, 5.0, Point::default()).unwrap();
        FlowField::all_water(g, vec![u; 200], vec![v; 200]).unwrap()
    }

    #[test]
    fn uniform_flow_is_integrated_exactly_by_every_scheme() {
        let f = uniform(0.1, -0.05);
        for scheme in Scheme::ALL {
            let cfg = Advection::new(scheme, 5.0, 100.0).unwrap();
            let t = Track::new(&f, Point::new(20.0, 30.0), cfg).collect_trajectory();
            assert_eq!(t.points.len(), 21);
            assert_eq!(t.end, TrackEnd::Duration);
            let last = t.points.last().unwrap();
            assert!(
                (last.p.x_m - 30.0).abs() < 1e-12 && (last.p.y_m - 25.0).abs() < 1e-12,
                "{scheme:?}"
            );
            assert_eq!(last.t_s, 100.0);
        }
    }

    #[test]
    fn leaving_the_domain_ends_the_track_with_an_outside_point() {
        let f = uniform(1.0, 0.0);
        let cfg = Advection::new(Scheme::Rk4, 5.0, 1000.0).unwrap();
        let t = Track::new(&f, Point::new(80.0, 20.0), cfg).collect_trajectory();
        assert_eq!(t.end, TrackEnd::LeftDomain);
        let last = t.points.last().unwrap();
        assert!(!last.inside && last.p.x_m > 97.5);
        assert!(t.points[..t.points.len() - 1].iter().all(|p| p.inside));
        // 80 → 95 inside (4 points incl. start), 100 outside.
        assert_eq!(t.points.len(), 5);
    }

    #[test]
    fn entering_land_strands_the_track() {
        let mut land = vec![false; 200];
        for j in 0..10 {
            land[j * 20 + 15] = true;
        }
        let f = uniform(1.0, 0.0).with_land(&land).unwrap();
        let cfg = Advection::new(Scheme::Euler, 1.0, 1000.0).unwrap();
        let t = Track::new(&f, Point::new(50.0, 20.0), cfg).collect_trajectory();
        assert_eq!(t.end, TrackEnd::Stranded);
        let last = t.points.last().unwrap();
        assert!(last.inside && f.is_land_at(last.p));
        // A seed on land strands at once.
        let t = Track::new(&f, Point::new(77.0, 20.0), cfg).collect_trajectory();
        assert_eq!((t.points.len(), t.end), (1, TrackEnd::Stranded));
    }

    #[test]
    fn batch_matches_single_tracks_in_seed_order_for_every_scheme() {
        // Each scheme has its own lane copy of the arithmetic: every one must give the
        // single track's points, through land strandings and exits as well as full runs.
        let mut land = vec![false; Grid::PAPER.len()];
        for j in 40..60 {
            land[Grid::PAPER.index(100, j)] = true;
        }
        let f = crate::synthetic::double_gyre(&Grid::PAPER, 0.3)
            .unwrap()
            .with_land(&land)
            .unwrap();
        // Enough seeds that lanes are refilled as particles end, in any thread count.
        let mut seeds: Vec<Point> = (0..300)
            .map(|k| Point::new(10.0 + 2.5 * k as f64, 30.0 + 12.0 * (k % 37) as f64))
            .collect();
        seeds.insert(3, Point::new(502.5, 252.5));
        seeds.insert(50, Point::new(-1.0, 3.0));
        let one_thread = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        for scheme in Scheme::ALL {
            let cfg = Advection::new(scheme, 5.0, 3000.0).unwrap();
            let batch = advect_batch(&f, &seeds, cfg);
            assert_eq!(batch, one_thread.install(|| advect_batch(&f, &seeds, cfg)));
            let mut ends = std::collections::HashSet::new();
            for (s, t) in seeds.iter().zip(&batch) {
                assert_eq!(
                    *t,
                    Track::new(&f, *s, cfg).collect_trajectory(),
                    "{scheme:?} from {s:?}"
                );
                ends.insert(t.end);
            }
            assert_eq!(ends.len(), 3, "{scheme:?}: the seeds cover all three endings: {ends:?}");
        }
    }

    #[test]
    fn bad_settings_are_named() {
        assert!(
            Advection::new(Scheme::Rk4, 0.0, 10.0)
                .unwrap_err()
                .to_string()
                .contains("dt_s")
        );
        assert!(Scheme::parse("rk45").unwrap_err().to_string().contains("rk45"));
        let e = Advection::new(Scheme::Rk4, 1e-3, 1e9).unwrap_err().to_string();
        assert!(
            e.contains("duration_s") && e.contains("at most 10,000,000 steps"),
            "{e}"
        );
        assert!(Advection::new(Scheme::Rk4, 5.0, f64::INFINITY).is_err());
    }
}
