//! Named fields: the spec strings users type (`norkyst:3`, `double-gyre:speed=0.4`,
//! `random:length=80,seed=2`) and what they build.

use crate::{FlowField, Grid, LandFill, OceanError, Point, embedded, synthetic};

/// One entry of `driftfleet field list`.
pub struct CatalogEntry {
    pub spec: &'static str,
    pub about: &'static str,
}

/// Every named field family with its options and defaults.
pub const CATALOG: &[CatalogEntry] = &[
    CatalogEntry {
        spec: "norkyst:K",
        about: "NorKyst-800m field K = 0…24 (embedded; 2015-11-16T00Z + K h), 155 × 100 cells of 5 m; \
                options k=K, cols=, rows= (crop from cell (0, 0))",
    },
    CatalogEntry {
        spec: "uniform:u=0.2,v=0",
        about: "the same velocity (m/s) everywhere",
    },
    CatalogEntry {
        spec: "double-gyre:speed=0.3",
        about: "steady double gyre, fastest component speed (m/s)",
    },
    CatalogEntry {
        spec: "eddies:count=5,radius=60,speed=0.4,seed=1",
        about: "Gaussian eddies: count, radius (m), peak speed (m/s), seed",
    },
    CatalogEntry {
        spec: "jet:speed=0.5,width=40,amplitude=60,wavelength=400",
        about: "meandering jet (Bower): core speed (m/s), half-width, meander amplitude and wavelength (m)",
    },
    CatalogEntry {
        spec: "random:length=80,speed=0.3,seed=1",
        about: "random divergence-free field: length scale (m), RMS speed (m/s), seed",
    },
];

/// Options every synthetic spec takes: grid `cols=155,rows=100,cell=5` (metres), and
/// `fill=opendrift` (all specs) for OpenDrift's land fill.
pub const COMMON_OPTIONS: &str =
    "cols=155,rows=100,cell=5 (synthetic grids); fill=zero|opendrift (land in interpolation)";

struct Options<'a> {
    spec: &'a str,
    pairs: Vec<(&'a str, &'a str)>,
    used: Vec<&'a str>,
}

impl<'a> Options<'a> {
    fn err(&self, reason: String) -> OceanError {
        OceanError::UnknownField {
            spec: self.spec.to_string(),
            reason,
        }
    }

    fn text(&mut self, key: &'a str) -> Option<&'a str> {
        self.used.push(key);
        self.pairs.iter().find(|(k, _)| *k == key).map(|(_, v)| *v)
    }

    fn num<T: std::str::FromStr>(&mut self, key: &'a str, default: T) -> Result<T, OceanError> {
        match self.text(key) {
            None => Ok(default),
            Some(v) => v
                .parse()
                .map_err(|_| self.err(format!("option `{key}` = {v:?} is not a number"))),
        }
    }

    fn finish(&self) -> Result<(), OceanError> {
        match self.pairs.iter().find(|(k, _)| !self.used.contains(k)) {
            Some((k, _)) => Err(self.err(format!("unknown option `{k}` (known here: {})", self.used.join(", ")))),
            None => Ok(()),
        }
    }
}

/// Builds the field a spec names. CSV and netCDF files are read by `driftfleet-formats`.
pub fn build(spec: &str) -> Result<FlowField, OceanError> {
    let (name, rest) = spec.split_once(':').unwrap_or((spec, ""));
    let mut pairs = Vec::new();
    for part in rest.split(',').filter(|p| !p.is_empty()) {
        match part.split_once('=') {
            Some((k, v)) => pairs.push((k.trim(), v.trim())),
            // `norkyst:3` is short for `norkyst:k=3`.
            None if name == "norkyst" && pairs.is_empty() => pairs.push(("k", part.trim())),
            None => {
                return Err(OceanError::UnknownField {
                    spec: spec.to_string(),
                    reason: format!("option {part:?} is not key=value"),
                });
            }
        }
    }
    let mut o = Options {
        spec,
        pairs,
        used: Vec::new(),
    };
    let fill = match o.text("fill") {
        None | Some("zero") => LandFill::Zero,
        Some("opendrift") => LandFill::OpenDrift,
        Some(other) => return Err(o.err(format!("fill = {other:?}; expected zero or opendrift"))),
    };
    let field = if name == "norkyst" {
        let k = o
            .text("k")
            .ok_or_else(|| o.err("give the field number, e.g. norkyst:0".into()))?;
        let k: usize = k
            .parse()
            .map_err(|_| o.err(format!("field number {k:?} is not a whole number")))?;
        let full = embedded::norkyst(k)?;
        let cols = o.num("cols", full.grid().cols)?;
        let rows = o.num("rows", full.grid().rows)?;
        crop(&full, cols, rows).map_err(|e| o.err(e.to_string()))?
    } else {
        let grid = Grid::new(
            o.num("cols", 155)?,
            o.num("rows", 100)?,
            o.num("cell", 5.0)?,
            Point::default(),
        )?;
        match name {
            "uniform" => synthetic::uniform(&grid, o.num("u", 0.2)?, o.num("v", 0.0)?)?,
            "double-gyre" => synthetic::double_gyre(&grid, o.num("speed", 0.3)?)?,
            "eddies" => synthetic::gaussian_eddies(
                &grid,
                o.num("count", 5)?,
                o.num("radius", 60.0)?,
                o.num("speed", 0.4)?,
                o.num("seed", 1)?,
            )?,
            "jet" => synthetic::meandering_jet(
                &grid,
                o.num("speed", 0.5)?,
                o.num("width", 40.0)?,
                o.num("amplitude", 60.0)?,
                o.num("wavelength", 400.0)?,
            )?,
            "random" => synthetic::random_divergence_free(
                &grid,
                o.num("length", 80.0)?,
                o.num("speed", 0.3)?,
                o.num("seed", 1)?,
            )?,
            _ => {
                let known: Vec<&str> = CATALOG
                    .iter()
                    .map(|e| e.spec.split(':').next().unwrap_or(e.spec))
                    .collect();
                return Err(o.err(format!(
                    "no field family `{name}`; known: {}, or a .csv file",
                    known.join(", ")
                )));
            }
        }
    };
    o.finish()?;
    Ok(field.with_land_fill(fill))
}

/// The block of `cols` × `rows` cells starting at cell (0, 0).
pub fn crop(field: &FlowField, cols: usize, rows: usize) -> Result<FlowField, OceanError> {
    let g = field.grid();
    if cols > g.cols || rows > g.rows {
        return Err(OceanError::Grid(format!(
            "crop to {cols} × {rows} is larger than the field's {} × {}",
            g.cols, g.rows
        )));
    }
    let ng = Grid::new(cols, rows, g.cell_size_m, g.origin)?;
    let pick = |a: &[f64]| -> Vec<f64> {
        (0..rows)
            .flat_map(|j| (0..cols).map(move |i| (i, j)))
            .map(|(i, j)| a[g.index(i, j)])
            .collect()
    };
    let water = (0..rows)
        .flat_map(|j| (0..cols).map(move |i| (i, j)))
        .map(|(i, j)| field.water()[g.index(i, j)])
        .collect();
    Ok(FlowField::new(ng, pick(field.u_mps()), pick(field.v_mps()), water)?.with_land_fill(field.land_fill()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_build_what_they_name() {
        assert_eq!(build("norkyst:3").unwrap(), embedded::norkyst(3).unwrap());
        let f = build("norkyst:k=0,cols=153").unwrap();
        assert_eq!(f.grid().cols, 153);
        assert!(f.water().iter().all(|&w| w));
        let f = build("uniform:u=0.1,v=-0.2,cols=10,rows=4,cell=2").unwrap();
        assert_eq!((f.grid().cols, f.grid().rows, f.grid().cell_size_m), (10, 4, 2.0));
        assert_eq!(f.velocity(Point::new(5.0, 3.0)), [0.1, -0.2]);
        for e in CATALOG {
            build(e.spec.replace("K", "1").as_str()).unwrap();
        }
    }

    #[test]
    fn bad_specs_say_what_is_wrong() {
        for (spec, needle) in [
            ("norkyst:99", "fields 0 to 24"),
            ("norkyst", "give the field number"),
            ("gyre", "no field family `gyre`"),
            ("uniform:u=fast", "`u` = \"fast\""),
            ("uniform:w=1", "unknown option `w`"),
            ("norkyst:0,cols=200", "larger than"),
            ("double-gyre:fill=max", "fill"),
        ] {
            let e = build(spec).unwrap_err().to_string();
            assert!(e.contains(needle), "{spec}: {e}");
        }
    }
}
