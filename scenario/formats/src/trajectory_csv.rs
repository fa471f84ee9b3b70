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
        let id_text = rec.get(col[0]).unwrap_or("");
        let id = id_text.parse::<u64>().map_err(|_| {
            FormatError::line(
                path,
                line,
                format!("`id` = {id_text:?} is not a particle id (a whole number 0, 1, 2, …)"),
            )
        })?;
        let inside = match rec.get(col[4]).unwrap_or("") {
            "0" => false,
            "1" => true,
            other => {
                return Err(FormatError::line(
                    path,
                    line,
                    format!("`inside` = {other:?}; expected 0 or 1"),
                ));
            }
        };
        out.push(TrajectoryRow {
            id,
            point: TrackPoint {
                t_s: f(1, "t_seconds")?,
                p: Point::new(f(2, "x_m")?, f(3, "y_m")?),
                inside,
                // The file does not say whether a point is in water; a track read back
                // is taken as written (in the domain: afloat).
                afloat: inside,
            },
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects_ids_that_are_not_whole_numbers() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        let pts = [
            TrackPoint {
                t_s: 0.0,
                p: Point::new(1.5, 2.25),
                inside: true,
                afloat: true,
            },
            TrackPoint {
                t_s: 5.0,
                p: Point::new(-0.5, 2.0),
                inside: false,
                afloat: false,
            },
        ];
        write(&p, [(7u64, &pts[..])]).unwrap();
        let back = read(&p).unwrap();
        assert_eq!(back.iter().map(|r| r.point).collect::<Vec<_>>(), pts);
        assert!(back.iter().all(|r| r.id == 7));
        for (text, needle) in [
            (
                "id,t_seconds,x_m,y_m,inside\n1.5,0,0,0,1\n",
                "line 2: `id` = \"1.5\" is not a particle id",
            ),
            ("id,t_seconds,x_m,y_m,inside\n-3,0,0,0,1\n", "`id` = \"-3\""),
            (
                "id,t_seconds,x_m,y_m,inside\n3,0,0,0,0.5\n",
                "`inside` = \"0.5\"; expected 0 or 1",
            ),
        ] {
            std::fs::write(&p, text).unwrap();
            let e = read(&p).unwrap_err().to_string();
            assert!(e.contains(needle) && e.contains("t.csv"), "{text:?}: {e}");
        }
    }
}
