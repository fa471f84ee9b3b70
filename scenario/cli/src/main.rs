//! The `driftfleet` command line. It only wires: parse arguments, read files through
//! `driftfleet-formats`, call the science crates, draw with `driftfleet-figures`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod advect;
mod assimilate;
mod deploy;
mod field;
mod flags;
mod mission;
mod net;
mod results;
mod scenario;
mod settings;
mod study;

/// driftfleet: an autonomous surface vehicle and a team of passive drifters survey a
/// marine flow field together.
///
/// Start with `driftfleet field list` to see the flow fields (the embedded NorKyst-800m
/// default set and synthetic ones), `driftfleet field show norkyst:0 --out field.png` to
/// look at one, and `driftfleet advect --field norkyst:0 --out traj.csv --plot traj.png`
/// to drift particles through it.
#[derive(Parser)]
#[command(name = "driftfleet", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List, inspect, draw, import and export flow fields.
    #[command(subcommand)]
    Field(field::FieldCommand),
    /// Drift particles through a field and write their trajectories.
    Advect(advect::AdvectArgs),
    /// Gaussian-process posterior (mean u, v and variance) at every water cell from samples.
    Assimilate(assimilate::AssimilateArgs),
    /// Run a whole survey mission with the in-memory driver and write metrics and figures.
    Mission(mission::MissionArgs),
    /// Run a mission with every agent on its own Zenoh session in this process.
    Run(net::RunArgs),
    /// A Zenoh router for agents in other processes or on other machines.
    Router(net::RouterArgs),
    /// Who is up in a run: every agent's liveliness token, every real drifter's device,
    /// and the realtime clock's epoch, as seen through a router (a pre-flight check).
    Status(net::StatusArgs),
    /// Run one agent (or the clock) of a mission in this process, through a router.
    Agent(net::AgentArgs),
    /// Run a mission as a router plus one process per agent, supervised.
    Launch(net::LaunchArgs),
    /// Hand a lockstep recording's messages (`run --record FILE.mcap`) to fresh agents and
    /// check that every one answers as recorded.
    Replay(net::ReplayArgs),
    /// Run a recorded mission again, in memory, from its recording's scenario and fixes.
    Rerun(net::RerunArgs),
    /// What a deployment is made from: the fleet's identities (for its certificates) and
    /// the access control its routers enforce.
    #[command(subcommand)]
    Deploy(deploy::DeployCommand),
    /// Show the resolved scenario or check a scenario file.
    #[command(subcommand)]
    Scenario(scenario::ScenarioCommand),
    /// Run a study (the paper's experiment), sharded and resumable, or merge shards.
    #[command(subcommand)]
    Study(study::StudyCommand),
    /// Rebuild a study's tables, figures and Markdown summary from its folder alone.
    Report {
        /// The study folder.
        dir: PathBuf,
    },
    /// The survey strategies a scenario may name, and whether each carries drifters.
    Strategies {
        /// Only the names, one per line (for scripts).
        #[arg(long)]
        names: bool,
    },
}

/// `driftfleet strategies`: the one list of strategies (`driftfleet_mission::strategy::ALL`).
fn strategies(names: bool) -> anyhow::Result<()> {
    for s in driftfleet_mission::strategy::ALL {
        if names {
            println!("{}", s.name);
        } else {
            let drifters = if s.carries_drifters { "drifters" } else { "ASV only" };
            println!("{:<18} {drifters:<9} {}", s.name, s.summary);
        }
    }
    Ok(())
}

/// Make sure the directory that will hold `path` exists.
pub(crate) fn ensure_parent(path: &std::path::Path) -> anyhow::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| anyhow::anyhow!("creating directory {}: {e}", dir.display()))?;
    }
    Ok(())
}

/// An estimate as CF-1.8 netCDF (`driftfleet_formats::estimate_nc`).
#[cfg(feature = "netcdf")]
pub(crate) fn write_estimate_nc(
    path: &std::path::Path,
    post: &driftfleet_estimate::Posterior,
    t_s: f64,
    frame: Option<&driftfleet_ocean::GeoFrame>,
) -> anyhow::Result<()> {
    ensure_parent(path)?;
    Ok(driftfleet_formats::estimate_nc::write(path, post, t_s, frame)?)
}

#[cfg(not(feature = "netcdf"))]
pub(crate) fn write_estimate_nc(
    path: &std::path::Path,
    _post: &driftfleet_estimate::Posterior,
    _t_s: f64,
    _frame: Option<&driftfleet_ocean::GeoFrame>,
) -> anyhow::Result<()> {
    can_write_estimate_nc(path)
}

/// Whether this build can write an estimate as netCDF: asked before a mission runs, so
/// that a build without it says so before the work, not after.
pub(crate) fn can_write_estimate_nc(path: &std::path::Path) -> anyhow::Result<()> {
    if cfg!(feature = "netcdf") {
        return Ok(());
    }
    anyhow::bail!(
        "{}: this driftfleet was built without netCDF support; install libnetcdf-dev and rebuild with `cargo build --release --features netcdf`, or write the estimate as CSV (a name ending in .csv)",
        path.display()
    )
}

/// A field named on the command line: a `.csv` file or a catalog spec.
pub(crate) fn load_field(spec: &str) -> anyhow::Result<driftfleet_ocean::FlowField> {
    Ok(driftfleet_session::load_field(spec)?)
}

/// A scenario's field: its netCDF import when it has one, else its `field`.
pub(crate) fn load_scenario_field(s: &driftfleet_scenario::Scenario) -> anyhow::Result<driftfleet_ocean::FlowField> {
    match &s.import {
        Some(i) => field::import_for_scenario(i, s.frame.as_ref()),
        None => load_field(&s.field),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Die quietly when the reader of our output goes away (`driftfleet … | head`), as
    // command-line tools do, instead of panicking in println!. Not the commands that hold
    // sessions: a TLS link writes to its socket with write(2), and a peer that has gone
    // would kill the process instead of closing the link.
    let holds_sessions = matches!(
        cli.command,
        Command::Run(_) | Command::Router(_) | Command::Status(_) | Command::Agent(_) | Command::Launch(_)
    );
    #[cfg(unix)]
    if !holds_sessions {
        // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    driftfleet_bus::log_from_env();
    let result = match cli.command {
        Command::Field(c) => field::run(c),
        Command::Advect(a) => advect::run(a),
        Command::Assimilate(a) => assimilate::run(a),
        Command::Mission(a) => mission::run(a),
        Command::Run(a) => net::run(a),
        Command::Router(a) => net::router(a),
        Command::Status(a) => net::status(a),
        Command::Agent(a) => net::agent(a),
        Command::Launch(a) => net::launch(a, &std::env::args().collect::<Vec<_>>()),
        Command::Replay(a) => net::replay(a),
        Command::Rerun(a) => net::rerun(a),
        Command::Deploy(c) => deploy::run(c),
        Command::Scenario(c) => scenario::run(c),
        Command::Study(c) => study::run(c),
        Command::Report { dir } => study::report(&dir),
        Command::Strategies { names } => strategies(names),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
