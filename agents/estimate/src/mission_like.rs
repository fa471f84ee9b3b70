//! Mission-like sample sets for tests and benchmarks: an ASV path at cell centres with
//! many repeats per cell plus drifter tracks sampled every 5 s (flow from consecutive
//! fixes), on a real field, each with the default noise model's variance. Deterministic
//! for a seed.

use driftfleet_ocean::{Advection, DrifterPhysics, FlowField, Point, Scheme};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{Fix, NoiseModel, Sample, SampleWindow, flow_samples_from_fixes};

/// `n` samples: about a quarter from the ASV (a persistent random walk over 8-neighbour
/// moves, true field at each cell centre it enters, revisiting cells), the rest from
/// drifters released along its path (true drifter model, fixes every 5 s for 4 h),
/// interleaved in time order.
pub fn samples(field: &FlowField, n: usize, seed: u64) -> Vec<Sample> {
    let g = *field.grid();
    let noise = NoiseModel::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n_asv = (n / 4).max(1);
    let (mut i, mut j) = (0isize, 0isize);
    let mut dir = (1isize, 1isize);
    let mut asv = Vec::with_capacity(n_asv);
    let mut releases = Vec::new();
    while asv.len() < n_asv {
        if rng.random::<f64>() < 0.08 {
            dir = (
                rng.random_range(-1i32..=1) as isize,
                rng.random_range(-1i32..=1) as isize,
            );
            if dir == (0, 0) {
                dir = (1, 0);
            }
        }
        let (ni, nj) = (i + dir.0, j + dir.1);
        if ni < 0
            || nj < 0
            || ni >= g.cols as isize
            || nj >= g.rows as isize
            || !field.is_water(ni as usize, nj as usize)
        {
            dir = (-dir.0, -dir.1);
            continue;
        }
        (i, j) = (ni, nj);
        let k = g.index(i as usize, j as usize);
        let c = g.cell_centre(i as usize, j as usize);
        asv.push(Sample::flow(
            c.x_m,
            c.y_m,
            field.u_mps()[k],
            field.v_mps()[k],
            noise.asv_var(),
        ));
        if asv.len() % 150 == 0 {
            releases.push(c);
        }
    }
    let mut drifter_tracks: Vec<Vec<Sample>> = Vec::new();
    let mut have = 0;
    let mut d = 0;
    while have < n - asv.len() && d < 200 {
        let start = releases
            .get(d)
            .copied()
            .unwrap_or_else(|| Point::new(rng.random::<f64>() * g.width_m(), rng.random::<f64>() * g.height_m()));
        let s = track(field, start, seed ^ (d as u64 + 1));
        have += s.len();
        drifter_tracks.push(s);
        d += 1;
    }
    // Interleave: ASV samples and each drifter's samples in time order, as a mission would.
    let mut out = Vec::with_capacity(n);
    let mut k = 0;
    while out.len() < n {
        let mut any = false;
        if let Some(s) = asv.get(k) {
            out.push(*s);
            any = true;
        }
        for t in &drifter_tracks {
            if out.len() >= n {
                break;
            }
            if let Some(s) = t.get(k) {
                out.push(*s);
                any = true;
            }
        }
        if !any {
            break;
        }
        k += 1;
    }
    out.truncate(n);
    out
}

/// One drifter's samples from `start` (true drifter model, fixes every 5 s for up to 4 h,
/// 5 s windows), in time order: a spatially compact batch when taken a hundred at a time.
pub fn track(field: &FlowField, start: Point, seed: u64) -> Vec<Sample> {
    let cfg = Advection::new(Scheme::Rk4, 5.0, 4.0 * 3600.0).expect("valid");
    let t = DrifterPhysics::default().drift(field, start, cfg, seed);
    let fixes: Vec<Fix> = t
        .points
        .iter()
        .filter(|p| p.afloat)
        .map(|p| Fix::new(p.t_s, p.p))
        .collect();
    flow_samples_from_fixes(&fixes, &NoiseModel::default(), SampleWindow::Fixed(5.0))
        .into_iter()
        .map(|d| d.sample)
        .collect()
}
