//! Routes that are not value iteration: shortest paths between cells, the start
//! manoeuvre and the lawnmower (boustrophedon) baseline.

use std::collections::VecDeque;
use std::ops::Range;

use driftfleet_ocean::Grid;

use crate::Cell;

/// A shortest 8-connected path over water from `from` to `to` (excluding `from`), by
/// number of moves; ties go to the first neighbour in grid order. None if unreachable.
pub fn shortest_path(grid: &Grid, water: &[bool], from: Cell, to: Cell) -> Option<Vec<Cell>> {
    if from == to {
        return Some(Vec::new());
    }
    let mut prev = vec![usize::MAX; grid.len()];
    let start = grid.index(from.0, from.1);
    let goal = grid.index(to.0, to.1);
    if !water[goal] {
        return None;
    }
    prev[start] = start;
    let mut queue = VecDeque::from([start]);
    while let Some(k) = queue.pop_front() {
        if k == goal {
            break;
        }
        let (i, j) = grid.cell(k);
        for (ni, nj) in grid.neighbours8(i, j) {
            let n = grid.index(ni, nj);
            if water[n] && prev[n] == usize::MAX {
                prev[n] = k;
                queue.push_back(n);
            }
        }
    }
    if prev[goal] == usize::MAX {
        return None;
    }
    let mut path = Vec::new();
    let mut k = goal;
    while k != start {
        path.push(grid.cell(k));
        k = prev[k];
    }
    path.reverse();
    Some(path)
}

/// A straight run of 8-connected moves from `from` towards `to` (excluding `from`); falls
/// back to [`shortest_path`] where the line crosses land.
pub fn straight_line(grid: &Grid, water: &[bool], from: Cell, to: Cell) -> Option<Vec<Cell>> {
    let (dx, dy) = (to.0 as f64 - from.0 as f64, to.1 as f64 - from.1 as f64);
    let n = dx.abs().max(dy.abs()) as usize;
    let line: Vec<Cell> = (1..=n)
        .map(|t| {
            let f = t as f64 / n as f64;
            (
                (from.0 as f64 + f * dx).round() as usize,
                (from.1 as f64 + f * dy).round() as usize,
            )
        })
        .collect();
    if line.iter().all(|&(i, j)| water[grid.index(i, j)]) {
        Some(line)
    } else {
        shortest_path(grid, water, from, to)
    }
}

/// The paper's start: from cell (0, 0) drive 75 % of the way to the diagonal corner.
pub fn start_manoeuvre(grid: &Grid, water: &[bool]) -> Option<Vec<Cell>> {
    start_manoeuvre_in(grid, water, (0, 0), 0..grid.cols)
}

/// One vehicle's start in a fleet: from `start`, 75 % of the way across its strip of
/// columns `strip` to the row 75 % of the way up (the paper's start for the whole width
/// from (0, 0)).
pub fn start_manoeuvre_in(grid: &Grid, water: &[bool], start: Cell, strip: Range<usize>) -> Option<Vec<Cell>> {
    let width = strip.len().max(1);
    let target = (
        strip.start + (0.75 * (width - 1) as f64).round() as usize,
        (0.75 * (grid.rows - 1) as f64).round() as usize,
    );
    straight_line(grid, water, start, target)
}

/// Boustrophedon from cell (0, 0): lanes along x, `lane_spacing_cells` apart (the first
/// at row 0), joined along y, as one path of moves over water (land detoured by shortest
/// paths). Runs lanes until the grid is covered; callers cut it to their time budget.
pub fn lawnmower(grid: &Grid, water: &[bool], lane_spacing_cells: usize) -> Vec<Cell> {
    lawnmower_in(grid, water, (0, 0), 0..grid.cols, lane_spacing_cells)
}

/// One vehicle's lawnmower in a fleet: the boustrophedon of [`lawnmower`] over the columns
/// `strip` only, driven from `start` (the first lane's first waypoint is reached from there).
pub fn lawnmower_in(
    grid: &Grid,
    water: &[bool],
    start: Cell,
    strip: Range<usize>,
    lane_spacing_cells: usize,
) -> Vec<Cell> {
    let spacing = lane_spacing_cells.max(1);
    let (lo, hi) = (strip.start.min(grid.cols - 1), strip.end.clamp(1, grid.cols) - 1);
    let hi = hi.max(lo);
    let mut waypoints = Vec::new();
    let mut j = 0;
    let mut eastward = true;
    while j < grid.rows {
        let (a, b) = if eastward { (lo, hi) } else { (hi, lo) };
        waypoints.push((a, j));
        waypoints.push((b, j));
        eastward = !eastward;
        j += spacing;
    }
    let mut path = Vec::new();
    let mut at = start;
    for w in waypoints {
        // A waypoint on land is replaced by the nearest water cell of its row in the strip.
        let w = nearest_water_in_row(grid, water, w, lo..hi + 1).unwrap_or(at);
        if let Some(leg) = straight_line(grid, water, at, w) {
            path.extend(leg);
            at = w;
        }
    }
    path
}

fn nearest_water_in_row(grid: &Grid, water: &[bool], c: Cell, strip: Range<usize>) -> Option<Cell> {
    strip
        .filter(|&i| water[grid.index(i, c.1)])
        .min_by_key(|&i| i.abs_diff(c.0))
        .map(|i| (i, c.1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use driftfleet_ocean::Point;

    fn is_walk(start: Cell, path: &[Cell], grid: &Grid, water: &[bool]) -> bool {
        let mut at = start;
        path.iter().all(|&c| {
            let ok = at.0.abs_diff(c.0) <= 1 && at.1.abs_diff(c.1) <= 1 && at != c && water[grid.index(c.0, c.1)];
            at = c;
            ok
        })
    }

    #[test]
    fn shortest_paths_detour_land_with_the_fewest_moves() {
        let g = Grid::new(10, 6, 5.0, Point::default()).unwrap();
        let water: Vec<bool> = (0..g.len()).map(|k| !(g.cell(k).0 == 5 && g.cell(k).1 < 5)).collect();
        let p = shortest_path(&g, &water, (0, 0), (9, 0)).unwrap();
        assert!(is_walk((0, 0), &p, &g, &water));
        assert_eq!(p.last(), Some(&(9, 0)));
        // Around the wall's end at row 5: 5 diagonal moves up to (5, 5), 4 down, 1 down.
        assert_eq!(p.len(), 10);
        assert!(shortest_path(&g, &water, (0, 0), (5, 0)).is_none());
    }

    #[test]
    fn start_and_lawnmower_are_walks_over_water() {
        let g = Grid::PAPER;
        let mut water = vec![true; g.len()];
        water[g.index(153, 3)] = false;
        let s = start_manoeuvre(&g, &water).unwrap();
        assert_eq!(s.last(), Some(&(116, 74)));
        assert!(is_walk((0, 0), &s, &g, &water));
        let m = lawnmower(&g, &water, 10);
        assert!(is_walk((0, 0), &m, &g, &water));
        // Ten lanes of 154 moves plus nine joins of 10.
        assert_eq!(m.len(), 10 * 154 + 9 * 10);
    }
}
