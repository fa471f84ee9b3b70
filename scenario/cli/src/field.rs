//! `driftfleet field …`

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Subcommand};
use driftfleet_figures::FieldPlot;
use driftfleet_ocean::catalog::{CATALOG, COMMON_OPTIONS};

use crate::{ensure_parent, load_field};

#[derive(Subcommand)]
pub enum FieldCommand {
    /// The named fields and their options.
    List,
    /// Size, speed range and water fraction of a field.
    Info {
        /// A field spec (see `field list`) or a field CSV.
        field: String,
    },
    /// Per-component mean and variance over water, about zero and about the mean (the
    /// numbers a GP prior is chosen from); by default every embedded NorKyst field.
    Stats {
        /// Field specs or CSVs (default: norkyst:0 … norkyst:24).
        fields: Vec<String>,
    },
    /// Draw a field: speed colour map (m/s), arrows for direction, land in grey.
    Show {
        field: String,
        #[arg(long, default_value = "field.png")]
        out: PathBuf,
        /// One arrow every N cells (default: about 30 across).
        #[arg(long, default_value_t = 0)]
        arrows_every: usize,
    },
    /// Write a field as CSV (`i,j,x_m,y_m,u_mps,v_mps`; land rows have empty velocities).
    Export {
        field: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// Import one time step of a CF/ROMS netCDF file to a field CSV (needs the `netcdf` feature).
    Import {
        #[command(flatten)]
        nc: NcArgs,
        /// Time index to import.
        #[arg(long, default_value_t = 0)]
        time: usize,
        #[arg(long)]
        out: PathBuf,
    },
    /// Pack several time steps of a netCDF file into the embedded format (how
    /// `agents/ocean/data/norkyst_default.dff` is made; needs the `netcdf` feature).
    Pack {
        #[command(flatten)]
        nc: NcArgs,
        /// Time indices, as a range `START:END` (end excluded).
        #[arg(long, default_value = "0:25")]
        times: String,
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Args)]
pub struct NcArgs {
    /// The netCDF file.
    pub file: PathBuf,
    /// Window rows (Y index) as START:END, end excluded.
    #[arg(long, default_value = "100:200")]
    pub rows: String,
    /// Window columns (X index) as START:END, end excluded.
    #[arg(long, default_value = "0:155")]
    pub cols: String,
    /// Target cell size in metres (velocities are kept).
    #[arg(long, default_value_t = 5.0)]
    pub cell_size: f64,
    /// Depth index for 4-D variables.
    #[arg(long, default_value_t = 0)]
    pub depth: usize,
    #[arg(long, default_value = "u")]
    pub u_var: String,
    #[arg(long, default_value = "v")]
    pub v_var: String,
    /// Turn the velocity components, cell by cell, from the file's grid axes to a frame whose
    /// x axis is this many degrees anticlockwise from east (0: east and north), as a
    /// scenario's `[frame] rotation_deg`. Left out: the grid's components as stored.
    #[arg(long, value_name = "DEG")]
    pub frame_rotation_deg: Option<f64>,
}

/// The components an import gives: the grid's, or turned to a frame's axes.
#[cfg(feature = "netcdf")]
fn components(frame_rotation_deg: Option<f64>) -> driftfleet_formats::roms::Components {
    match frame_rotation_deg {
        None => driftfleet_formats::roms::Components::Grid,
        Some(x_axis_from_east_deg) => driftfleet_formats::roms::Components::Frame { x_axis_from_east_deg },
    }
}

#[cfg_attr(not(feature = "netcdf"), allow(dead_code))]
fn parse_range(name: &str, text: &str) -> anyhow::Result<std::ops::Range<usize>> {
    let (a, b) = text
        .split_once(':')
        .with_context(|| format!("--{name} {text:?}: expected START:END, e.g. 100:200"))?;
    let a: usize = a
        .trim()
        .parse()
        .with_context(|| format!("--{name} {text:?}: start is not a whole number"))?;
    let b: usize = b
        .trim()
        .parse()
        .with_context(|| format!("--{name} {text:?}: end is not a whole number"))?;
    anyhow::ensure!(a < b, "--{name} {text:?}: the end must be after the start");
    Ok(a..b)
}

pub fn run(cmd: FieldCommand) -> anyhow::Result<()> {
    match cmd {
        FieldCommand::List => {
            println!("Named fields (FIELD arguments; a path ending in .csv is read as a field CSV):\n");
            for e in CATALOG {
                println!(
                    "  {:<55} {}",
                    e.spec,
                    e.about.split_whitespace().collect::<Vec<_>>().join(" ")
                );
            }
            println!("\nOptions for every spec: {COMMON_OPTIONS}.");
            println!("Example: driftfleet field show eddies:count=8,seed=3 --out eddies.png");
            println!("\n{}.", driftfleet_ocean::embedded::CREDIT);
            Ok(())
        }
        FieldCommand::Info { field } => {
            let f = load_field(&field)?;
            let g = f.grid();
            let (lo, hi) = f.speed_range_mps();
            println!("field        {field}");
            println!(
                "grid         {} columns × {} rows, {} m cells ({} m × {} m)",
                g.cols,
                g.rows,
                g.cell_size_m,
                g.width_m(),
                g.height_m()
            );
            println!(
                "origin       ({}, {}) m (lower-left corner of cell (0, 0))",
                g.origin.x_m, g.origin.y_m
            );
            println!("speed        {lo:.3} … {hi:.3} m/s over water");
            println!(
                "water        {:.2} % ({} land cells)",
                100.0 * f.water_fraction(),
                f.water().iter().filter(|w| !**w).count()
            );
            Ok(())
        }
        FieldCommand::Stats { fields } => {
            let fields = if fields.is_empty() {
                (0..driftfleet_ocean::embedded::NORKYST_DEFAULT_COUNT)
                    .map(|k| format!("norkyst:{k}"))
                    .collect()
            } else {
                fields
            };
            println!(
                "{:<12} {:>9} {:>9} {:>12} {:>12} {:>12} {:>12}",
                "field", "mean u", "mean v", "var u (0)", "var v (0)", "var u (mean)", "var v (mean)"
            );
            let mut about = (Vec::new(), Vec::new());
            for name in &fields {
                let s = load_field(name)?.component_stats();
                println!(
                    "{name:<12} {:>9.4} {:>9.4} {:>12.4} {:>12.4} {:>12.4} {:>12.4}",
                    s.mean_mps[0],
                    s.mean_mps[1],
                    s.var_about_zero[0],
                    s.var_about_zero[1],
                    s.var_about_mean[0],
                    s.var_about_mean[1]
                );
                about.0.extend(s.var_about_zero);
                about.1.extend(s.var_about_mean);
            }
            let median = |v: &mut Vec<f64>| {
                v.sort_by(f64::total_cmp);
                (v[0], v[v.len() / 2], v[v.len() - 1])
            };
            let (z, m) = (median(&mut about.0), median(&mut about.1));
            println!(
                "component variance ((m/s)², u and v of {} fields): about zero min {:.4}, median {:.4}, max {:.4}; about the field mean min {:.4}, median {:.4}, max {:.4}",
                fields.len(),
                z.0,
                z.1,
                z.2,
                m.0,
                m.1,
                m.2
            );
            Ok(())
        }
        FieldCommand::Show {
            field,
            out,
            arrows_every,
        } => {
            let f = load_field(&field)?;
            ensure_parent(&out)?;
            driftfleet_figures::field_png(
                &out,
                &f,
                &FieldPlot {
                    title: field.clone(),
                    arrows_every,
                    tracks: vec![],
                },
            )?;
            println!("wrote {}", out.display());
            Ok(())
        }
        FieldCommand::Export { field, out } => {
            let f = load_field(&field)?;
            ensure_parent(&out)?;
            driftfleet_formats::field_csv::write(&out, &f)?;
            println!("wrote {} ({} cells)", out.display(), f.grid().len());
            Ok(())
        }
        FieldCommand::Import { nc, time, out } => import(nc, time, out),
        FieldCommand::Pack { nc, times, out } => pack(nc, times, out),
    }
}

#[cfg(feature = "netcdf")]
fn request(nc: &NcArgs, times: Vec<usize>) -> anyhow::Result<driftfleet_formats::roms::RomsRequest> {
    Ok(driftfleet_formats::roms::RomsRequest {
        path: nc.file.clone(),
        u_var: nc.u_var.clone(),
        v_var: nc.v_var.clone(),
        time_indices: times,
        depth_index: nc.depth,
        rows: parse_range("rows", &nc.rows)?,
        cols: parse_range("cols", &nc.cols)?,
        cell_size_m: nc.cell_size,
        components: components(nc.frame_rotation_deg),
    })
}

#[cfg(feature = "netcdf")]
fn import(nc: NcArgs, time: usize, out: PathBuf) -> anyhow::Result<()> {
    let req = request(&nc, vec![time])?;
    let snap = driftfleet_formats::roms::import(&req)?.remove(0);
    ensure_parent(&out)?;
    driftfleet_formats::field_csv::write(&out, &snap.field)?;
    println!(
        "wrote {}: {} × {} cells of {} m; u invalid at {}, v invalid at {}, land (either) {}",
        out.display(),
        snap.field.grid().cols,
        snap.field.grid().rows,
        nc.cell_size,
        snap.u_invalid,
        snap.v_invalid,
        snap.land
    );
    Ok(())
}

#[cfg(feature = "netcdf")]
fn pack(nc: NcArgs, times: String, out: PathBuf) -> anyhow::Result<()> {
    let req = request(&nc, parse_range("times", &times)?.collect())?;
    let pb = indicatif::ProgressBar::new_spinner().with_message(format!("reading {}", nc.file.display()));
    pb.enable_steady_tick(std::time::Duration::from_millis(100));
    let snaps = driftfleet_formats::roms::import(&req)?;
    pb.finish_and_clear();
    let set = driftfleet_formats::roms::pack(&req, &snaps, driftfleet_ocean::embedded::CREDIT)?;
    ensure_parent(&out)?;
    std::fs::write(&out, set.encode()).with_context(|| format!("writing {}", out.display()))?;
    println!(
        "wrote {}: {} fields of {} × {} cells",
        out.display(),
        set.fields.len(),
        set.grid.cols,
        set.grid.rows
    );
    Ok(())
}

#[cfg(not(feature = "netcdf"))]
fn import(nc: NcArgs, _time: usize, _out: PathBuf) -> anyhow::Result<()> {
    no_netcdf(&nc)
}

#[cfg(not(feature = "netcdf"))]
fn pack(nc: NcArgs, _times: String, _out: PathBuf) -> anyhow::Result<()> {
    no_netcdf(&nc)
}

#[cfg(not(feature = "netcdf"))]
fn no_netcdf(nc: &NcArgs) -> anyhow::Result<()> {
    anyhow::bail!(
        "{}: this driftfleet was built without netCDF support; install libnetcdf-dev and rebuild with `cargo build --release --features netcdf`",
        nc.file.display()
    )
}

/// A scenario's `[import]`: one time step of a netCDF file as a field, its components along
/// the scenario's `[frame]` when it has one (else the grid's, as stored).
#[cfg(feature = "netcdf")]
pub fn import_for_scenario(
    i: &driftfleet_scenario::Import,
    frame: Option<&driftfleet_scenario::Frame>,
) -> anyhow::Result<driftfleet_ocean::FlowField> {
    let req = driftfleet_formats::roms::RomsRequest {
        path: PathBuf::from(&i.file),
        u_var: i.u_var.clone(),
        v_var: i.v_var.clone(),
        time_indices: vec![i.time],
        depth_index: i.depth,
        rows: parse_range("rows", &i.rows).context("scenario key import.rows")?,
        cols: parse_range("cols", &i.cols).context("scenario key import.cols")?,
        cell_size_m: i.cell_size_m,
        components: components(frame.map(|f| f.rotation_deg)),
    };
    Ok(driftfleet_formats::roms::import(&req)?.remove(0).field)
}

/// Without the `netcdf` feature a scenario's `[import]` cannot be read.
#[cfg(not(feature = "netcdf"))]
pub fn import_for_scenario(
    i: &driftfleet_scenario::Import,
    _frame: Option<&driftfleet_scenario::Frame>,
) -> anyhow::Result<driftfleet_ocean::FlowField> {
    anyhow::bail!(
        "scenario [import] of {}: this driftfleet was built without netCDF support; install libnetcdf-dev and rebuild with `cargo build --release --features netcdf`, or import it once with `driftfleet field import` and name the CSV in `field`",
        i.file
    )
}
