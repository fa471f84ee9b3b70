//! Value iteration over the grid MDP: states are water cells, 8 deterministic moves to
//! neighbouring water cells, reward R(s') of the cell entered, discount γ.
//!
//! V(s) = max over valid neighbours s' of [R(s') + γ V(s')]. A cold solve runs Jacobi
//! sweeps (vectorised as 3-cell max filters) until the largest change is below `tol`; then
//! ‖V − V*‖∞ ≤ tol · γ / (1 − γ) (the standard contraction bound; 1.9e-5 for γ = 0.95 and
//! tol = 1e-6). After a reward change at a few cells, [`ValueIteration::set_reward`]
//! re-solves warm by propagating changes from those cells only (asynchronous value
//! iteration on a work list, same fixed point and bound).

use std::collections::VecDeque;

use driftfleet_ocean::Grid;

use crate::visit::VisitModel;

/// max without NaN propagation (no NaN can arise here), so it compiles to one instruction
/// and the sweeps vectorise.
#[inline(always)]
fn fmax(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// A grid cell (column i, row j).
pub type Cell = (usize, usize);

/// Discount and stopping tolerance.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViParams {
    /// Discount per straight move.
    pub gamma: f64,
    pub tol: f64,
    /// Discount a diagonal move by γ^√2 (it takes √2 times as long) rather than γ, so
    /// values count reward per time rather than per move. Off in the paper's planner.
    pub discount_by_time: bool,
}

impl Default for ViParams {
    fn default() -> Self {
        Self {
            gamma: 0.95,
            tol: 1e-6,
            discount_by_time: false,
        }
    }
}

impl ViParams {
    /// The discount of a diagonal move.
    pub fn gamma_diagonal(&self) -> f64 {
        if self.discount_by_time {
            self.gamma.powf(std::f64::consts::SQRT_2)
        } else {
            self.gamma
        }
    }

    /// The bound on ‖V − V*‖∞ once the largest change of a sweep is below `tol`.
    pub fn error_bound(&self) -> f64 {
        self.tol * self.gamma / (1.0 - self.gamma)
    }
}

/// Values and rewards on a padded grid: a border of blocked cells lets every interior
/// cell read its 8 neighbours without bounds checks.
#[derive(Debug, Clone)]
pub struct ValueIteration {
    grid: Grid,
    params: ViParams,
    /// Padded width (cols + 2).
    pw: usize,
    /// R and V at padded indices; blocked cells (land, border) have `open = false`.
    reward: Vec<f64>,
    value: Vec<f64>,
    open: Vec<bool>,
    offsets: [isize; 8],
    /// The discount of the move to each offset (diagonals at 0, 2, 5, 7).
    gammas: [f64; 8],
    /// Sweeps of the last cold solve and cell updates of the last warm one.
    pub last_sweeps: usize,
    pub last_updates: usize,
}

impl ValueIteration {
    /// Solves from cold for reward `reward` (row-major over the grid; land ignored).
    pub fn new(grid: Grid, water: &[bool], reward: &[f64], params: ViParams) -> Self {
        let pw = grid.cols + 2;
        let ph = grid.rows + 2;
        let mut vi = Self {
            grid,
            params,
            pw,
            reward: vec![0.0; pw * ph],
            value: vec![0.0; pw * ph],
            open: vec![false; pw * ph],
            offsets: [
                -(pw as isize) - 1,
                -(pw as isize),
                -(pw as isize) + 1,
                -1,
                1,
                pw as isize - 1,
                pw as isize,
                pw as isize + 1,
            ],
            gammas: {
                let (s, d) = (params.gamma, params.gamma_diagonal());
                [d, s, d, s, s, d, s, d]
            },
            last_sweeps: 0,
            last_updates: 0,
        };
        for j in 0..grid.rows {
            for i in 0..grid.cols {
                let k = grid.index(i, j);
                let p = vi.padded(i, j);
                vi.open[p] = water[k];
                vi.reward[p] = if water[k] { reward[k] } else { 0.0 };
            }
        }
        vi.solve_cold();
        vi
    }

    #[inline]
    fn padded(&self, i: usize, j: usize) -> usize {
        (j + 1) * self.pw + i + 1
    }

    /// The Bellman backup at padded index p: best R(s') + γ V(s') over open neighbours, or
    /// 0 for a cell with no open neighbour.
    #[inline]
    fn backup(&self, p: usize) -> f64 {
        let mut best = f64::NEG_INFINITY;
        for (n, &o) in self.offsets.iter().enumerate() {
            let q = (p as isize + o) as usize;
            if self.open[q] {
                best = best.max(self.reward[q] + self.gammas[n] * self.value[q]);
            }
        }
        if best == f64::NEG_INFINITY { 0.0 } else { best }
    }

    /// Jacobi sweeps until the largest change is below `tol`, from the best-2-cycle lower
    /// bound. On x86-64 machines with AVX2 the same code is compiled for it (the
    /// operations are exact IEEE max, add and multiply, so both paths give identical
    /// values).
    fn solve_cold(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe { self.solve_cold_avx2() };
            return;
        }
        self.solve_cold_body();
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn solve_cold_avx2(&mut self) {
        self.solve_cold_body();
    }

    #[inline(always)]
    fn solve_cold_body(&mut self) {
        self.start_from_best_cycle();
        let mut sweeps = 0;
        loop {
            let delta = self.sweep();
            sweeps += 1;
            if delta < self.params.tol || sweeps > 100_000 {
                break;
            }
        }
        self.last_sweeps = sweeps;
    }

    /// V₀(s) = max over open neighbours s' of (R(s') + γR(s)) / (1 − γ²) (γ the move's
    /// discount), the value of shuttling between s and its best neighbour for ever: a
    /// policy's value, so a lower bound on V* with V₀ ≤ T V₀, and close to V* wherever the
    /// best cycle is local (all of an unexplored region). Starting there saves the sweeps
    /// that would build it up from 0.
    #[inline(always)]
    fn start_from_best_cycle(&mut self) {
        let w = self.pw;
        let len = self.value.len();
        let (gs, gd) = (self.params.gamma, self.params.gamma_diagonal());
        let (ss, sd) = (1.0 / (1.0 - gs * gs), 1.0 / (1.0 - gd * gd));
        let r: Vec<f64> = self
            .reward
            .iter()
            .zip(&self.open)
            .map(|(&r, &o)| if o { r } else { f64::NEG_INFINITY })
            .collect();
        // The best diagonal neighbour's R comes from the row above or below: the max of
        // each cell's left and right neighbours there.
        let mut h = vec![f64::NEG_INFINITY; len];
        for ((h, a), c) in h[1..len - 1].iter_mut().zip(&r[..len - 2]).zip(&r[2..]) {
            *h = fmax(*a, *c);
        }
        let inner = w + 1..len - w - 1;
        let (up, down) = (&r[1..len - 2 * w - 1], &r[2 * w + 1..len - 1]);
        let (left, right) = (&r[w..len - w - 2], &r[w + 2..len - w]);
        let (dup, ddown) = (&h[1..len - 2 * w - 1], &h[2 * w + 1..len - 1]);
        for ((((v, (&open, &own)), (&u, &d)), (&l, &rt)), (&du, &dd)) in self.value[inner.clone()]
            .iter_mut()
            .zip(self.open[inner.clone()].iter().zip(&self.reward[inner]))
            .zip(up.iter().zip(down))
            .zip(left.iter().zip(right))
            .zip(dup.iter().zip(ddown))
        {
            let straight = fmax(fmax(u, d), fmax(l, rt));
            let diagonal = fmax(du, dd);
            let best = fmax((straight + gs * own) * ss, (diagonal + gd * own) * sd);
            *v = if open && best > f64::NEG_INFINITY { best } else { 0.0 };
        }
    }

    /// One Jacobi sweep, V'(s) = max over open neighbours s' of R(s') + γV(s') (γ the
    /// move's discount), row by row with rolling three-row buffers so the sweep reads R and
    /// V once from memory: per row Qs = R + γV and Qd = R + γ_diag·V (−∞ at blocked cells)
    /// and Hd = the max of each cell's left and right Qd; then V' = max(Qs above, Qs below,
    /// Qs left, Qs right, Hd above, Hd below). The buffers hold values from before the
    /// sweep, so it is exactly Jacobi. Returns the largest change.
    #[inline(always)]
    fn sweep(&mut self) -> f64 {
        let w = self.pw;
        let rows = self.value.len() / w;
        let (gs, gd) = (self.params.gamma, self.params.gamma_diagonal());
        // Qs and Hd of one row.
        let row_of = |reward: &[f64], value: &[f64], open: &[bool], qs: &mut [f64], qd: &mut [f64], hd: &mut [f64]| {
            for (((qs, qd), (&r, &v)), &o) in qs.iter_mut().zip(qd.iter_mut()).zip(reward.iter().zip(value)).zip(open) {
                (*qs, *qd) = if o {
                    (r + gs * v, r + gd * v)
                } else {
                    (f64::NEG_INFINITY, f64::NEG_INFINITY)
                };
            }
            for ((h, a), c) in hd[1..w - 1].iter_mut().zip(&qd[..w - 2]).zip(&qd[2..]) {
                *h = fmax(*a, *c);
            }
        };
        let blocked = vec![f64::NEG_INFINITY; w];
        let mut qd = blocked.clone();
        // Row 0 is border: Q and H there are −∞.
        let (mut qs_up, mut hd_up) = (blocked.clone(), blocked.clone());
        let (mut qs_here, mut hd_here) = (blocked.clone(), blocked.clone());
        let (mut qs_down, mut hd_down) = (blocked.clone(), blocked.clone());
        row_of(
            &self.reward[w..2 * w],
            &self.value[w..2 * w],
            &self.open[w..2 * w],
            &mut qs_here,
            &mut qd,
            &mut hd_here,
        );
        let mut delta = 0.0f64;
        for row in 1..rows - 1 {
            let below = (row + 1) * w..(row + 2) * w;
            if row + 1 < rows - 1 {
                row_of(
                    &self.reward[below.clone()],
                    &self.value[below.clone()],
                    &self.open[below],
                    &mut qs_down,
                    &mut qd,
                    &mut hd_down,
                );
            } else {
                qs_down.copy_from_slice(&blocked);
                hd_down.copy_from_slice(&blocked);
            }
            let at = row * w + 1..(row + 1) * w - 1;
            for ((((v, &open), (&u, &d)), (&l, &r)), (&du, &dd)) in self.value[at.clone()]
                .iter_mut()
                .zip(&self.open[at])
                .zip(qs_up[1..w - 1].iter().zip(&qs_down[1..w - 1]))
                .zip(qs_here[..w - 2].iter().zip(&qs_here[2..]))
                .zip(hd_up[1..w - 1].iter().zip(&hd_down[1..w - 1]))
            {
                let best = fmax(fmax(fmax(u, d), fmax(l, r)), fmax(du, dd));
                // Blocked, or no open neighbour: the cell earns nothing.
                let new = if open && best > f64::NEG_INFINITY { best } else { 0.0 };
                delta = fmax(delta, (new - *v).abs());
                *v = new;
            }
            // Move down a row; the row below's buffers are refilled next time round.
            std::mem::swap(&mut qs_up, &mut qs_here);
            std::mem::swap(&mut hd_up, &mut hd_here);
            std::mem::swap(&mut qs_here, &mut qs_down);
            std::mem::swap(&mut hd_here, &mut hd_down);
        }
        delta
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    pub fn params(&self) -> ViParams {
        self.params
    }

    pub fn is_open(&self, c: Cell) -> bool {
        c.0 < self.grid.cols && c.1 < self.grid.rows && self.open[self.padded(c.0, c.1)]
    }

    pub fn value(&self, c: Cell) -> f64 {
        self.value[self.padded(c.0, c.1)]
    }

    pub fn reward(&self, c: Cell) -> f64 {
        self.reward[self.padded(c.0, c.1)]
    }

    /// Sets R at one cell and re-solves warm from there.
    pub fn set_reward(&mut self, c: Cell, r: f64) {
        self.set_rewards(std::iter::once((c, r)));
    }

    /// Sets R at several cells and re-solves warm from all of them at once (asynchronous
    /// value iteration on a work list seeded with their open neighbours).
    pub fn set_rewards(&mut self, changes: impl IntoIterator<Item = (Cell, f64)>) {
        let mut queue: VecDeque<usize> = VecDeque::new();
        let mut queued = vec![false; self.value.len()];
        for (c, r) in changes {
            let p = self.padded(c.0, c.1);
            if !self.open[p] || self.reward[p] == r {
                continue;
            }
            self.reward[p] = r;
            // Every open neighbour of c may have used c as its best move.
            for &o in &self.offsets {
                let q = (p as isize + o) as usize;
                if self.open[q] && !queued[q] {
                    queued[q] = true;
                    queue.push_back(q);
                }
            }
        }
        let mut updates = 0;
        while let Some(q) = queue.pop_front() {
            queued[q] = false;
            let v = self.backup(q);
            updates += 1;
            if (v - self.value[q]).abs() >= self.params.tol {
                self.value[q] = v;
                for &o in &self.offsets {
                    let n = (q as isize + o) as usize;
                    if self.open[n] && !queued[n] {
                        queued[n] = true;
                        queue.push_back(n);
                    }
                }
            } else {
                self.value[q] = v;
            }
        }
        self.last_updates = updates;
    }

    /// The open neighbours of c.
    pub fn neighbours(&self, c: Cell) -> impl Iterator<Item = Cell> + '_ {
        self.grid.neighbours8(c.0, c.1).filter(move |&n| self.is_open(n))
    }

    /// The best move from c (largest R + γV), ties broken by neighbour order; None when
    /// c has no open neighbour.
    pub fn best_move(&self, c: Cell) -> Option<Cell> {
        let mut best: Option<(f64, Cell)> = None;
        for n in self.neighbours(c) {
            let diagonal = n.0 != c.0 && n.1 != c.1;
            let gamma = if diagonal {
                self.params.gamma_diagonal()
            } else {
                self.params.gamma
            };
            let q = self.reward(n) + gamma * self.value(n);
            if best.is_none_or(|(b, _)| q > b) {
                best = Some((q, n));
            }
        }
        best.map(|(_, n)| n)
    }

    /// A path of up to `steps` cells from `start` (not included): at each step the best
    /// move, then `visit` changes R for the sample taken in the cell entered (the paper
    /// negates that cell; see [`VisitModel`]) and the values are re-solved warm. Returns the
    /// cells and the sum of R at each cell as it was entered (its score).
    pub fn plan_path(&mut self, start: Cell, steps: usize, visit: &mut VisitModel<'_>) -> (Vec<Cell>, f64) {
        // A caller may ask for more steps than it will get (the ASV's time runs out first);
        // reserve no more than the grid could hold.
        let mut path = Vec::with_capacity(steps.min(self.grid.len()));
        let mut score = 0.0;
        let mut at = start;
        for _ in 0..steps {
            let Some(next) = self.best_move(at) else { break };
            score += self.reward(next);
            visit.visit(self, next);
            path.push(next);
            at = next;
        }
        (path, score)
    }
}

/// Travel time (s) of a path from `start` at `speed_mps`: r per straight move, √2·r per
/// diagonal one.
pub fn travel_time_s(grid: &Grid, start: Cell, path: &[Cell], speed_mps: f64) -> f64 {
    let mut at = start;
    let mut d = 0.0;
    for &c in path {
        let diagonal = at.0 != c.0 && at.1 != c.1;
        d += if diagonal { std::f64::consts::SQRT_2 } else { 1.0 } * grid.cell_size_m;
        at = c;
    }
    d / speed_mps
}

#[cfg(test)]
mod tests {
    use super::*;
    use driftfleet_ocean::Point;

    /// Brute force: the best discounted return over all move sequences of length `depth`
    /// (rewards fixed), plus the tail bound.
    fn brute(g: &Grid, water: &[bool], r: &[f64], c: Cell, depth: usize, gamma: f64) -> f64 {
        if depth == 0 {
            return 0.0;
        }
        let mut best = f64::NEG_INFINITY;
        for (ni, nj) in g.neighbours8(c.0, c.1) {
            let k = g.index(ni, nj);
            if water[k] {
                best = best.max(r[k] + gamma * brute(g, water, r, (ni, nj), depth - 1, gamma));
            }
        }
        if best == f64::NEG_INFINITY { 0.0 } else { best }
    }

    #[test]
    fn values_match_a_brute_force_optimum() {
        let g = Grid::new(4, 3, 5.0, Point::default()).unwrap();
        let mut water = vec![true; 12];
        water[5] = false;
        let r: Vec<f64> = (0..12).map(|k| ((k * 7) % 5) as f64 * 0.2).collect();
        let p = ViParams {
            gamma: 0.5,
            tol: 1e-12,
            discount_by_time: false,
        };
        let vi = ValueIteration::new(g, &water, &r, p);
        // With γ = 0.5 the tail after 12 moves is ≤ 0.5¹² · max R / (1 − γ) < 1e-3.
        for k in 0..12 {
            if !water[k] {
                continue;
            }
            let c = g.cell(k);
            let b = brute(&g, &water, &r, c, 12, 0.5);
            assert!((vi.value(c) - b).abs() < 1e-3, "{c:?}: vi {} brute {b}", vi.value(c));
        }
    }

    /// Plain Jacobi from V = 0 over the unpadded grid, iterated far below the solver's
    /// tolerance: the reference fixed point.
    fn plain_jacobi(g: &Grid, water: &[bool], r: &[f64], p: ViParams) -> Vec<f64> {
        let mut v = vec![0.0; g.len()];
        loop {
            let mut next = vec![0.0; g.len()];
            let mut delta = 0.0f64;
            for k in (0..g.len()).filter(|&k| water[k]) {
                let (i, j) = g.cell(k);
                let best = g
                    .neighbours8(i, j)
                    .filter(|&(a, b)| water[g.index(a, b)])
                    .map(|(a, b)| {
                        let gamma = if a != i && b != j { p.gamma_diagonal() } else { p.gamma };
                        r[g.index(a, b)] + gamma * v[g.index(a, b)]
                    })
                    .fold(f64::NEG_INFINITY, f64::max);
                next[k] = if best.is_finite() { best } else { 0.0 };
                delta = delta.max((next[k] - v[k]).abs());
            }
            v = next;
            if delta < 1e-13 {
                return v;
            }
        }
    }

    #[test]
    fn cold_solves_reach_plain_jacobis_fixed_point_within_the_bound() {
        let g = Grid::new(30, 20, 5.0, Point::default()).unwrap();
        let water: Vec<bool> = (0..g.len()).map(|k| k % 23 != 4 && g.cell(k) != (7, 7)).collect();
        for (name, r) in [
            (
                "noise",
                (0..g.len())
                    .map(|k| ((k * 2_654_435_761usize) % 1000) as f64 / 1000.0)
                    .collect::<Vec<f64>>(),
            ),
            (
                "signed",
                (0..g.len())
                    .map(|k| ((k * 40_503usize) % 997) as f64 / 498.0 - 1.2)
                    .collect(),
            ),
            (
                "smooth",
                (0..g.len()).map(|k| (g.cell(k).0 as f64 / 30.0).powi(2)).collect(),
            ),
        ] {
            for p in [
                ViParams::default(),
                ViParams {
                    discount_by_time: true,
                    ..ViParams::default()
                },
            ] {
                let vi = ValueIteration::new(g, &water, &r, p);
                let reference = plain_jacobi(&g, &water, &r, p);
                for k in (0..g.len()).filter(|&k| water[k]) {
                    let c = g.cell(k);
                    assert!(
                        (vi.value(c) - reference[k]).abs() <= p.error_bound(),
                        "{name} {c:?}: {} vs {}",
                        vi.value(c),
                        reference[k]
                    );
                }
                // The portable build of the solver gives the same values bit for bit.
                let mut portable = vi.clone();
                portable.solve_cold_body();
                for k in 0..g.len() {
                    assert_eq!(
                        vi.value(g.cell(k)).to_bits(),
                        portable.value(g.cell(k)).to_bits(),
                        "{name} {k}"
                    );
                }
            }
        }
    }

    #[test]
    fn warm_updates_reach_the_cold_fixed_point() {
        let g = Grid::new(30, 20, 5.0, Point::default()).unwrap();
        let water: Vec<bool> = (0..g.len()).map(|k| k % 37 != 5).collect();
        let r: Vec<f64> = (0..g.len())
            .map(|k| ((k * 2_654_435_761usize) % 1000) as f64 / 1000.0)
            .collect();
        let mut warm = ValueIteration::new(g, &water, &r, ViParams::default());
        let mut r2 = r.clone();
        for &c in &[(3, 4), (10, 10), (29, 19)] {
            let k = g.index(c.0, c.1);
            r2[k] = -r2[k];
            warm.set_reward(c, r2[k]);
        }
        let cold = ValueIteration::new(g, &water, &r2, ViParams::default());
        let bound = 2.0 * ViParams::default().error_bound();
        for k in 0..g.len() {
            let c = g.cell(k);
            assert!((warm.value(c) - cold.value(c)).abs() <= bound, "{c:?}");
        }
    }

    #[test]
    fn paths_stay_on_the_grid_and_off_land_and_do_not_revisit_rewarding_cells() {
        let g = Grid::new(20, 12, 5.0, Point::default()).unwrap();
        let water: Vec<bool> = (0..g.len()).map(|k| !(g.cell(k).0 == 8 && g.cell(k).1 < 9)).collect();
        let r = vec![1.0; g.len()];
        let mut vi = ValueIteration::new(g, &water, &r, ViParams::default());
        let (path, score) = vi.plan_path((0, 0), 60, &mut VisitModel::Negate);
        assert_eq!(path.len(), 60);
        let mut at = (0usize, 0usize);
        for &c in &path {
            assert!(
                c.0 < 20 && c.1 < 12 && water[g.index(c.0, c.1)],
                "{c:?} is off the grid or on land"
            );
            assert!(
                at.0.abs_diff(c.0) <= 1 && at.1.abs_diff(c.1) <= 1 && at != c,
                "not a move: {at:?} → {c:?}"
            );
            at = c;
        }
        // All-ones reward: the path keeps finding unvisited cells, each worth 1.
        assert_eq!(score, 60.0);
        let t = travel_time_s(&g, (0, 0), &path[..2], 1.0);
        assert!((10.0..=2.0 * 5.0 * std::f64::consts::SQRT_2).contains(&t));
    }
}
