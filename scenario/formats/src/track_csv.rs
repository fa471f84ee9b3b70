//! A real drifter's recorded track as `t,lat,lon[,accuracy_m][,scalar…]`: `t` in seconds
//! (since the Unix epoch, or since any start: only differences matter to a replay) or an
//! RFC 3339 UTC time, WGS84 degrees, the horizontal accuracy (m) when the receiver gave
//! one, and any further numeric columns as the fix's scalars (`temperature_c`, …). A
//! value that is not a number is an error naming the line; a value that is a number but
//! not a possible fix (latitude 95, time going backwards) is for the gate to refuse and
//! count, as it would be live.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use driftfleet_wire::{ExternalFix, FixTime};

use crate::FormatError;
use crate::field_csv::{columns, number, open};

pub fn read(path: &Path) -> Result<Vec<ExternalFix>, FormatError> {
    let mut rdr = open(path)?;
    let header = rdr.headers().map_err(|e| FormatError::csv(path, e))?.clone();
    let col = columns(path, &header, &["t", "lat", "lon"])?;
    let accuracy = header.iter().position(|h| h == "accuracy_m");
    let scalars: Vec<(usize, String)> = header
        .iter()
        .enumerate()
        .filter(|(k, h)| !col.contains(k) && Some(*k) != accuracy && !h.is_empty())
        .map(|(k, h)| (k, h.to_string()))
        .collect();
    let mut out = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| FormatError::csv(path, e))?;
        let line = rec.position().map_or(0, |p| p.line());
        let text = |k: usize| rec.get(k).unwrap_or("");
        let t = text(col[0]);
        let time = match t.parse::<f64>() {
            Ok(s) => FixTime::UnixS(s),
            Err(_) if t.contains('T') => FixTime::Rfc3339(t.to_string()),
            Err(_) => {
                return Err(FormatError::line(
                    path,
                    line,
                    format!("`t` = {t:?} is not a time: expected seconds or RFC 3339 (2026-12-15T10:00:00Z)"),
                ));
            }
        };
        let accuracy_m = match accuracy.map(text).filter(|a| !a.is_empty()) {
            Some(a) => Some(number(path, line, "accuracy_m", a)?),
            None => None,
        };
        let mut values = BTreeMap::new();
        for (k, name) in &scalars {
            if !text(*k).is_empty() {
                values.insert(name.clone(), number(path, line, name, text(*k))?);
            }
        }
        out.push(ExternalFix {
            time,
            lat: number(path, line, "lat", text(col[1]))?,
            lon: number(path, line, "lon", text(col[2]))?,
            accuracy_m,
            scalars: values,
        });
    }
    if out.is_empty() {
        return Err(FormatError::content(
            path,
            "no fixes: expected a header t,lat,lon and one row per fix",
        ));
    }
    Ok(out)
}

/// Writes fixes with times in seconds (RFC 3339 times are written as they came).
pub fn write(path: &Path, fixes: &[ExternalFix]) -> Result<(), FormatError> {
    let file = std::fs::File::create(path).map_err(|e| FormatError::io(path, e))?;
    let mut w = std::io::BufWriter::new(file);
    let io = |e| FormatError::io(path, e);
    writeln!(w, "t,lat,lon,accuracy_m").map_err(io)?;
    for f in fixes {
        let t = match &f.time {
            FixTime::UnixS(s) => format!("{s}"),
            FixTime::Rfc3339(s) => s.clone(),
        };
        let a = f.accuracy_m.map_or(String::new(), |a| format!("{a}"));
        // `{}` of an f64 is its shortest exact representation: what is read back is what was written.
        writeln!(w, "{t},{},{},{a}", f.lat, f.lon).map_err(io)?;
    }
    w.flush().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_round_trip_and_bad_rows_name_their_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("track.csv");
        std::fs::write(
            &p,
            "t,lat,lon,accuracy_m,temperature_c\n0,60.4,5.3,2.5,7.9\n2026-12-15T10:00:05Z,60.40001,5.30002,,\n",
        )
        .unwrap();
        let fixes = read(&p).unwrap();
        assert_eq!(fixes.len(), 2);
        assert_eq!(fixes[0].accuracy_m, Some(2.5));
        assert_eq!(fixes[0].scalars["temperature_c"], 7.9);
        assert_eq!(fixes[1].time, FixTime::Rfc3339("2026-12-15T10:00:05Z".into()));
        assert!(fixes[1].accuracy_m.is_none() && fixes[1].scalars.is_empty());
        let q = dir.path().join("again.csv");
        write(&q, &fixes[..1]).unwrap();
        assert_eq!(read(&q).unwrap()[0].lat, 60.4);
        for (text, says) in [
            ("t,lat\n0,60\n", "no column `lon`"),
            ("t,lat,lon\nnoon,60,5\n", "line 2: `t` = \"noon\""),
            ("t,lat,lon\n0,sixty,5\n", "`lat` = \"sixty\""),
            ("t,lat,lon\n", "no fixes"),
        ] {
            std::fs::write(&p, text).unwrap();
            let e = read(&p).unwrap_err().to_string();
            assert!(e.contains("track.csv") && e.contains(says), "{e}");
        }
    }
}
