//! Flow samples as CSV: `x_m,y_m,u_mps,v_mps`, and an optional `scalar` column.

use std::path::Path;

use driftfleet_estimate::Sample;
use driftfleet_ocean::Point;

use crate::FormatError;
use crate::field_csv::{columns, number, open};

/// The samples and, for each, its line in the file (for error messages downstream).
pub fn read(path: &Path) -> Result<(Vec<Sample>, Vec<u64>), FormatError> {
    let mut rdr = open(path)?;
    let header = rdr.headers().map_err(|e| FormatError::csv(path, e))?.clone();
    let col = columns(path, &header, &["x_m", "y_m", "u_mps", "v_mps"])?;
    let scalar = header.iter().position(|h| h.trim() == "scalar");
    let mut samples = Vec::new();
    let mut lines = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| FormatError::csv(path, e))?;
        let line = rec.position().map_or(0, |p| p.line());
        let f = |k: usize, name: &str| number(path, line, name, rec.get(col[k]).unwrap_or(""));
        samples.push(Sample {
            p: Point::new(f(0, "x_m")?, f(1, "y_m")?),
            u_mps: f(2, "u_mps")?,
            v_mps: f(3, "v_mps")?,
            // An empty scalar cell is a missing value (validation names the row).
            scalar: match scalar.and_then(|c| rec.get(c)).filter(|t| !t.is_empty()) {
                Some(t) => Some(number(path, line, "scalar", t)?),
                None => None,
            },
        });
        lines.push(line);
    }
    Ok((samples, lines))
}
