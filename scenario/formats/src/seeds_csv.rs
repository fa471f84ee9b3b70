//! Seed positions: a CSV with an `id` column and two coordinate columns (by default
//! `x_m,y_m`; OpenDrift's reference seeds are read with `x_m_opendrift,y_m_opendrift`).

use std::path::Path;

use driftfleet_ocean::Point;

use crate::FormatError;
use crate::field_csv::{columns, number, open};

/// A seed: its id and position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seed {
    pub id: u64,
    pub p: Point,
}

pub fn read(path: &Path, x_column: &str, y_column: &str) -> Result<Vec<Seed>, FormatError> {
    let mut rdr = open(path)?;
    let header = rdr.headers().map_err(|e| FormatError::csv(path, e))?.clone();
    let col = columns(path, &header, &["id", x_column, y_column])?;
    let mut seeds = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| FormatError::csv(path, e))?;
        let line = rec.position().map_or(0, |p| p.line());
        let id_text = rec.get(col[0]).unwrap_or("");
        let id = id_text
            .parse::<u64>()
            .map_err(|_| FormatError::line(path, line, format!("`id` = {id_text:?} is not a whole number")))?;
        let x = number(path, line, x_column, rec.get(col[1]).unwrap_or(""))?;
        let y = number(path, line, y_column, rec.get(col[2]).unwrap_or(""))?;
        if !(x.is_finite() && y.is_finite()) {
            return Err(FormatError::line(
                path,
                line,
                format!("seed {id} is at ({x}, {y}); expected finite metres"),
            ));
        }
        seeds.push(Seed {
            id,
            p: Point::new(x, y),
        });
    }
    if seeds.is_empty() {
        return Err(FormatError::content(path, "no seeds"));
    }
    Ok(seeds)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_named_columns_and_rejects_bad_rows() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.csv");
        std::fs::write(&p, "id,x_m,y_m,x_alt,y_alt\n3,1.5,2.5,9,8\n").unwrap();
        assert_eq!(
            read(&p, "x_m", "y_m").unwrap(),
            vec![Seed {
                id: 3,
                p: Point::new(1.5, 2.5)
            }]
        );
        assert_eq!(read(&p, "x_alt", "y_alt").unwrap()[0].p, Point::new(9.0, 8.0));
        assert!(read(&p, "x", "y_m").unwrap_err().to_string().contains("no column `x`"));
        std::fs::write(&p, "id,x_m,y_m\n1,nan,2\n").unwrap();
        assert!(read(&p, "x_m", "y_m").unwrap_err().to_string().contains("line 2"));
    }
}
