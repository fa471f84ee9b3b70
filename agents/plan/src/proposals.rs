//! Drifter deployment proposals (SPEC §7.2–7.5): a likelihood over the grid, rejection
//! sampling of unique cells, non-maximum suppression, and scores of the survivors'
//! predicted trajectories under the estimated field.

use driftfleet_ocean::{FlowField, Grid, Point};
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::Cell;
use crate::reward::predicted_cells;

/// Proposal settings; defaults are the paper's counts with our stated margins.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProposalParams {
    /// Unique cells drawn by rejection sampling.
    pub draws: usize,
    /// Kept by non-maximum suppression.
    pub nms_keep: usize,
    /// Best-scoring passed to the decision.
    pub top: usize,
    /// Standard deviation of the Gaussian noise added to the normalised reward.
    pub noise_sigma: f64,
    /// Safety buffer: likelihood 0 within this many cells of the grid edge or of land.
    pub margin_cells: usize,
    /// NMS suppression radius (cells, Euclidean).
    pub nms_radius_cells: f64,
    /// Prediction horizon (the drifter life) and sample period (s).
    pub horizon_s: f64,
    pub dt_s: f64,
}

impl Default for ProposalParams {
    fn default() -> Self {
        Self {
            draws: 1000,
            nms_keep: 20,
            top: 10,
            noise_sigma: 0.05,
            margin_cells: 5,
            nms_radius_cells: 8.0,
            horizon_s: 4.0 * 3600.0,
            dt_s: 5.0,
        }
    }
}

/// A scored proposal.
#[derive(Debug, Clone, PartialEq)]
pub struct Proposal {
    pub cell: Cell,
    pub likelihood: f64,
    /// Sum of R over the cells the predicted trajectory's samples fall in, each cell once.
    pub score: f64,
    /// Those cells (row-major indices), in the order the trajectory first visits them.
    pub trajectory_cells: Vec<usize>,
}

/// Normalised R (min–max over water to [0, 1]) + N(0, σ) noise, clamped at 0, times the
/// safety buffer (0 within `margin_cells` of an edge or of land).
pub fn likelihood(
    grid: &Grid,
    water: &[bool],
    reward: &[f64],
    params: &ProposalParams,
    rng: &mut impl Rng,
) -> Vec<f64> {
    let (lo, hi) = water
        .iter()
        .zip(reward)
        .filter(|(w, _)| **w)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (_, &r)| {
            (a.min(r), b.max(r))
        });
    let span = if hi > lo { hi - lo } else { 1.0 };
    let noise = Normal::new(0.0, params.noise_sigma.max(0.0)).expect("finite sigma");
    let buffer = safety_buffer(grid, water, params.margin_cells);
    (0..grid.len())
        .map(|k| {
            let n: f64 = noise.sample(rng);
            if buffer[k] {
                ((reward[k] - lo) / span + n).max(0.0)
            } else {
                0.0
            }
        })
        .collect()
}

/// true where a cell is at least `margin` cells (Chebyshev) from the edge and from land.
pub fn safety_buffer(grid: &Grid, water: &[bool], margin: usize) -> Vec<bool> {
    let mut ok: Vec<bool> = (0..grid.len())
        .map(|k| {
            let (i, j) = grid.cell(k);
            i >= margin && j >= margin && i + margin < grid.cols && j + margin < grid.rows
        })
        .collect();
    for k in (0..grid.len()).filter(|&k| !water[k]) {
        let (i, j) = grid.cell(k);
        for jj in j.saturating_sub(margin)..=(j + margin).min(grid.rows - 1) {
            for ii in i.saturating_sub(margin)..=(i + margin).min(grid.cols - 1) {
                ok[grid.index(ii, jj)] = false;
            }
        }
    }
    ok
}

/// Rejection sampling: draw a cell uniformly, accept it with probability L / max L, until
/// `count` unique cells (or every cell with L > 0) are drawn. Returns (cell, L).
pub fn rejection_sample(grid: &Grid, lik: &[f64], count: usize, rng: &mut impl Rng) -> Vec<(Cell, f64)> {
    let max = lik.iter().copied().fold(0.0, f64::max);
    let positive = lik.iter().filter(|&&l| l > 0.0).count();
    let want = count.min(positive);
    let mut taken = vec![false; grid.len()];
    let mut out = Vec::with_capacity(want);
    if max <= 0.0 {
        return out;
    }
    while out.len() < want {
        let k = rng.random_range(0..grid.len());
        if !taken[k] && lik[k] > 0.0 && rng.random::<f64>() * max < lik[k] {
            taken[k] = true;
            out.push((grid.cell(k), lik[k]));
        }
    }
    out
}

/// Non-maximum suppression: repeatedly keep the highest-valued candidate and drop the
/// others within `radius_cells` of it, until `keep` are kept or none are left.
pub fn non_maximum_suppression(candidates: &[(Cell, f64)], radius_cells: f64, keep: usize) -> Vec<(Cell, f64)> {
    let mut sorted = candidates.to_vec();
    sorted.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut kept: Vec<(Cell, f64)> = Vec::new();
    let r2 = radius_cells * radius_cells;
    for c in sorted {
        if kept.len() >= keep {
            break;
        }
        let far = kept.iter().all(|k| {
            let (di, dj) = (k.0.0 as f64 - c.0.0 as f64, k.0.1 as f64 - c.0.1 as f64);
            di * di + dj * dj > r2
        });
        if far {
            kept.push(c);
        }
    }
    kept
}

/// The whole proposal stage: likelihood, sampling, NMS, trajectory scores under the
/// estimate (R summed over the distinct cells each trajectory visits); the `top` best by
/// score, best first.
pub fn propose(estimate: &FlowField, reward: &[f64], params: &ProposalParams, rng: &mut impl Rng) -> Vec<Proposal> {
    let grid = *estimate.grid();
    let lik = likelihood(&grid, estimate.water(), reward, params, rng);
    let drawn = rejection_sample(&grid, &lik, params.draws, rng);
    let survivors = non_maximum_suppression(&drawn, params.nms_radius_cells, params.nms_keep);
    let starts: Vec<Point> = survivors.iter().map(|(c, _)| grid.cell_centre(c.0, c.1)).collect();
    let tracks = predicted_cells(estimate, &starts, params.horizon_s, params.dt_s);
    let mut proposals: Vec<Proposal> = survivors
        .iter()
        .zip(tracks)
        .map(|(&(cell, likelihood), cells)| Proposal {
            cell,
            likelihood,
            score: cells.iter().map(|&k| reward[k]).sum(),
            trajectory_cells: cells,
        })
        .collect();
    proposals.sort_by(|a, b| b.score.total_cmp(&a.score).then(a.cell.cmp(&b.cell)));
    proposals.truncate(params.top);
    proposals
}

#[cfg(test)]
mod tests {
    use super::*;
    use driftfleet_ocean::synthetic;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn rejection_sampling_follows_the_likelihood() {
        // Two halves with likelihood 1 and 3: among unique draws from a large grid (few
        // draws relative to cells), about 3/4 come from the heavy half.
        let g = Grid::new(200, 100, 1.0, Point::default()).unwrap();
        let lik: Vec<f64> = (0..g.len())
            .map(|k| if g.cell(k).0 < 100 { 1.0 } else { 3.0 })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(42);
        let draws = rejection_sample(&g, &lik, 1000, &mut rng);
        assert_eq!(draws.len(), 1000);
        let heavy = draws.iter().filter(|(c, _)| c.0 >= 100).count() as f64 / 1000.0;
        // Binomial sd at p = 0.75, n = 1000: 0.014; allow 4 sd.
        assert!((heavy - 0.75).abs() < 0.055, "heavy fraction {heavy}");
        let mut unique = draws.iter().map(|d| d.0).collect::<Vec<_>>();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), 1000);
        // A likelihood with fewer positive cells than asked gives all of them.
        let few: Vec<f64> = (0..g.len()).map(|k| if k < 7 { 1.0 } else { 0.0 }).collect();
        assert_eq!(rejection_sample(&g, &few, 1000, &mut rng).len(), 7);
    }

    #[test]
    fn nms_keeps_spatially_separated_points() {
        let cands: Vec<(Cell, f64)> = (0..100)
            .map(|k| (((k * 7) % 50, (k * 3) % 40), (k % 13) as f64))
            .collect();
        let kept = non_maximum_suppression(&cands, 8.0, 20);
        assert!(!kept.is_empty() && kept.len() <= 20);
        for (a, x) in kept.iter().enumerate() {
            for y in &kept[a + 1..] {
                let d2 = (x.0.0 as f64 - y.0.0 as f64).powi(2) + (x.0.1 as f64 - y.0.1 as f64).powi(2);
                assert!(d2 > 64.0, "{x:?} and {y:?} are within the radius");
            }
        }
        let best = cands.iter().map(|c| c.1).fold(f64::MIN, f64::max);
        assert_eq!(kept[0].1, best);
    }

    #[test]
    fn a_proposal_scores_each_cell_its_track_visits_once() {
        // Still water: every proposal's predicted drifter stays in its cell, so its score
        // is that one cell's reward, not 2,880 times it.
        let g = Grid::PAPER;
        let f = synthetic::uniform(&g, 0.0, 0.0).unwrap();
        let reward: Vec<f64> = (0..g.len())
            .map(|k| 0.5 + 0.4 * ((k * 7919) % 100) as f64 / 100.0)
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let props = propose(&f, &reward, &ProposalParams::default(), &mut rng);
        assert!(!props.is_empty());
        for p in &props {
            assert_eq!(p.trajectory_cells, vec![g.index(p.cell.0, p.cell.1)]);
            assert_eq!(p.score, reward[g.index(p.cell.0, p.cell.1)]);
        }
        // A moving one sums its distinct cells: 0.2 m/s for 4 h crosses the region once.
        let f = synthetic::uniform(&g, 0.2, 0.0).unwrap();
        let props = propose(&f, &vec![1.0; g.len()], &ProposalParams::default(), &mut rng);
        for p in &props {
            let mut cells = p.trajectory_cells.clone();
            cells.sort();
            cells.dedup();
            assert_eq!(cells.len(), p.trajectory_cells.len());
            assert_eq!(p.score, cells.len() as f64);
            assert!(
                p.score <= (g.cols - p.cell.0) as f64 + 1.0,
                "{} cells east of {:?}",
                p.score,
                p.cell
            );
        }
    }

    #[test]
    fn the_buffer_keeps_proposals_off_edges_and_land() {
        let g = Grid::PAPER;
        let f = synthetic::double_gyre(&g, 0.3).unwrap();
        let mut land = vec![false; g.len()];
        land[g.index(80, 50)] = true;
        let f = f.with_land(&land).unwrap();
        let reward = vec![1.0; g.len()];
        let p = ProposalParams::default();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let props = propose(&f, &reward, &p, &mut rng);
        assert_eq!(props.len(), 10);
        for q in &props {
            let (i, j) = q.cell;
            assert!(i >= 5 && j >= 5 && i + 5 < 155 && j + 5 < 100, "{i}, {j}");
            assert!(i.abs_diff(80) > 5 || j.abs_diff(50) > 5, "{i}, {j} too near land");
        }
        assert!(props.windows(2).all(|w| w[0].score >= w[1].score));
    }
}
