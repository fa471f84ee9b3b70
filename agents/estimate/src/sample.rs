//! Samples and their validation: NaN values, positions outside the grid and positions on
//! land are rejected with the row, or skipped and counted.

use driftfleet_ocean::{Grid, Point};
use thiserror::Error;

/// One observation: position (m) and the sampled components.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub p: Point,
    pub u_mps: f64,
    pub v_mps: f64,
    /// The scalar phenomenon I, where configured.
    pub scalar: Option<f64>,
}

impl Sample {
    pub fn flow(x_m: f64, y_m: f64, u_mps: f64, v_mps: f64) -> Self {
        Self {
            p: Point::new(x_m, y_m),
            u_mps,
            v_mps,
            scalar: None,
        }
    }
}

/// Flow samples from consecutive GPS fixes `(t_s, position)` of one drifter: velocity =
/// Δposition / Δt, assigned to the midpoint. The one place fixes become flow samples, so a
/// real GPS-only drifter feeds the same pipeline as a simulated one. Pairs with Δt ≤ 0 are
/// skipped.
pub fn flow_samples_from_fixes(fixes: &[(f64, Point)]) -> Vec<Sample> {
    fixes
        .windows(2)
        .filter_map(|w| {
            let ((t0, a), (t1, b)) = (w[0], w[1]);
            let dt = t1 - t0;
            (dt > 0.0).then(|| {
                Sample::flow(
                    0.5 * (a.x_m + b.x_m),
                    0.5 * (a.y_m + b.y_m),
                    (b.x_m - a.x_m) / dt,
                    (b.y_m - a.y_m) / dt,
                )
            })
        })
        .collect()
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum SampleError {
    #[error("sample row {row}: `{column}` is {value}, expected a finite number")]
    NotFinite {
        row: usize,
        column: &'static str,
        value: f64,
    },
    #[error(
        "sample row {row}: position ({x_m}, {y_m}) m is outside the grid ({width_m} m × {height_m} m from ({x0_m}, {y0_m}))"
    )]
    OutsideGrid {
        row: usize,
        x_m: f64,
        y_m: f64,
        x0_m: f64,
        y0_m: f64,
        width_m: f64,
        height_m: f64,
    },
    #[error("sample row {row}: position ({x_m}, {y_m}) m is on land (cell i={i}, j={j})")]
    OnLand {
        row: usize,
        x_m: f64,
        y_m: f64,
        i: usize,
        j: usize,
    },
    #[error("sample row {row}: no scalar value, but the assimilation is configured with a scalar")]
    MissingScalar { row: usize },
}

/// What to do with a bad sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RejectPolicy {
    /// Stop at the first bad sample with an error naming its row.
    #[default]
    Error,
    /// Leave bad samples out and count them.
    Skip,
}

/// Counts of what validation left out, and which rows it kept.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SampleReport {
    pub accepted: usize,
    pub not_finite: usize,
    pub outside_grid: usize,
    pub on_land: usize,
    /// The input row of each accepted sample, in order (to name a row in later errors).
    pub kept_rows: Vec<usize>,
}

/// Checks samples against the grid and water mask; rows are numbered from 0 in `samples`
/// order (callers reading files add their header offset).
pub fn validate_samples(
    samples: &[Sample],
    grid: &Grid,
    water: &[bool],
    with_scalar: bool,
    policy: RejectPolicy,
) -> Result<(Vec<Sample>, SampleReport), SampleError> {
    let mut out = Vec::with_capacity(samples.len());
    let mut report = SampleReport::default();
    for (row, s) in samples.iter().enumerate() {
        let check = || -> Result<(), SampleError> {
            for (column, value) in [
                ("x_m", s.p.x_m),
                ("y_m", s.p.y_m),
                ("u_mps", s.u_mps),
                ("v_mps", s.v_mps),
            ] {
                if !value.is_finite() {
                    return Err(SampleError::NotFinite { row, column, value });
                }
            }
            match (with_scalar, s.scalar) {
                (true, None) => return Err(SampleError::MissingScalar { row }),
                (true, Some(v)) if !v.is_finite() => {
                    return Err(SampleError::NotFinite {
                        row,
                        column: "scalar",
                        value: v,
                    });
                }
                _ => {}
            }
            let Some((i, j)) = grid.cell_of(s.p) else {
                return Err(SampleError::OutsideGrid {
                    row,
                    x_m: s.p.x_m,
                    y_m: s.p.y_m,
                    x0_m: grid.origin.x_m,
                    y0_m: grid.origin.y_m,
                    width_m: grid.width_m(),
                    height_m: grid.height_m(),
                });
            };
            if !water[grid.index(i, j)] {
                return Err(SampleError::OnLand {
                    row,
                    x_m: s.p.x_m,
                    y_m: s.p.y_m,
                    i,
                    j,
                });
            }
            Ok(())
        };
        match check() {
            Ok(()) => {
                out.push(*s);
                report.kept_rows.push(row);
            }
            Err(e) if policy == RejectPolicy::Error => return Err(e),
            Err(SampleError::OutsideGrid { .. }) => report.outside_grid += 1,
            Err(SampleError::OnLand { .. }) => report.on_land += 1,
            Err(_) => report.not_finite += 1,
        }
    }
    report.accepted = out.len();
    Ok((out, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_samples_are_named_or_counted() {
        let g = Grid::new(4, 4, 5.0, Point::default()).unwrap();
        let mut water = vec![true; 16];
        water[5] = false;
        let samples = [
            Sample::flow(2.0, 2.0, 0.1, 0.0),
            Sample::flow(f64::NAN, 2.0, 0.1, 0.0),
            Sample::flow(30.0, 2.0, 0.1, 0.0),
            Sample::flow(7.0, 7.0, 0.1, 0.0),
        ];
        let e = validate_samples(&samples, &g, &water, false, RejectPolicy::Error).unwrap_err();
        assert!(e.to_string().contains("row 1: `x_m` is NaN"), "{e}");
        let e = validate_samples(&samples[2..], &g, &water, false, RejectPolicy::Error).unwrap_err();
        assert!(e.to_string().contains("outside the grid"), "{e}");
        let e = validate_samples(&samples[3..], &g, &water, false, RejectPolicy::Error).unwrap_err();
        assert!(e.to_string().contains("on land (cell i=1, j=1)"), "{e}");
        let (ok, r) = validate_samples(&samples, &g, &water, false, RejectPolicy::Skip).unwrap();
        assert_eq!(ok.len(), 1);
        assert_eq!(
            r,
            SampleReport {
                accepted: 1,
                not_finite: 1,
                outside_grid: 1,
                on_land: 1,
                kept_rows: vec![0],
            }
        );
    }
}
