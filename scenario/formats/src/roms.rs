//! CF/ROMS netCDF surface currents (needs the system libnetcdf; feature `netcdf`).
//!
//! Reads `u`, `v` (names configurable) at a time index, a depth level and a window of
//! rows (Y) × columns (X), and puts the window on a grid of a chosen cell size (the paper
//! rescales 800 m cells to 5 m with velocities unchanged). int16-packed variables are
//! unpacked exactly, as packed ÷ (1 / scale_factor) when that is a whole number (0.001 →
//! ÷ 1000), never in float32 arithmetic. A cell is water only where both u and v are valid
//! (ROMS staggering makes their masks differ near the coast).

use std::ops::Range;
use std::path::{Path, PathBuf};

use driftfleet_ocean::packed::{PackedField, PackedFieldSet};
use driftfleet_ocean::{FlowField, Grid, Point};
use netcdf::{Extent, Variable};

use crate::FormatError;
use crate::cf::{attr_f64, attr_str, nc_err, unix_times};

/// What to import.
#[derive(Debug, Clone)]
pub struct RomsRequest {
    pub path: PathBuf,
    pub u_var: String,
    pub v_var: String,
    pub time_indices: Vec<usize>,
    /// Index along the depth dimension, for 4-D variables.
    pub depth_index: usize,
    /// Window rows (Y index), end excluded.
    pub rows: Range<usize>,
    /// Window columns (X index), end excluded.
    pub cols: Range<usize>,
    /// Target cell size (m); velocities are kept as they are.
    pub cell_size_m: f64,
    /// Which axes the imported velocity components are along.
    pub components: Components,
}

/// Which axes an import's velocity components are along.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Components {
    /// As stored, along the file's grid axes. The paper's windows are rescaled to 5 m cells
    /// and used as a flat field (SPEC §3), so their grid axes are the field's axes.
    Grid,
    /// Along a frame whose x axis is turned `x_axis_from_east_deg` anticlockwise from east
    /// (a scenario's `[frame]`; 0 gives east and north). Each cell is turned by the grid's
    /// own angle there, which for a polar-stereographic grid changes with longitude
    /// (NorKyst-800m: θ = 70° − lon, 2.3° across the paper's window).
    Frame { x_axis_from_east_deg: f64 },
}

impl RomsRequest {
    /// The paper's default: `u`, `v` at the surface, rows Y[100:200], columns X[0:155], 5 m.
    pub fn paper_default(path: impl Into<PathBuf>) -> Self {
        Self {
            path: path.into(),
            u_var: "u".into(),
            v_var: "v".into(),
            time_indices: (0..25).collect(),
            depth_index: 0,
            rows: 100..200,
            cols: 0..155,
            cell_size_m: 5.0,
            components: Components::Grid,
        }
    }
}

/// One imported time step.
#[derive(Debug, Clone)]
pub struct RomsSnapshot {
    pub time_index: usize,
    /// The file's time coordinate in seconds since 1970-01-01 (`time` variable), when it
    /// has that unit.
    pub time_value: Option<f64>,
    pub field: FlowField,
    /// The packed int16 values (invalid → `FILL`) and the divisor, when the source is
    /// int16-packed with a whole-number 1/scale_factor.
    pub packed: Option<(Vec<i16>, Vec<i16>, f64)>,
    pub u_invalid: usize,
    pub v_invalid: usize,
    /// Cells where u or v (or both) is invalid: the land of the imported field.
    pub land: usize,
}

/// The fill value of the packed form.
pub const FILL: i16 = -32767;

struct Component {
    values: Vec<f64>,
    valid: Vec<bool>,
    packed: Option<(Vec<i16>, f64)>,
}

fn read_component(path: &Path, var: &Variable<'_>, extents: Vec<Extent>, n: usize) -> Result<Component, FormatError> {
    let name = var.name();
    let scale = attr_f64(var, "scale_factor").unwrap_or(1.0);
    let offset = attr_f64(var, "add_offset").unwrap_or(0.0);
    let fill = attr_f64(var, "_FillValue");
    let missing = attr_f64(var, "missing_value");
    let is_short = matches!(
        var.vartype(),
        netcdf::types::NcVariableType::Int(netcdf::types::IntType::I16)
    );
    if is_short {
        let raw: Vec<i16> = var
            .get_values(extents)
            .map_err(|e| nc_err(path, format!("reading `{name}`"), e))?;
        debug_assert_eq!(raw.len(), n);
        // netCDF's default fill for short is −32767, which is also this format's.
        let fill = fill.unwrap_or(-32767.0);
        let valid: Vec<bool> = raw
            .iter()
            .map(|&p| p as f64 != fill && Some(p as f64) != missing)
            .collect();
        let divisor = 1.0 / scale;
        // scale_factor is often float32 (0.001f32 = 0.0010000000475), so compare at float32 precision.
        let exact = offset == 0.0 && (divisor - divisor.round()).abs() < 1e-6 * divisor.abs();
        let values = raw
            .iter()
            .zip(&valid)
            .map(|(&p, &ok)| match (ok, exact) {
                (false, _) => f64::NAN,
                (true, true) => p as f64 / divisor.round(),
                (true, false) => p as f64 * scale + offset,
            })
            .collect();
        let packed = exact.then(|| {
            (
                raw.iter()
                    .zip(&valid)
                    .map(|(&p, &ok)| if ok { p } else { FILL })
                    .collect(),
                divisor.round(),
            )
        });
        Ok(Component { values, valid, packed })
    } else {
        let raw: Vec<f64> = var
            .get_values(extents)
            .map_err(|e| nc_err(path, format!("reading `{name}`"), e))?;
        let valid: Vec<bool> = raw
            .iter()
            .map(|&x| x.is_finite() && Some(x) != fill && Some(x) != missing)
            .collect();
        let values = raw
            .iter()
            .zip(&valid)
            .map(|(&x, &ok)| if ok { x * scale + offset } else { f64::NAN })
            .collect();
        Ok(Component {
            values,
            valid,
            packed: None,
        })
    }
}

/// Reads a 2-D (Y, X) variable over the window, as f64.
fn read_window_2d(
    path: &Path,
    var: &Variable<'_>,
    req: &RomsRequest,
    y_len: usize,
    x_len: usize,
) -> Result<Vec<f64>, FormatError> {
    let name = var.name();
    let dims: Vec<usize> = var.dimensions().iter().map(|d| d.len()).collect();
    if dims != [y_len, x_len] {
        return Err(FormatError::content(
            path,
            format!("`{name}` has shape {dims:?}; expected the velocity grid's ({y_len}, {x_len})"),
        ));
    }
    var.get_values::<f64, _>((req.rows.clone(), req.cols.clone()))
        .map_err(|e| nc_err(path, format!("reading `{name}`"), e))
}

/// The angle of the grid's x axis anticlockwise from east at each window cell (degrees,
/// row-major like the field), from what the file says about its grid: eastward components
/// by their CF standard name (0°); a ROMS `angle` variable (the angle between the XI axis
/// and east); or a polar-stereographic grid mapping, where the angle is
/// λ0 − lon in the north (λ0 the straight vertical longitude) and lon − λ0 in the south,
/// with lon from a `lon` variable or, failing that, from the projection coordinates
/// (lon = λ0 + atan2(X, −Y) in the north, as PROJ's inverse gives it for NorKyst-800m).
fn grid_x_from_east_deg(
    path: &Path,
    file: &netcdf::File,
    u: &Variable<'_>,
    req: &RomsRequest,
    (y_len, x_len): (usize, usize),
) -> Result<Vec<f64>, FormatError> {
    let n = req.rows.len() * req.cols.len();
    let standard = attr_str(u, "standard_name").unwrap_or_default();
    if standard.starts_with("eastward") {
        return Ok(vec![0.0; n]);
    }
    if let Some(angle) = file.variable("angle") {
        let values = read_window_2d(path, &angle, req, y_len, x_len)?;
        let degrees = attr_str(&angle, "units").is_some_and(|u| u.starts_with("degree"));
        return Ok(values
            .into_iter()
            .map(|a| if degrees { a } else { a.to_degrees() })
            .collect());
    }
    let mapping = attr_str(u, "grid_mapping").and_then(|name| file.variable(&name));
    let polar = mapping
        .as_ref()
        .filter(|m| attr_str(m, "grid_mapping_name").as_deref() == Some("polar_stereographic"));
    let Some(m) = polar else {
        return Err(FormatError::content(
            path,
            format!(
                "cannot tell which way `{}` points: it is not an eastward component (standard_name `{standard}`), the file has no ROMS `angle` variable and no polar_stereographic grid mapping; to use the grid's components as they are, leave out the scenario's [frame]",
                req.u_var
            ),
        ));
    };
    let lon0 = attr_f64(m, "straight_vertical_longitude_from_pole")
        .or_else(|| attr_f64(m, "longitude_of_projection_origin"))
        .ok_or_else(|| {
            FormatError::content(
                path,
                format!(
                    "grid mapping `{}` has no straight_vertical_longitude_from_pole",
                    m.name()
                ),
            )
        })?;
    let north = attr_f64(m, "latitude_of_projection_origin").unwrap_or(90.0) > 0.0;
    let lon: Vec<f64> = match file.variable("lon") {
        Some(lon) => read_window_2d(path, &lon, req, y_len, x_len)?,
        None => {
            let dims = u.dimensions();
            let coord = |d: &netcdf::Dimension<'_>, range: &Range<usize>| {
                let name = d.name();
                let var = file.variable(&name).ok_or_else(|| {
                    FormatError::content(
                        path,
                        format!("no coordinate variable `{name}` to place the grid's cells"),
                    )
                })?;
                var.get_values::<f64, _>(range.clone())
                    .map_err(|e| nc_err(path, format!("reading `{name}`"), e))
            };
            let ys = coord(&dims[dims.len() - 2], &req.rows)?;
            let xs = coord(&dims[dims.len() - 1], &req.cols)?;
            ys.iter()
                .flat_map(|&y| {
                    xs.iter()
                        .map(move |&x| lon0 + if north { x.atan2(-y) } else { x.atan2(y) }.to_degrees())
                })
                .collect()
        }
    };
    Ok(lon
        .into_iter()
        .map(|l| if north { lon0 - l } else { l - lon0 })
        .collect())
}

/// Turns grid-axis components (u, v) by `alpha_deg` anticlockwise, in place.
fn turn(u: &mut [f64], v: &mut [f64], alpha_deg: &[f64]) {
    for ((u, v), a) in u.iter_mut().zip(v.iter_mut()).zip(alpha_deg) {
        let (s, c) = a.to_radians().sin_cos();
        (*u, *v) = (*u * c - *v * s, *u * s + *v * c);
    }
}

/// Imports the requested time steps.
pub fn import(req: &RomsRequest) -> Result<Vec<RomsSnapshot>, FormatError> {
    let path = req.path.as_path();
    let file = crate::cf::open(path)?;
    let var = |name: &str| {
        file.variable(name).ok_or_else(|| {
            let names: Vec<String> = file.variables().map(|v| v.name()).collect();
            FormatError::content(path, format!("no variable `{name}`; the file has {}", names.join(", ")))
        })
    };
    let (u, v) = (var(&req.u_var)?, var(&req.v_var)?);
    let dims = |x: &Variable<'_>| x.dimensions().iter().map(|d| (d.name(), d.len())).collect::<Vec<_>>();
    let (ud, vd) = (dims(&u), dims(&v));
    if ud.iter().map(|d| d.1).collect::<Vec<_>>() != vd.iter().map(|d| d.1).collect::<Vec<_>>() {
        return Err(FormatError::content(
            path,
            format!("`{}` has dimensions {ud:?} but `{}` has {vd:?}", req.u_var, req.v_var),
        ));
    }
    let shape = |d: &[(String, usize)]| d.iter().map(|(n, l)| format!("{n}={l}")).collect::<Vec<_>>().join(", ");
    let (y_len, x_len) = match ud.len() {
        2..=4 => (ud[ud.len() - 2].1, ud[ud.len() - 1].1),
        _ => {
            return Err(FormatError::content(
                path,
                format!(
                    "`{}` has dimensions ({}); expected (time, [depth,] Y, X)",
                    req.u_var,
                    shape(&ud)
                ),
            ));
        }
    };
    let window_ok = |r: &Range<usize>, len| r.start < r.end && r.end <= len;
    if !window_ok(&req.rows, y_len) || !window_ok(&req.cols, x_len) {
        return Err(FormatError::content(
            path,
            format!(
                "window rows {}..{} × columns {}..{} is off the grid ({}); rows must lie in 0..{y_len} and columns in 0..{x_len}",
                req.rows.start,
                req.rows.end,
                req.cols.start,
                req.cols.end,
                shape(&ud)
            ),
        ));
    }
    let (time_len, depth_len) = match ud.len() {
        4 => (ud[0].1, ud[1].1),
        3 => (ud[0].1, 1),
        _ => (1, 1),
    };
    if req.depth_index >= depth_len {
        return Err(FormatError::content(
            path,
            format!("depth index {} is off the depth axis (0..{depth_len})", req.depth_index),
        ));
    }
    // Times are kept only when their unit is a CF "UNIT since DATE"; anything else is left
    // unlabelled rather than mislabelled.
    let times: Option<Vec<f64>> = file.variable("time").and_then(|t| unix_times(path, &t).ok());
    let turn_by_deg: Option<Vec<f64>> = match req.components {
        Components::Grid => None,
        Components::Frame { x_axis_from_east_deg } => Some(
            grid_x_from_east_deg(path, &file, &u, req, (y_len, x_len))?
                .into_iter()
                .map(|theta| theta - x_axis_from_east_deg)
                .collect(),
        ),
    };
    let (rows, cols) = (req.rows.len(), req.cols.len());
    let grid = Grid::new(cols, rows, req.cell_size_m, Point::default()).map_err(|source| FormatError::Field {
        path: path.into(),
        source,
    })?;
    let mut out = Vec::new();
    for &t in &req.time_indices {
        if t >= time_len {
            return Err(FormatError::content(
                path,
                format!("time index {t} is off the time axis (0..{time_len})"),
            ));
        }
        let mut ext: Vec<Extent> = Vec::new();
        if ud.len() >= 3 {
            ext.push(t.into());
        }
        if ud.len() == 4 {
            ext.push(req.depth_index.into());
        }
        ext.push(req.rows.clone().into());
        ext.push(req.cols.clone().into());
        let mut cu = read_component(path, &u, ext.clone(), grid.len())?;
        let mut cv = read_component(path, &v, ext, grid.len())?;
        let water: Vec<bool> = cu.valid.iter().zip(&cv.valid).map(|(a, b)| *a && *b).collect();
        if let Some(alpha) = &turn_by_deg {
            turn(&mut cu.values, &mut cv.values, alpha);
        }
        let field = FlowField::new(grid, cu.values, cv.values, water.clone()).map_err(|source| FormatError::Field {
            path: path.into(),
            source,
        })?;
        // Turned components are no longer the file's integers, so they have no exact packed form.
        let packed = match (cu.packed, cv.packed) {
            (Some((pu, du)), Some((pv, dv))) if du == dv && turn_by_deg.is_none() => Some((pu, pv, du)),
            _ => None,
        };
        out.push(RomsSnapshot {
            time_index: t,
            time_value: times.as_ref().and_then(|ts| ts.get(t).copied()),
            field,
            packed,
            u_invalid: cu.valid.iter().filter(|&&ok| !ok).count(),
            v_invalid: cv.valid.iter().filter(|&&ok| !ok).count(),
            land: water.iter().filter(|&&w| !w).count(),
        });
    }
    Ok(out)
}

/// `seconds since 1970-01-01` as an ISO date and hour (CF's usual time unit for these
/// files; the civil-from-days conversion is exact for the Gregorian calendar).
pub fn utc_label(seconds: f64) -> String {
    let secs = seconds.floor() as i64;
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Howard Hinnant's days-to-civil algorithm.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60
    )
}

/// The packed set of an import, for embedding (`driftfleet field pack`).
pub fn pack(req: &RomsRequest, snapshots: &[RomsSnapshot], credit: &str) -> Result<PackedFieldSet, FormatError> {
    let path = req.path.as_path();
    let first = snapshots
        .first()
        .ok_or_else(|| FormatError::content(path, "no time steps to pack"))?;
    let mut fields = Vec::new();
    let mut scale = None;
    for s in snapshots {
        let (u, v, d) = s.packed.clone().ok_or_else(|| {
            FormatError::content(
                path,
                if req.components == Components::Grid {
                    "velocities are not int16 with a whole-number 1/scale_factor; only such files pack exactly"
                } else {
                    "velocities turned to a frame are not the file's integers; pack grid components"
                },
            )
        })?;
        if *scale.get_or_insert(d) != d {
            return Err(FormatError::content(path, "time steps have different packing"));
        }
        let name = match s.time_value {
            Some(t) => format!("time index {} ({})", s.time_index, utc_label(t)),
            None => format!("time index {}", s.time_index),
        };
        fields.push(PackedField { name, u, v });
    }
    let file_name = path
        .file_name()
        .map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned());
    Ok(PackedFieldSet {
        grid: *first.field.grid(),
        scale: scale.unwrap_or(1.0),
        fill: FILL,
        meta: vec![
            ("source".into(), file_name),
            (
                "variables".into(),
                format!("{}, {} at depth index {}", req.u_var, req.v_var, req.depth_index),
            ),
            (
                "window".into(),
                format!(
                    "Y[{}:{}], X[{}:{}]",
                    req.rows.start, req.rows.end, req.cols.start, req.cols.end
                ),
            ),
            ("credit".into(), credit.into()),
        ],
        fields,
    })
}
