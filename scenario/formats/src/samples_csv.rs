//! Flow samples as CSV: `x_m,y_m,u_mps,v_mps`, and optional `scalar`, `noise_var` ((m/s)²,
//! the sample's own noise variance) and `dt_s` (a drifter displacement's time between its
//! fixes: the sample is the mean flow along its path; empty or 0 for a point reading)
//! columns.

use std::path::Path;

use driftfleet_estimate::Sample;
use driftfleet_ocean::Point;

use crate::FormatError;
use crate::field_csv::{columns, number, open};

/// A samples file as read.
#[derive(Debug, Clone, PartialEq)]
pub struct SamplesFile {
    pub samples: Vec<Sample>,
    /// Each sample's line in the file (for error messages downstream).
    pub lines: Vec<u64>,
    /// Whether each row gave its own `noise_var`.
    pub own_noise: Vec<bool>,
}

/// Reads a samples CSV. A row without a `noise_var` (no such column, or an empty cell)
/// takes `default_noise_var`.
pub fn read(path: &Path, default_noise_var: f64) -> Result<SamplesFile, FormatError> {
    let mut rdr = open(path)?;
    let header = rdr.headers().map_err(|e| FormatError::csv(path, e))?.clone();
    let col = columns(path, &header, &["x_m", "y_m", "u_mps", "v_mps"])?;
    let optional = |name: &str| header.iter().position(|h| h.trim() == name);
    let (scalar, noise, dt) = (optional("scalar"), optional("noise_var"), optional("dt_s"));
    let mut samples = Vec::new();
    let mut lines = Vec::new();
    let mut own_noise = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| FormatError::csv(path, e))?;
        let line = rec.position().map_or(0, |p| p.line());
        let f = |k: usize, name: &str| number(path, line, name, rec.get(col[k]).unwrap_or(""));
        // An empty optional cell is a missing value.
        let cell = |c: Option<usize>| c.and_then(|c| rec.get(c)).filter(|t| !t.is_empty());
        samples.push(Sample {
            p: Point::new(f(0, "x_m")?, f(1, "y_m")?),
            u_mps: f(2, "u_mps")?,
            v_mps: f(3, "v_mps")?,
            // A missing scalar is named by validation, which knows whether one is needed.
            scalar: match cell(scalar) {
                Some(t) => Some(number(path, line, "scalar", t)?),
                None => None,
            },
            noise_var: match cell(noise) {
                Some(t) => number(path, line, "noise_var", t)?,
                None => default_noise_var,
            },
            dt_s: match cell(dt) {
                Some(t) => {
                    let v = number(path, line, "dt_s", t)?;
                    if !(v.is_finite() && v >= 0.0) {
                        return Err(FormatError::line(
                            path,
                            line,
                            format!("`dt_s` = {t:?}: expected a time between fixes in seconds, ≥ 0"),
                        ));
                    }
                    v
                }
                None => 0.0,
            },
        });
        lines.push(line);
        own_noise.push(cell(noise).is_some());
    }
    Ok(SamplesFile {
        samples,
        lines,
        own_noise,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_take_their_own_noise_or_the_default() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.csv");
        std::fs::write(&p, "x_m,y_m,u_mps,v_mps,noise_var\n1,2,0.1,0.2,4e-3\n3,4,0.3,0.4,\n").unwrap();
        let f = read(&p, 1e-4).unwrap();
        assert_eq!((f.samples[0].noise_var, f.samples[1].noise_var), (4e-3, 1e-4));
        assert_eq!((f.lines, f.own_noise), (vec![2, 3], vec![true, false]));
        std::fs::write(&p, "x_m,y_m,u_mps,v_mps\n1,2,0.1,0.2\n").unwrap();
        assert_eq!(read(&p, 2e-3).unwrap().samples[0].noise_var, 2e-3);
        std::fs::write(&p, "x_m,y_m,u_mps,v_mps,noise_var\n1,2,0.1,0.2,small\n").unwrap();
        let e = read(&p, 1e-4).unwrap_err().to_string();
        assert!(e.contains("s.csv, line 2: `noise_var` = \"small\""), "{e}");
    }
}
