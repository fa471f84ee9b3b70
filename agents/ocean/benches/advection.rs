//! Advection throughput: particle-steps per second for classic RK4 and Euler, 10 and
//! 10,000 particles, 4 h at dt 5 s on the default NorKyst field 0.
//!
//! Run: `cargo bench -p driftfleet-ocean --bench advection`
//! Each case runs the fast path (`advect_batch_into`, every step's point handed to a sink
//! that keeps only the last one) several times and reports the best and median run; the
//! rate is particle-steps per second of the median run (the figure targets are set on).

use std::hint::black_box;
use std::time::Instant;

use driftfleet_ocean::advect::advect_batch_into;
use driftfleet_ocean::{Advection, Point, Scheme, TrackEnd, TrackPoint, TrackSink, embedded};

/// Keeps the last point and counts steps, so nothing is stored but every step is used.
#[derive(Default)]
struct Last {
    points: u64,
    last: Option<TrackPoint>,
}

impl TrackSink for Last {
    type Output = u64;

    fn point(&mut self, point: TrackPoint) {
        self.points += 1;
        self.last = Some(point);
    }

    fn finish(self, _: TrackEnd) -> u64 {
        black_box(self.last);
        self.points - 1
    }
}

fn main() {
    let field = embedded::norkyst(0).expect("embedded field");
    let g = *field.grid();
    println!(
        "advection benchmark: norkyst:0 ({} × {} cells), 4 h at dt 5 s, {} threads",
        g.cols,
        g.rows,
        rayon::current_num_threads()
    );
    println!(
        "{:<8} {:>10} {:>14} {:>14} {:>24}",
        "scheme", "particles", "best (ms)", "median (ms)", "particle-steps/s (median)"
    );
    for scheme in [Scheme::Rk4, Scheme::Euler] {
        for n in [10usize, 10_000] {
            // Seeds spread over the interior in a golden-ratio lattice.
            let seeds: Vec<Point> = (0..n)
                .map(|k| {
                    let a = (k as f64 * 0.618_033_988_75).fract();
                    let b = (k as f64 + 0.5) / n as f64;
                    Point::new(10.0 + a * (g.width_m() - 20.0), 10.0 + b * (g.height_m() - 20.0))
                })
                .collect();
            let cfg = Advection::new(scheme, 5.0, 4.0 * 3600.0).unwrap();
            let runs = if n == 10 { 21 } else { 5 };
            let mut times = Vec::new();
            let mut steps = 0u64;
            for _ in 0..runs {
                let t0 = Instant::now();
                let counts = advect_batch_into(&field, &seeds, cfg, |_| Last::default());
                times.push(t0.elapsed().as_secs_f64());
                steps = counts.iter().sum();
            }
            times.sort_by(f64::total_cmp);
            let (best, median) = (times[0], times[times.len() / 2]);
            println!(
                "{:<8} {:>10} {:>14.2} {:>14.2} {:>24.3e}   ({} particle-steps; particles that leave the domain stop early)",
                scheme.name(),
                n,
                best * 1e3,
                median * 1e3,
                steps as f64 / median,
                steps
            );
        }
    }
}
