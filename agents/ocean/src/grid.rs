//! Grid geometry: where cells are, which cell a point is in, and the domain of valid
//! interpolation (the hull of the cell centres).

use crate::OceanError;

/// A position in the run's local metric frame (metres).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Point {
    pub x_m: f64,
    pub y_m: f64,
}

impl Point {
    pub const fn new(x_m: f64, y_m: f64) -> Self {
        Self { x_m, y_m }
    }

    pub fn distance_m(self, other: Point) -> f64 {
        (self.x_m - other.x_m).hypot(self.y_m - other.y_m)
    }
}

/// A regular grid of square cells.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Grid {
    pub cols: usize,
    pub rows: usize,
    pub cell_size_m: f64,
    /// Lower-left corner of cell (0, 0).
    pub origin: Point,
}

impl Grid {
    /// The paper's survey grid: 155 columns × 100 rows of 5 m cells, origin at (0, 0).
    pub const PAPER: Grid = Grid {
        cols: 155,
        rows: 100,
        cell_size_m: 5.0,
        origin: Point::new(0.0, 0.0),
    };

    /// The most cells a grid may have (4096 × 4096): every per-cell array of a field, the
    /// GP and the planner is allocated at this size, so larger requests are refused up
    /// front rather than aborting on allocation.
    pub const MAX_CELLS: usize = 1 << 24;

    pub fn new(cols: usize, rows: usize, cell_size_m: f64, origin: Point) -> Result<Self, OceanError> {
        if cols < 2 || rows < 2 {
            return Err(OceanError::Grid(format!(
                "{cols} columns × {rows} rows; bilinear interpolation needs at least 2 × 2 cells"
            )));
        }
        if cols.checked_mul(rows).is_none_or(|n| n > Self::MAX_CELLS) {
            return Err(OceanError::Grid(format!(
                "{cols} columns × {rows} rows; at most {} cells (e.g. 4096 × 4096) are supported",
                Self::MAX_CELLS
            )));
        }
        if !(cell_size_m.is_finite() && cell_size_m > 0.0) {
            return Err(OceanError::Grid(format!(
                "cell size {cell_size_m} m; expected a positive finite number of metres"
            )));
        }
        if !(origin.x_m.is_finite() && origin.y_m.is_finite()) {
            return Err(OceanError::Grid(format!(
                "origin ({}, {}) is not finite",
                origin.x_m, origin.y_m
            )));
        }
        Ok(Self {
            cols,
            rows,
            cell_size_m,
            origin,
        })
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.cols * self.rows
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row-major index of cell (i, j).
    #[inline]
    pub fn index(&self, i: usize, j: usize) -> usize {
        j * self.cols + i
    }

    /// (i, j) of a row-major index.
    #[inline]
    pub fn cell(&self, index: usize) -> (usize, usize) {
        (index % self.cols, index / self.cols)
    }

    pub fn cell_centre(&self, i: usize, j: usize) -> Point {
        Point::new(
            self.origin.x_m + (i as f64 + 0.5) * self.cell_size_m,
            self.origin.y_m + (j as f64 + 0.5) * self.cell_size_m,
        )
    }

    /// The cell centres along x (m), one per column: a grid's x coordinate.
    pub fn centres_x_m(&self) -> Vec<f64> {
        (0..self.cols).map(|i| self.cell_centre(i, 0).x_m).collect()
    }

    /// The cell centres along y (m), one per row: a grid's y coordinate.
    pub fn centres_y_m(&self) -> Vec<f64> {
        (0..self.rows).map(|j| self.cell_centre(0, j).y_m).collect()
    }

    pub fn width_m(&self) -> f64 {
        self.cols as f64 * self.cell_size_m
    }

    pub fn height_m(&self) -> f64 {
        self.rows as f64 * self.cell_size_m
    }

    /// The cell that contains `p`, or `None` outside the grid's cells.
    #[inline]
    pub fn cell_of(&self, p: Point) -> Option<(usize, usize)> {
        let fx = (p.x_m - self.origin.x_m) / self.cell_size_m;
        let fy = (p.y_m - self.origin.y_m) / self.cell_size_m;
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (i, j) = (fx as usize, fy as usize);
        // A point exactly on the far edge belongs to the last cell.
        let i = if i == self.cols && fx == self.cols as f64 {
            i - 1
        } else {
            i
        };
        let j = if j == self.rows && fy == self.rows as f64 {
            j - 1
        } else {
            j
        };
        (i < self.cols && j < self.rows).then_some((i, j))
    }

    /// Whether `p` lies in the hull of the cell centres (inclusive), the domain where
    /// bilinear interpolation is defined and trajectories are alive.
    #[inline]
    pub fn in_domain(&self, p: Point) -> bool {
        let half = 0.5 * self.cell_size_m;
        let (x0, y0) = (self.origin.x_m + half, self.origin.y_m + half);
        let x1 = x0 + (self.cols - 1) as f64 * self.cell_size_m;
        let y1 = y0 + (self.rows - 1) as f64 * self.cell_size_m;
        p.x_m >= x0 && p.x_m <= x1 && p.y_m >= y0 && p.y_m <= y1
    }

    /// The 8-connected neighbours of cell (i, j) that lie on the grid.
    pub fn neighbours8(&self, i: usize, j: usize) -> impl Iterator<Item = (usize, usize)> + '_ {
        const D: [(isize, isize); 8] = [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)];
        D.iter().filter_map(move |&(di, dj)| {
            let ni = i as isize + di;
            let nj = j as isize + dj;
            (ni >= 0 && nj >= 0 && (ni as usize) < self.cols && (nj as usize) < self.rows)
                .then_some((ni as usize, nj as usize))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_and_domain_follow_the_reference_conventions() {
        let g = Grid::PAPER;
        assert_eq!(g.cell_centre(0, 0), Point::new(2.5, 2.5));
        assert_eq!(g.cell_of(Point::new(4.99, 0.01)), Some((0, 0)));
        assert_eq!(g.cell_of(Point::new(775.0, 500.0)), Some((154, 99)));
        assert_eq!(g.cell_of(Point::new(-0.01, 3.0)), None);
        assert!(g.in_domain(Point::new(2.5, 497.5)));
        assert!(!g.in_domain(Point::new(2.4, 100.0)));
        assert!(!g.in_domain(Point::new(f64::NAN, 100.0)));
        assert_eq!(g.neighbours8(0, 0).count(), 3);
        assert_eq!(g.neighbours8(5, 5).count(), 8);
    }

    #[test]
    fn bad_geometry_is_rejected_with_the_value() {
        let e = Grid::new(1, 10, 5.0, Point::default()).unwrap_err();
        assert!(e.to_string().contains("1 columns"), "{e}");
        let e = Grid::new(10, 10, -5.0, Point::default()).unwrap_err();
        assert!(e.to_string().contains("-5"), "{e}");
        let e = Grid::new(usize::MAX, 3, 5.0, Point::default()).unwrap_err();
        assert!(e.to_string().contains("at most 16777216 cells"), "{e}");
        let e = Grid::new(4097, 4096, 5.0, Point::default()).unwrap_err();
        assert!(e.to_string().contains("4097 columns"), "{e}");
        assert!(Grid::new(4096, 4096, 5.0, Point::default()).is_ok());
    }
}
