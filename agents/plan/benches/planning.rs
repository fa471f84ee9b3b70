//! Planner costs on the 155 × 100 grid: one value-iteration solve from cold, one warm
//! step (a reward change at the cell entered and the re-solve), a whole B_n = 90 path,
//! and the proposal stage (1,000 draws, 20 × 4 h trajectories).
//!
//! Run: `cargo bench -p driftfleet-plan --bench planning`

use std::time::Instant;

use driftfleet_ocean::{Grid, embedded};
use driftfleet_plan::proposals::{ProposalParams, propose};
use driftfleet_plan::{ValueIteration, ViParams, VisitModel};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn time<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, f64, T) {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..runs {
        let t = Instant::now();
        last = Some(f());
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    (times[0], times[times.len() / 2], last.expect("runs > 0"))
}

fn main() {
    let field = embedded::norkyst(0).expect("embedded");
    let g: Grid = *field.grid();
    // A realistic reward: variance 1 everywhere except a sampled band.
    let reward: Vec<f64> = (0..g.len())
        .map(|k| {
            let c = g.cell_centre(g.cell(k).0, g.cell(k).1);
            let d = (c.y_m - 0.6 * c.x_m).abs() / 30.0;
            1.0 - (-d * d).exp()
        })
        .collect();
    println!("planning benchmark: {} × {} grid, γ = 0.95, tol 1e-6", g.cols, g.rows);
    let (best, median, vi) = time(21, || {
        ValueIteration::new(g, field.water(), &reward, ViParams::default())
    });
    println!(
        "value iteration, cold:     best {:.2} ms, median {:.2} ms ({} sweeps)",
        best * 1e3,
        median * 1e3,
        vi.last_sweeps
    );
    // A harder reward for the cold solve: independent uniform noise per cell.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let noisy: Vec<f64> = (0..g.len()).map(|_| rand::Rng::random::<f64>(&mut rng)).collect();
    let (best, median, vn) = time(21, || {
        ValueIteration::new(g, field.water(), &noisy, ViParams::default())
    });
    println!(
        "value iteration, cold, noise reward: best {:.2} ms, median {:.2} ms ({} sweeps)",
        best * 1e3,
        median * 1e3,
        vn.last_sweeps
    );
    let mut warm = vi.clone();
    let mut at = (10usize, 10usize);
    let mut times = Vec::new();
    let mut updates = Vec::new();
    for _ in 0..90 {
        let next = warm.best_move(at).expect("open");
        let r = warm.reward(next);
        let t = Instant::now();
        warm.set_reward(next, -r.abs());
        times.push(t.elapsed().as_secs_f64());
        updates.push(warm.last_updates);
        at = next;
    }
    times.sort_by(f64::total_cmp);
    println!(
        "value iteration, warm step: median {:.3} ms, max {:.3} ms over 90 steps (median {} cell updates)",
        times[45] * 1e3,
        times[89] * 1e3,
        {
            updates.sort();
            updates[45]
        }
    );
    let (best, median, _) = time(11, || vi.clone().plan_path((10, 10), 90, &mut VisitModel::Negate));
    println!(
        "path of 90 steps:          best {:.2} ms, median {:.2} ms",
        best * 1e3,
        median * 1e3
    );
    let (best, median, props) = time(5, || {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        propose(&field, &reward, &ProposalParams::default(), &mut rng)
    });
    println!(
        "proposals (1000 draws, NMS 20, 20 × 4 h tracks): best {:.2} ms, median {:.2} ms ({} kept)",
        best * 1e3,
        median * 1e3,
        props.len()
    );
}
