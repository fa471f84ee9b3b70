//! The packed field-set format: a small text header and int16 velocities in mm/s, the
//! form in which the NorKyst-800m default set is embedded in the binary. Packed values are
//! the file's own int16 (value ÷ scale is the velocity, computed in f64), so nothing is
//! lost relative to the netCDF source.
//!
//! ```text
//! DRIFTFLEET-FIELDS 1\n
//! key=value\n …          (cols, rows, cell_size_m, origin_x_m, origin_y_m, scale, fill, count, name.K, …)
//! end\n
//! count × (u: cols·rows × i16 LE, v: cols·rows × i16 LE), row-major
//! ```

use crate::{FlowField, Grid, OceanError, Point};

const MAGIC: &str = "DRIFTFLEET-FIELDS 1\n";

/// One packed field: velocities as integers in 1/scale m/s, `fill` where invalid.
#[derive(Debug, Clone, PartialEq)]
pub struct PackedField {
    pub name: String,
    pub u: Vec<i16>,
    pub v: Vec<i16>,
}

/// A set of packed fields on one grid, with free-form metadata (source, credit, times).
#[derive(Debug, Clone, PartialEq)]
pub struct PackedFieldSet {
    pub grid: Grid,
    /// Packed value ÷ scale = velocity in m/s.
    pub scale: f64,
    pub fill: i16,
    pub meta: Vec<(String, String)>,
    pub fields: Vec<PackedField>,
}

impl PackedFieldSet {
    /// The velocity field of member `k`; a cell is water only where both u and v are valid.
    pub fn flow_field(&self, k: usize) -> Result<FlowField, OceanError> {
        let f = self
            .fields
            .get(k)
            .ok_or_else(|| OceanError::Packed(format!("no field {k}; the set has {}", self.fields.len())))?;
        let water: Vec<bool> =
            f.u.iter()
                .zip(&f.v)
                .map(|(&u, &v)| u != self.fill && v != self.fill)
                .collect();
        let unpack = |x: &[i16]| {
            x.iter()
                .map(|&p| if p == self.fill { 0.0 } else { p as f64 / self.scale })
                .collect()
        };
        FlowField::new(self.grid, unpack(&f.u), unpack(&f.v), water)
    }

    pub fn meta(&self, key: &str) -> Option<&str> {
        self.meta.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    pub fn encode(&self) -> Vec<u8> {
        let g = &self.grid;
        let mut head = String::from(MAGIC);
        let mut put = |k: &str, v: String| head.push_str(&format!("{k}={v}\n"));
        put("cols", g.cols.to_string());
        put("rows", g.rows.to_string());
        put("cell_size_m", g.cell_size_m.to_string());
        put("origin_x_m", g.origin.x_m.to_string());
        put("origin_y_m", g.origin.y_m.to_string());
        put("scale", self.scale.to_string());
        put("fill", self.fill.to_string());
        put("count", self.fields.len().to_string());
        for (k, f) in self.fields.iter().enumerate() {
            put(&format!("name.{k}"), f.name.clone());
        }
        for (k, v) in &self.meta {
            put(&format!("meta.{k}"), v.replace('\n', " "));
        }
        head.push_str("end\n");
        let mut out = head.into_bytes();
        for f in &self.fields {
            for x in f.u.iter().chain(&f.v) {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        out
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, OceanError> {
        let bad = |m: String| OceanError::Packed(m);
        if !bytes.starts_with(MAGIC.as_bytes()) {
            return Err(bad(format!("does not start with {:?}", MAGIC.trim_end())));
        }
        let end = bytes
            .windows(5)
            .position(|w| w == b"\nend\n")
            .ok_or_else(|| bad("header has no `end` line".into()))?;
        let head = std::str::from_utf8(&bytes[MAGIC.len()..end + 1]).map_err(|e| bad(format!("header: {e}")))?;
        let body = &bytes[end + 5..];
        let mut kv = Vec::new();
        for line in head.lines() {
            let (k, v) = line
                .split_once('=')
                .ok_or_else(|| bad(format!("header line {line:?} has no `=`")))?;
            kv.push((k.to_string(), v.to_string()));
        }
        let get = |key: &str| -> Result<&str, OceanError> {
            kv.iter()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.as_str())
                .ok_or_else(|| bad(format!("header has no `{key}`")))
        };
        fn num<T: std::str::FromStr>(key: &str, v: &str) -> Result<T, OceanError> {
            v.parse()
                .map_err(|_| OceanError::Packed(format!("header `{key}` = {v:?} is not a number")))
        }
        let cols: usize = num("cols", get("cols")?)?;
        let rows: usize = num("rows", get("rows")?)?;
        let grid = Grid::new(
            cols,
            rows,
            num("cell_size_m", get("cell_size_m")?)?,
            Point::new(
                num("origin_x_m", get("origin_x_m")?)?,
                num("origin_y_m", get("origin_y_m")?)?,
            ),
        )?;
        let scale: f64 = num("scale", get("scale")?)?;
        let fill: i16 = num("fill", get("fill")?)?;
        let count: usize = num("count", get("count")?)?;
        let n = grid.len();
        if body.len() != count * 2 * n * 2 {
            return Err(bad(format!(
                "body has {} bytes, expected {} ({count} fields × 2 components × {n} cells × 2 bytes)",
                body.len(),
                count * 4 * n
            )));
        }
        let ints: Vec<i16> = body.chunks_exact(2).map(|c| i16::from_le_bytes([c[0], c[1]])).collect();
        let mut fields = Vec::with_capacity(count);
        for k in 0..count {
            let base = k * 2 * n;
            fields.push(PackedField {
                name: get(&format!("name.{k}"))?.to_string(),
                u: ints[base..base + n].to_vec(),
                v: ints[base + n..base + 2 * n].to_vec(),
            });
        }
        let meta = kv
            .iter()
            .filter_map(|(k, v)| k.strip_prefix("meta.").map(|k| (k.to_string(), v.clone())))
            .collect();
        Ok(Self {
            grid,
            scale,
            fill,
            meta,
            fields,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PackedFieldSet {
        let grid = Grid::new(3, 2, 5.0, Point::default()).unwrap();
        PackedFieldSet {
            grid,
            scale: 1000.0,
            fill: -32767,
            meta: vec![("credit".into(), "Based on data from MET Norway".into())],
            fields: vec![PackedField {
                name: "a".into(),
                u: vec![1, -2, 3, -32767, 5, 6],
                v: vec![7, 8, 9, 10, -32767, 12],
            }],
        }
    }

    #[test]
    fn round_trips_and_masks_where_either_component_is_fill() {
        let s = sample();
        let d = PackedFieldSet::decode(&s.encode()).unwrap();
        assert_eq!(d, s);
        let f = d.flow_field(0).unwrap();
        assert_eq!(f.water(), &[true, true, true, false, false, true]);
        assert_eq!(f.u_mps()[1], -0.002);
        assert_eq!(f.v_mps()[2], 0.009);
        assert_eq!(d.meta("credit"), Some("Based on data from MET Norway"));
    }

    #[test]
    fn truncated_or_foreign_bytes_are_rejected() {
        let mut b = sample().encode();
        b.pop();
        assert!(PackedFieldSet::decode(&b).unwrap_err().to_string().contains("body has"));
        assert!(
            PackedFieldSet::decode(b"CDF\x01")
                .unwrap_err()
                .to_string()
                .contains("does not start")
        );
    }
}
