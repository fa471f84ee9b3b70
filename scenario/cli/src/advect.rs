//! `driftfleet advect …`

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use driftfleet_figures::FieldPlot;
use driftfleet_formats::seeds_csv::{self, Seed};
use driftfleet_ocean::advect::advect_batch_into;
use driftfleet_ocean::{
    Advection, Collect, DrifterPhysics, FlowField, Point, Scheme, Track, TrackEnd, TrackPoint, TrackSink, Trajectory,
};
use indicatif::{ProgressBar, ProgressStyle};

use crate::flags::by_flag;
use crate::{ensure_parent, load_field};

use driftfleet_ocean::advect::MAX_KEPT_POINTS as MAX_POINTS;

#[derive(Args)]
pub struct AdvectArgs {
    /// A field spec (see `field list`) or a field CSV `i,j,x_m,y_m,u_mps,v_mps`.
    #[arg(long, default_value = "norkyst:0")]
    field: String,
    /// Seeds CSV with columns `id,x_m,y_m` (default: a 5 × 4 lattice over the water).
    #[arg(long)]
    seeds: Option<PathBuf>,
    /// Column of the seeds CSV holding x (m).
    #[arg(long, default_value = "x_m")]
    x_column: String,
    /// Column of the seeds CSV holding y (m).
    #[arg(long, default_value = "y_m")]
    y_column: String,
    /// euler | midpoint | opendrift-rk4 (OpenDrift's variant) | rk4 (classic).
    #[arg(long, default_value = "rk4")]
    scheme: String,
    /// Time step in seconds.
    #[arg(long, default_value_t = 5.0)]
    dt: f64,
    /// How long to drift, e.g. 4h, 90min, 3600s.
    #[arg(long, default_value = "4h")]
    duration: String,
    /// Horizontal diffusivity K (m²/s) of the true drifter model (0: pure advection).
    #[arg(long, default_value_t = 0.0)]
    diffusivity: f64,
    /// Drifter slip factor: drifter velocity = (1 + slip) × water velocity.
    #[arg(long, default_value_t = 0.0)]
    slip_factor: f64,
    /// Seed of the random walk (with --diffusivity).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output trajectories `id,t_seconds,x_m,y_m,inside`.
    #[arg(long, default_value = "traj.csv")]
    out: PathBuf,
    /// Also draw the tracks over the field to this PNG.
    #[arg(long)]
    plot: Option<PathBuf>,
}

/// Collects a trajectory and ticks the progress bar when it ends.
struct Ticking<'a> {
    inner: Collect,
    pb: &'a ProgressBar,
}

impl TrackSink for Ticking<'_> {
    type Output = Trajectory;

    fn point(&mut self, point: TrackPoint) {
        self.inner.point(point);
    }

    fn finish(self, end: TrackEnd) -> Trajectory {
        self.pb.inc(1);
        self.inner.finish(end)
    }
}

fn default_seeds(field: &FlowField) -> Vec<Seed> {
    let g = field.grid();
    let mut seeds = Vec::new();
    for a in 0..4 {
        for b in 0..5 {
            let p = Point::new(
                g.origin.x_m + g.width_m() * (b as f64 + 0.5) / 5.0,
                g.origin.y_m + g.height_m() * (a as f64 + 0.5) / 4.0,
            );
            if !field.is_land_at(p) {
                seeds.push(Seed {
                    id: seeds.len() as u64,
                    p,
                });
            }
        }
    }
    seeds
}

pub fn run(a: AdvectArgs) -> anyhow::Result<()> {
    let field = load_field(&a.field)?;
    let scheme = Scheme::parse(&a.scheme)?;
    let duration = humantime::parse_duration(&a.duration).with_context(|| {
        format!(
            "--duration {:?}: expected a duration such as 4h, 90min or 3600s",
            a.duration
        )
    })?;
    let cfg = Advection::new(scheme, a.dt, duration.as_secs_f64()).map_err(by_flag)?;
    let seeds = match &a.seeds {
        Some(p) => seeds_csv::read(p, &a.x_column, &a.y_column)?,
        None => default_seeds(&field),
    };
    // Every point is kept for the output: bound their count before computing any.
    let points = seeds.len() as f64 * (cfg.steps() as f64 + 1.0);
    anyhow::ensure!(
        points <= MAX_POINTS,
        "--duration {} at --dt {} for {} seeds is {points:.3e} trajectory points; at most {MAX_POINTS:e} are written (shorten the duration, lengthen dt or use fewer seeds)",
        a.duration,
        a.dt,
        seeds.len()
    );
    let physics = DrifterPhysics {
        slip_factor: a.slip_factor,
        slip_velocity_mps: [0.0, 0.0],
        diffusivity_m2ps: a.diffusivity,
    };
    physics.validate().map_err(by_flag)?;
    let starts: Vec<Point> = seeds.iter().map(|s| s.p).collect();
    let pb = ProgressBar::new(starts.len() as u64).with_style(
        ProgressStyle::with_template("{spinner} advecting {pos}/{len} particles [{elapsed_precise}]")
            .expect("static template"),
    );
    let tracks: Vec<Trajectory> = if physics == DrifterPhysics::NONE {
        advect_batch_into(&field, &starts, cfg, |_| Ticking {
            inner: Collect::default(),
            pb: &pb,
        })
    } else {
        physics.drift_batch_with(&field, &starts, cfg, a.seed, |_, t: Track<'_>| {
            let traj = t.collect_trajectory();
            pb.inc(1);
            traj
        })
    };
    pb.finish_and_clear();
    ensure_parent(&a.out)?;
    driftfleet_formats::trajectory_csv::write(
        &a.out,
        seeds.iter().zip(&tracks).map(|(s, t)| (s.id, t.points.as_slice())),
    )?;
    let count = |e: TrackEnd| tracks.iter().filter(|t| t.end == e).count();
    println!(
        "wrote {}: {} trajectories, {} steps of {} s ({}); ended: {} at duration, {} left the domain, {} stranded",
        a.out.display(),
        tracks.len(),
        cfg.steps(),
        cfg.dt_s,
        scheme.name(),
        count(TrackEnd::Duration),
        count(TrackEnd::LeftDomain),
        count(TrackEnd::Stranded),
    );
    if let Some(plot) = &a.plot {
        let lines: Vec<Vec<Point>> = tracks.iter().map(|t| t.points.iter().map(|p| p.p).collect()).collect();
        ensure_parent(plot)?;
        driftfleet_figures::field_png(
            plot,
            &field,
            &FieldPlot {
                title: format!(
                    "{} — {} trajectories, {} ({} s)",
                    a.field,
                    tracks.len(),
                    scheme.name(),
                    cfg.dt_s
                ),
                arrows_every: 0,
                tracks: lines.iter().map(|l| l.as_slice()).collect(),
            },
        )?;
        println!("wrote {}", plot.display());
    }
    Ok(())
}
