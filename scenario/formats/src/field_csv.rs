//! Flow fields as CSV, one row per cell: `i,j,x_m,y_m,u_mps,v_mps` (the layout of
//! OpenDrift's reference `flow_field.csv`). Missing cells, or empty/NaN velocities, are
//! land. Cell size and origin come from the x_m, y_m columns, which must agree with i, j.

use std::collections::HashMap;
use std::io::Write;
use std::path::Path;

use driftfleet_ocean::{FlowField, Grid, Point};

use crate::FormatError;

const HEADER: [&str; 6] = ["i", "j", "x_m", "y_m", "u_mps", "v_mps"];

/// Column positions of `names` in `header`, or an error naming the missing one.
pub(crate) fn columns(path: &Path, header: &csv::StringRecord, names: &[&str]) -> Result<Vec<usize>, FormatError> {
    names
        .iter()
        .map(|n| {
            header.iter().position(|h| h.trim() == *n).ok_or_else(|| {
                FormatError::content(
                    path,
                    format!(
                        "no column `{n}`; the header has {:?} (expected {})",
                        header.iter().collect::<Vec<_>>(),
                        names.join(","),
                    ),
                )
            })
        })
        .collect()
}

/// A CSV reader over `path` that trims fields.
pub(crate) fn open(path: &Path) -> Result<csv::Reader<std::fs::File>, FormatError> {
    csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| match e.into_kind() {
            csv::ErrorKind::Io(io) => FormatError::io(path, io),
            other => FormatError::content(path, format!("{other:?}")),
        })
}

pub(crate) fn number(path: &Path, line: u64, name: &str, text: &str) -> Result<f64, FormatError> {
    text.trim()
        .parse::<f64>()
        .map_err(|_| FormatError::line(path, line, format!("`{name}` = {text:?} is not a number")))
}

pub fn read(path: &Path) -> Result<FlowField, FormatError> {
    let mut rdr = open(path)?;
    let header = rdr.headers().map_err(|e| FormatError::csv(path, e))?.clone();
    let col = columns(path, &header, &HEADER)?;
    struct Row {
        line: u64,
        i: usize,
        j: usize,
        x: f64,
        y: f64,
        u: f64,
        v: f64,
    }
    let mut rows = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| FormatError::csv(path, e))?;
        let line = rec.position().map_or(0, |p| p.line());
        let get = |k: usize| rec.get(col[k]).unwrap_or("");
        let index = |k: usize| -> Result<usize, FormatError> {
            get(k).parse::<usize>().map_err(|_| {
                FormatError::line(
                    path,
                    line,
                    format!("`{}` = {:?} is not a cell index (0, 1, 2, …)", HEADER[k], get(k)),
                )
            })
        };
        let vel = |k: usize| -> Result<f64, FormatError> {
            let t = get(k);
            if t.is_empty() {
                Ok(f64::NAN)
            } else {
                number(path, line, HEADER[k], t)
            }
        };
        rows.push(Row {
            line,
            i: index(0)?,
            j: index(1)?,
            x: number(path, line, "x_m", get(2))?,
            y: number(path, line, "y_m", get(3))?,
            u: vel(4)?,
            v: vel(5)?,
        });
    }
    if rows.is_empty() {
        return Err(FormatError::content(
            path,
            "no cells: the file has a header and no rows",
        ));
    }
    // The largest indices set the grid's size: bound it before anything is allocated, so
    // a stray huge index is an error naming its line, not an abort or a wrapped size.
    let widest = rows.iter().max_by_key(|r| r.i).expect("rows is not empty");
    let tallest = rows.iter().max_by_key(|r| r.j).expect("rows is not empty");
    let size = widest
        .i
        .checked_add(1)
        .zip(tallest.j.checked_add(1))
        .filter(|&(c, r)| c.checked_mul(r).is_some_and(|n| n <= Grid::MAX_CELLS));
    let Some((cols, nrows)) = size else {
        let far = if widest.i >= tallest.j { widest } else { tallest };
        return Err(FormatError::line(
            path,
            far.line,
            format!(
                "cell (i={}, j={}) makes the grid {} × {} cells; at most {} cells (e.g. 4096 × 4096) are supported",
                far.i,
                far.j,
                widest.i as u128 + 1,
                tallest.j as u128 + 1,
                Grid::MAX_CELLS
            ),
        ));
    };
    if cols < 2 || nrows < 2 {
        return Err(FormatError::content(
            path,
            format!("{cols} × {nrows} cells; a field needs at least 2 × 2"),
        ));
    }
    // Cell size from the extreme columns (or rows), origin from the first row.
    let (lo, hi) = (
        rows.iter().min_by_key(|r| r.i).unwrap(),
        rows.iter().max_by_key(|r| r.i).unwrap(),
    );
    let cell = if hi.i > lo.i {
        (hi.x - lo.x) / (hi.i - lo.i) as f64
    } else {
        let (lo, hi) = (
            rows.iter().min_by_key(|r| r.j).unwrap(),
            rows.iter().max_by_key(|r| r.j).unwrap(),
        );
        (hi.y - lo.y) / (hi.j - lo.j) as f64
    };
    let first = &rows[0];
    let origin = Point::new(
        first.x - (first.i as f64 + 0.5) * cell,
        first.y - (first.j as f64 + 0.5) * cell,
    );
    let grid = Grid::new(cols, nrows, cell, origin).map_err(|source| FormatError::Field {
        path: path.into(),
        source,
    })?;
    let n = grid.len();
    let (mut u, mut v, mut water) = (vec![0.0; n], vec![0.0; n], vec![false; n]);
    let mut seen: HashMap<usize, u64> = HashMap::new();
    let tol = 1e-6 * cell.abs().max(1.0);
    for r in &rows {
        let k = grid.index(r.i, r.j);
        if let Some(prev) = seen.insert(k, r.line) {
            return Err(FormatError::line(
                path,
                r.line,
                format!("cell (i={}, j={}) is listed twice (also line {prev})", r.i, r.j),
            ));
        }
        let c = grid.cell_centre(r.i, r.j);
        if (c.x_m - r.x).abs() > tol || (c.y_m - r.y).abs() > tol {
            return Err(FormatError::line(
                path,
                r.line,
                format!(
                    "cell (i={}, j={}) is at ({}, {}) m but a regular grid of {cell} m cells puts its centre at ({}, {})",
                    r.i, r.j, r.x, r.y, c.x_m, c.y_m
                ),
            ));
        }
        if r.u.is_finite() && r.v.is_finite() {
            u[k] = r.u;
            v[k] = r.v;
            water[k] = true;
        }
    }
    FlowField::new(grid, u, v, water).map_err(|source| FormatError::Field {
        path: path.into(),
        source,
    })
}

/// Writes every cell; land cells get empty velocities.
pub fn write(path: &Path, field: &FlowField) -> Result<(), FormatError> {
    let file = std::fs::File::create(path).map_err(|e| FormatError::io(path, e))?;
    let mut w = std::io::BufWriter::new(file);
    let g = field.grid();
    let io = |e| FormatError::io(path, e);
    writeln!(w, "{}", HEADER.join(",")).map_err(io)?;
    for j in 0..g.rows {
        for i in 0..g.cols {
            let k = g.index(i, j);
            let c = g.cell_centre(i, j);
            if field.water()[k] {
                writeln!(
                    w,
                    "{i},{j},{},{},{},{}",
                    c.x_m,
                    c.y_m,
                    field.u_mps()[k],
                    field.v_mps()[k]
                )
                .map_err(io)?;
            } else {
                writeln!(w, "{i},{j},{},{},,", c.x_m, c.y_m).map_err(io)?;
            }
        }
    }
    w.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_values_mask_and_geometry() {
        let f = driftfleet_ocean::catalog::build("norkyst:k=0,cols=20,rows=10").unwrap();
        let land: Vec<bool> = (0..200).map(|k| k == 37).collect();
        let f = f.with_land(&land).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.csv");
        write(&p, &f).unwrap();
        assert_eq!(read(&p).unwrap(), f);
    }

    #[test]
    fn malformed_files_name_the_line_and_field() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.csv");
        let cases = [
            ("i,j,x,y\n", "no column `x_m`"),
            (
                "i,j,x_m,y_m,u_mps,v_mps\n0,0,2.5,2.5,0.1,zero\n",
                "line 2: `v_mps` = \"zero\"",
            ),
            (
                "i,j,x_m,y_m,u_mps,v_mps\n0,0,2.5,2.5,0,0\n1,0,7.5,2.5,0,0\n0,1,2.5,7.5,0,0\n1,1,7.5,9.5,0,0\n",
                "line 5: cell (i=1, j=1)",
            ),
            (
                "i,j,x_m,y_m,u_mps,v_mps\n0,0,2.5,2.5,0,0\n1,0,7.5,2.5,0,0\n0,1,2.5,7.5,0,0\n0,1,2.5,7.5,0,0\n",
                "listed twice",
            ),
            ("i,j,x_m,y_m,u_mps,v_mps\n", "no cells"),
            ("i,j,x_m,y_m,u_mps,v_mps\n-1,0,2.5,2.5,0,0\n", "not a cell index"),
            (
                "i,j,x_m,y_m,u_mps,v_mps\n0,0,2.5,2.5,0,0\n18446744073709551615,1,2.5,7.5,0,0\n",
                "line 3: cell (i=18446744073709551615, j=1) makes the grid 18446744073709551616 × 2 cells",
            ),
            (
                "i,j,x_m,y_m,u_mps,v_mps\n0,0,2.5,2.5,0,0\n1,9000000,7.5,2.5,0,0\n",
                "at most 16777216 cells",
            ),
        ];
        for (text, needle) in cases {
            std::fs::write(&p, text).unwrap();
            let e = read(&p).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains("bad.csv"), "{text:?}: {e}");
        }
        let e = read(&dir.path().join("missing.csv")).unwrap_err().to_string();
        assert!(e.contains("missing.csv"), "{e}");
    }
}
