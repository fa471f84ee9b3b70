//! The paper's default set, embedded so a fresh build runs without data files or
//! libnetcdf: 25 NorKyst-800m surface-current fields (time indices 0–24 of
//! `norkyst800_subset_16Nov2015.nc`, rows Y[100:200], columns X[0:155]), 800 m cells
//! rescaled to 5 m with velocities unchanged. Based on data from MET Norway.
//!
//! Regenerate with `driftfleet field pack` (see docs/data.md); a test proves the embedded
//! bytes equal a fresh import of the netCDF file.

use std::sync::OnceLock;

use crate::packed::PackedFieldSet;
use crate::{FlowField, OceanError};

/// The packed bytes as compiled in.
pub const NORKYST_DEFAULT_BYTES: &[u8] = include_bytes!("../data/norkyst_default.dff");

/// How many fields the default set has.
pub const NORKYST_DEFAULT_COUNT: usize = 25;

/// The credit MET Norway's licence asks for.
pub const CREDIT: &str = "Based on data from MET Norway (NorKyst-800m), shipped as OpenDrift test data";

/// The decoded default set.
pub fn norkyst_set() -> Result<&'static PackedFieldSet, OceanError> {
    static SET: OnceLock<Result<PackedFieldSet, OceanError>> = OnceLock::new();
    SET.get_or_init(|| PackedFieldSet::decode(NORKYST_DEFAULT_BYTES))
        .as_ref()
        .map_err(Clone::clone)
}

/// Field `k` (0–24) of the default set.
pub fn norkyst(k: usize) -> Result<FlowField, OceanError> {
    let set = norkyst_set()?;
    if k >= set.fields.len() {
        return Err(OceanError::UnknownField {
            spec: format!("norkyst:{k}"),
            reason: format!("the default set has fields 0 to {}", set.fields.len() - 1),
        });
    }
    set.flow_field(k)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_set_has_the_papers_shape_and_the_documented_islet() {
        let set = norkyst_set().unwrap();
        assert_eq!(set.fields.len(), NORKYST_DEFAULT_COUNT);
        assert_eq!((set.grid.cols, set.grid.rows, set.grid.cell_size_m), (155, 100, 5.0));
        let f = norkyst(0).unwrap();
        // data/roms/README.md: 3 invalid cells, (row 3, col 153), (3, 154), (4, 154).
        let land: Vec<(usize, usize)> = (0..f.grid().len())
            .filter(|&k| !f.water()[k])
            .map(|k| f.grid().cell(k))
            .collect();
        assert_eq!(land, vec![(153, 3), (154, 3), (154, 4)]);
        assert!(norkyst(25).is_err());
    }
}
