//! The posterior as CSV, one row per water cell: `i,j,x_m,y_m,u_mean,v_mean,variance`
//! (and `scalar_mean` when assimilated).

use std::io::Write;
use std::path::Path;

use driftfleet_estimate::Posterior;

use crate::FormatError;

pub fn write(path: &Path, post: &Posterior) -> Result<(), FormatError> {
    let file = std::fs::File::create(path).map_err(|e| FormatError::io(path, e))?;
    let mut w = std::io::BufWriter::new(file);
    let io = |e| FormatError::io(path, e);
    let g = post.grid;
    let scalar = post.mean_scalar.as_ref();
    writeln!(
        w,
        "i,j,x_m,y_m,u_mean,v_mean,variance{}",
        if scalar.is_some() { ",scalar_mean" } else { "" }
    )
    .map_err(io)?;
    for k in 0..g.len() {
        if !post.water[k] {
            continue;
        }
        let (i, j) = g.cell(k);
        let c = g.cell_centre(i, j);
        write!(
            w,
            "{i},{j},{},{},{},{},{}",
            c.x_m, c.y_m, post.mean_u[k], post.mean_v[k], post.variance[k]
        )
        .map_err(io)?;
        match scalar {
            Some(s) => writeln!(w, ",{}", s[k]).map_err(io)?,
            None => writeln!(w).map_err(io)?,
        }
    }
    w.flush().map_err(io)
}
