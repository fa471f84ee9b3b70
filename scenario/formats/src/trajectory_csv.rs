//! Trajectories as `id,t_seconds,x_m,y_m,inside`, one row per written point, the layout
//! of OpenDrift's reference files (t to 3 decimals, positions to 6).

use std::io::Write;
use std::path::Path;

use driftfleet_ocean::{Point, TrackPoint};

use crate::FormatError;
use crate::field_csv::{columns, number, open};

/// One row of a trajectory file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryRow {
    pub id: u64,
    pub point: TrackPoint,
}

/// Writes `(id, points)` tracks in order.
pub fn write<'a>(path: &Path, tracks: impl IntoIterator<Item = (u64, &'a [TrackPoint])>) -> Result<(), FormatError> {
    let file = std::fs::File::create(path).map_err(|e| FormatError::io(path, e))?;
    let mut w = std::io::BufWriter::new(file);
    let io = |e| FormatError::io(path, e);
    writeln!(w, "id,t_seconds,x_m,y_m,inside").map_err(io)?;
    for (id, points) in tracks {
        for p in points {
            writeln!(
                w,
                "{id},{:.3},{:.6},{:.6},{}",
                p.t_s,
                p.p.x_m,
                p.p.y_m,
                u8::from(p.inside)
            )
            .map_err(io)?;
        }
    }
    w.flush().map_err(io)
}

pub fn read(path: &Path) -> Result<Vec<TrajectoryRow>, FormatError> {
    let mut rdr = open(path)?;
    let header = rdr.headers().map_err(|e| FormatError::csv(path, e))?.clone();
    let col = columns(path, &header, &["id", "t_seconds", "x_m", "y_m", "inside"])?;
    let mut out = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| FormatError::csv(path, e))?;
        let line = rec.position().map_or(0, |p| p.line());
        let f = |k: usize, name: &str| number(path, line, name, rec.get(col[k]).unwrap_or(""));
        let id = f(0, "id")?;
        let inside = f(4, "inside")?;
        out.push(TrajectoryRow {
            id: id as u64,
            point: TrackPoint {
                t_s: f(1, "t_seconds")?,
                p: Point::new(f(2, "x_m")?, f(3, "y_m")?),
                inside: inside != 0.0,
            },
        });
    }
    Ok(out)
}
