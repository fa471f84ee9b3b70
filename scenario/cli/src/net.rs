//! The commands that run a mission over Zenoh: `run` (every agent in this process),
//! `router`, `agent` (one agent or the clock in this process) and `launch` (a router and
//! one process per agent, supervised).

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use driftfleet_bus::{Node, NodeConfig};
use driftfleet_mission::msg::Body;
use driftfleet_mission::{MissionConfig, in_memory};
use driftfleet_runtime::{BadMessages, BusStats, Clock, ClockOptions, Topology, digest, run_agent_observed, run_clock};
use driftfleet_wire::AgentId;
use driftfleet_wire::KeySpace;

use crate::flags::by_flag;
use crate::load_scenario_field;
use crate::mission::progress_bar;
use crate::settings::{SettingsArgs, mission_config};

/// What every mission-over-Zenoh command shares.
#[derive(Args)]
pub struct NetArgs {
    #[command(flatten)]
    settings: SettingsArgs,
    /// lockstep (as fast as possible, results identical to `mission`) or realtime (wall
    /// clock × --speed, no barrier) [clock.mode; lockstep].
    #[arg(long)]
    clock: Option<String>,
    /// Realtime: simulated seconds per wall second [clock.speed; 1].
    #[arg(long)]
    speed: Option<f64>,
    /// The run's name, its key prefix (driftfleet/v1/NAME/…): runs with different names
    /// share a router without seeing each other [clock.run; default].
    #[arg(long)]
    run: Option<String>,
    /// How long an agent's token may be gone before it counts as lost (a link's outage or
    /// a process started again within it is ridden out) [clock.lost_after; 30s].
    #[arg(long)]
    lost_after: Option<String>,
}

/// A mission over Zenoh, resolved: the scenario, the truth, the mission, the clock.
pub(crate) struct Net {
    pub(crate) scenario: driftfleet_scenario::Scenario,
    pub(crate) truth: Arc<driftfleet_ocean::FlowField>,
    pub(crate) cfg: MissionConfig,
    clock: Clock,
    pub(crate) keys: KeySpace,
    lost_after: Duration,
}

/// Mutual TLS for a command's session, from a fleet's certificate folder.
#[derive(Args, Clone, Default)]
pub struct TlsArgs {
    /// Mutual TLS with the fleet's certificates: a folder as deploy/certs/make-certs.sh
    /// writes it (ca.pem, NAME.pem, NAME.key). Every endpoint becomes tls/…; a peer
    /// without a certificate the fleet's CA signed cannot open a session.
    #[arg(long, value_name = "DIR")]
    certs: Option<PathBuf>,
    /// The identity (certificate common name) this process presents [by role:
    /// agent-planner, agent-asv-0, agent-clock, drifter-7 for replay-drifter, router, crew
    /// for status].
    #[arg(long, value_name = "NAME")]
    identity: Option<String>,
}

impl TlsArgs {
    /// `session` over mutual TLS when --certs is given, as `identity` unless --identity.
    fn secure(&self, session: NodeConfig, identity: &str) -> anyhow::Result<NodeConfig> {
        let Some(dir) = &self.certs else {
            if let Some(i) = &self.identity {
                bail!("--identity {i}: an identity is a certificate's; give the fleet's folder with --certs DIR");
            }
            return Ok(session);
        };
        let identity = self.identity.as_deref().unwrap_or(identity);
        let files = driftfleet_bus::TlsFiles::in_folder(dir, identity).context("--certs")?;
        Ok(session.with_tls(files))
    }
}

impl Net {
    fn driver(&self, how: &str) -> String {
        match self.clock {
            Clock::Realtime { speed } => format!("zenoh, {how}, realtime ×{speed}"),
            Clock::Lockstep => format!("zenoh, {how}, lockstep"),
        }
    }

    fn out(&self, flag: &Option<PathBuf>) -> PathBuf {
        flag.clone()
            .unwrap_or_else(|| PathBuf::from(&self.scenario.outputs.dir))
    }
}

impl NetArgs {
    pub(crate) fn resolve(&self) -> anyhow::Result<Net> {
        let mut scenario = self.settings.scenario()?;
        if let Some(c) = &self.clock {
            scenario.clock.mode = c.clone();
        }
        if let Some(x) = self.speed {
            scenario.clock.speed = x;
        }
        if let Some(r) = &self.run {
            scenario.clock.run = r.clone();
        }
        if let Some(l) = &self.lost_after {
            scenario.clock.lost_after = l.clone();
        }
        scenario.check().map_err(crate::settings::by_flag_if_set)?;
        let lost_after = Duration::from_secs_f64(scenario.lost_after_s().map_err(crate::settings::by_flag_if_set)?);
        let clock = match scenario.clock.mode.as_str() {
            "realtime" => Clock::Realtime {
                speed: scenario.clock.speed,
            },
            _ => Clock::Lockstep,
        };
        let keys = KeySpace::new(&scenario.clock.run).context("the run's name (--run, clock.run)")?;
        let truth = Arc::new(load_scenario_field(&scenario)?);
        let cfg = mission_config(&scenario, &truth)?;
        Ok(Net {
            scenario,
            truth,
            cfg,
            clock,
            keys,
            lost_after,
        })
    }
}

#[derive(Args)]
pub struct RunArgs {
    #[command(flatten)]
    net: NetArgs,
    /// Output directory for what `mission` writes plus links.csv and bus.json [outputs.dir].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run a router in this process listening here, so that peers outside it can join
    /// (default: the agents' sessions form a private mesh, one hop a message).
    #[arg(long)]
    listen: Option<String>,
    /// Record every message of the run, with its JSON Schema, into this MCAP file
    /// (Foxglove opens it; `driftfleet replay FILE` runs the mission again from it).
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// With --listen: mutual TLS with the fleet's certificates (every session of the run
    /// presents its identity's), and the router enforces the access control `deploy acl`
    /// makes for the scenario (written to OUT/router-rules.json5).
    #[arg(long, value_name = "DIR")]
    certs: Option<PathBuf>,
}

/// A router listening beyond loopback without certificates lets anyone who reaches it
/// say anything on the run: said once, on stderr.
fn warn_if_open(listen: &[String], certs: bool) {
    let beyond_loopback = |e: &String| !(e.contains("/127.") || e.contains("/[::1]") || e.contains("/localhost:"));
    if let Some(e) = listen.iter().find(|e| beyond_loopback(e))
        && !certs
    {
        eprintln!(
            "driftfleet: warning: listening on {e} without --certs: anyone who reaches it can say anything on the run (docs/security.md)"
        );
    }
}

fn tokio_runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")
}

/// `driftfleet run`: every agent in this process, each on its own Zenoh session.
pub fn run(a: RunArgs) -> anyhow::Result<()> {
    let net = a.net.resolve()?;
    let out_dir = net.out(&a.out);
    let pb = progress_bar(&net.cfg);
    let bar = pb.clone();
    let opts = ClockOptions {
        clock: net.clock,
        progress: Some(Arc::new(move |t: f64| {
            bar.set_position(((t / 60.0).round() as u64).min(bar.length().unwrap_or(0)))
        })),
        lost_after: net.lost_after,
        record: a.record.as_ref().map(|path| driftfleet_runtime::record::RecordTo {
            path: path.clone(),
            scenario_toml: net.scenario.to_toml(),
        }),
        ..ClockOptions::default()
    };
    if let Some(path) = &a.record {
        crate::ensure_parent(path)?;
    }
    let topology = match (&a.listen, &a.certs) {
        (None, None) => Topology::Shared,
        (None, Some(_)) => {
            bail!("--certs: `run` listens nowhere without --listen (its sessions share one, in this process)")
        }
        (Some(listen), None) => {
            warn_if_open(std::slice::from_ref(listen), false);
            Topology::Router(listen.clone())
        }
        (Some(listen), Some(certs)) => {
            let rules = out_dir.join("router-rules.json5");
            crate::deploy::write_rules(&net, &rules)?;
            Topology::SecureRouter {
                listen: listen.clone(),
                certs: certs.clone(),
                rules,
            }
        }
    };
    let started = Instant::now();
    let stopwatch: driftfleet_mission::Stopwatch = Box::new(move || started.elapsed().as_secs_f64());
    let out = tokio_runtime()?
        .block_on(driftfleet_runtime::run_in_process(
            net.truth.clone(),
            &net.cfg,
            net.keys.run(),
            &opts,
            &topology,
            stopwatch,
        ))
        .map_err(by_flag)?;
    let wall = started.elapsed().as_secs_f64();
    pb.finish_and_clear();
    let driver = net.driver("one process");
    let line = crate::results::write_results(
        &out_dir,
        &net.truth,
        &net.cfg,
        &net.scenario.field_name(),
        &out.result,
        wall,
        &driver,
    )?;
    write_bus(&out_dir.join("bus.json"), &out.stats, &out.bad, wall, Some(out.steps))?;
    println!("{line}");
    if let (Some(path), Some(n)) = (&a.record, out.recorded) {
        println!("recorded {n} messages in {}", path.display());
    }
    Ok(())
}

#[derive(Args)]
pub struct ReplayArgs {
    /// A recording `driftfleet run --record` wrote under the lockstep clock.
    file: PathBuf,
}

/// `driftfleet replay FILE.mcap`: the recorded envelopes and clock orders handed to fresh
/// agents built from the recording's scenario; every envelope they send and every report
/// they make must be the recorded one. Fails at the first that differs.
pub fn replay(a: ReplayArgs) -> anyhow::Result<()> {
    let (label, r, _, truth, cfg) = open_recording(&a.file)?;
    // The stage wall times are not compared: no stopwatch is needed.
    let agents = driftfleet_mission::build_agents(truth, &cfg, Box::new(|| 0.0))?;
    let checked = driftfleet_runtime::replay::check_answers(&r, agents).with_context(|| label.clone())?;
    println!(
        "replayed run `{}` from {label}: {} agents, {} steps, {} envelopes sent again, every one as recorded",
        r.run, checked.agents, checked.steps, checked.envelopes
    );
    Ok(())
}

/// A recording, and the run its scenario describes: the file's name for messages, what it
/// holds, the scenario, the truth and the mission's settings.
type Opened = (
    String,
    driftfleet_runtime::record::Replay,
    driftfleet_scenario::Scenario,
    Arc<driftfleet_ocean::FlowField>,
    driftfleet_mission::MissionConfig,
);

fn open_recording(file: &Path) -> anyhow::Result<Opened> {
    let label = file.display().to_string();
    let r = driftfleet_runtime::record::read_recording(file)?;
    let scenario = driftfleet_scenario::Scenario::parse(&format!("{label} (its scenario)"), &r.scenario_toml)?;
    let truth = Arc::new(load_scenario_field(&scenario)?);
    let cfg = mission_config(&scenario, &truth)?;
    Ok((label, r, scenario, truth, cfg))
}

#[derive(Args)]
pub struct RerunArgs {
    /// A recording `driftfleet run --record` wrote.
    file: PathBuf,
    /// Output directory for what `mission` writes.
    #[arg(long)]
    out: PathBuf,
}

/// `driftfleet rerun FILE.mcap`: the recorded mission again, in memory, from the file
/// alone: its scenario, and its real drifters' fixes through the gate at the mission
/// times they arrived. A lockstep recording gives the run's results exactly; a realtime
/// one the same real drifters' samples (the rest of a realtime run hangs on its timing).
pub fn rerun(a: RerunArgs) -> anyhow::Result<()> {
    let (label, r, scenario, truth, cfg) = open_recording(&a.file)?;
    let feed = r.feed(&cfg);
    println!(
        "running the mission of `{}` again from {label}: {} messages recorded, {} from real drifters",
        r.run,
        r.messages,
        feed.len()
    );
    crate::mission::run_one(&truth, &cfg, feed, &a.out, &scenario.field_name())?;
    Ok(())
}

/// The bus report: traffic, refused messages by receiver, sender and kind.
fn write_bus(
    path: &Path,
    stats: &BusStats,
    bad: &[BadMessages],
    wall_s: f64,
    steps: Option<u64>,
) -> anyhow::Result<()> {
    use driftfleet_formats::run;
    let refused = bad
        .iter()
        .flat_map(|b| {
            b.counts.iter().map(move |((sender, kind), n)| run::RefusedRow {
                receiver: b.receiver.to_string(),
                sender: sender.to_string(),
                kind: kind.to_string(),
                count: *n,
            })
        })
        .collect();
    let lateness = stats.lateness_s();
    let report = run::BusReport {
        envelopes: stats.envelopes,
        puts: stats.puts,
        bytes: stats.bytes,
        frames_again: stats.frames_again,
        bytes_again: stats.bytes_again,
        probes: stats.probes,
        acks: stats.acks,
        wall_s,
        envelopes_per_s: stats.envelopes as f64 / wall_s.max(1e-9),
        lockstep_steps: steps,
        largest_put_bytes: stats.largest_put_bytes,
        lateness_mean_s: lateness.map(|l| l.0),
        lateness_max_s: lateness.map(|l| l.1),
        refused,
    };
    crate::ensure_parent(path)?;
    Ok(run::write_bus(path, &report)?)
}

#[derive(Args)]
pub struct RouterArgs {
    /// Endpoints to listen on (repeat for more) [default: tcp/127.0.0.1:7447, or the
    /// --config file's].
    #[arg(long)]
    listen: Vec<String>,
    /// Routers to connect to (another machine's router: the ASV's to the shore's).
    #[arg(long)]
    connect: Vec<String>,
    /// A Zenoh configuration file (JSON5, as zenohd reads: deploy/zenoh/shore-router.json5,
    /// asv-router.json5); --listen and --connect replace its endpoints.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Access control and size filters to enforce (`driftfleet deploy acl` writes them
    /// from the scenario's fleet); needs --certs (the rules name certificates).
    #[arg(long, value_name = "FILE")]
    acl: Option<PathBuf>,
    #[command(flatten)]
    tls: TlsArgs,
}

/// `driftfleet router`: a Zenoh router for agents in other processes or machines.
pub fn router(a: RouterArgs) -> anyhow::Result<()> {
    let listen = match (a.listen.is_empty(), &a.config) {
        (false, _) => a.listen.clone(),
        (true, Some(_)) => Vec::new(),
        (true, None) => vec!["tcp/127.0.0.1:7447".to_string()],
    };
    if a.acl.is_some() && a.tls.certs.is_none() {
        bail!("--acl: access control names each member by its certificate; give the fleet's folder with --certs DIR");
    }
    let cfg = NodeConfig {
        listen,
        connect: a.connect.clone(),
        file: a.config.clone(),
        acl: a.acl.clone(),
        ..NodeConfig::router("tcp/127.0.0.1:7447")
    };
    let cfg = a.tls.secure(cfg, driftfleet_runtime::acl::ROUTERS[0])?;
    warn_if_open(&cfg.listen, a.tls.certs.is_some());
    if a.tls.certs.is_some() && a.acl.is_none() {
        eprintln!(
            "driftfleet: warning: mutual TLS without --acl: every holder of a fleet certificate may say anything on the run (driftfleet deploy acl writes the rules)"
        );
    }
    tokio_runtime()?.block_on(async {
        let node = Node::open(&cfg).await?;
        match &a.config {
            Some(f) => println!(
                "router up ({}; listen {:?}, connect {:?})",
                f.display(),
                cfg.listen,
                cfg.connect
            ),
            None => println!("router listening on {}", cfg.listen.join(", ")),
        }
        wait_for_stop().await;
        node.close().await;
        Ok(())
    })
}

#[derive(Args)]
pub struct StatusArgs {
    /// The router to ask through.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    connect: String,
    /// The run's name.
    #[arg(long, default_value = "default")]
    run: String,
    /// How long to listen for tokens (s).
    #[arg(long, default_value_t = 2.0)]
    wait: f64,
    /// Fail (exit 1) unless every one of these is up, e.g. env,planner,asv/0,drifter/0,driver
    /// (the clock's token).
    #[arg(long, value_delimiter = ',')]
    expect: Vec<String>,
    #[command(flatten)]
    tls: TlsArgs,
}

/// `driftfleet status`: the run's liveliness tokens (agents, and real drifters' devices on
/// `…/drifter/{id}/peer`) and the realtime clock's epoch, through a router.
pub fn status(a: StatusArgs) -> anyhow::Result<()> {
    let keys = KeySpace::new(&a.run)?;
    if !(a.wait.is_finite() && a.wait > 0.0 && a.wait <= 600.0) {
        bail!("--wait {}: expected seconds in (0, 600]", a.wait);
    }
    tokio_runtime()?.block_on(async {
        let session = NodeConfig {
            wait_for_router: false,
            ..NodeConfig::client(&a.connect)
        };
        let node = Node::open(&a.tls.secure(session, driftfleet_runtime::acl::CREW)?)
            .await
            .with_context(|| format!("no router answers on {}", a.connect))?;
        let mut tokens = node.presence(&format!("{}/**", keys.prefix())).await?;
        let epoch = node.get(&keys.epoch(), Duration::from_secs_f64(a.wait)).await?;
        let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(a.wait);
        let mut up: std::collections::BTreeSet<String> = std::collections::BTreeSet::new();
        while let Ok(Some(p)) = tokio::time::timeout_at(deadline, tokens.recv()).await {
            let entity = match keys.parse(&p.key) {
                Some(driftfleet_wire::Key::Alive(a)) => Some(a.to_string()),
                Some(driftfleet_wire::Key::Peer(id)) => Some(format!("drifter/{id} (device)")),
                _ => None,
            };
            if let Some(e) = entity {
                if p.alive {
                    up.insert(e);
                } else {
                    up.remove(&e);
                }
            }
        }
        node.close().await;
        println!("run {:?} through {}: {} up", a.run, a.connect, up.len());
        for e in &up {
            println!("  {e}");
        }
        match epoch
            .first()
            .and_then(|r| serde_json::from_slice::<driftfleet_wire::EpochInfo>(&r.payload).ok())
        {
            Some(e) => println!("realtime clock started at {} (×{})", e.epoch, e.speed),
            None => println!("no realtime clock has started (lockstep, or not yet)"),
        }
        let missing: Vec<&String> = a.expect.iter().filter(|e| !up.contains(*e)).collect();
        if !missing.is_empty() {
            bail!(
                "not up: {}",
                missing.iter().map(|s| s.as_str()).collect::<Vec<_>>().join(", ")
            );
        }
        Ok(())
    })
}

async fn wait_for_stop() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

#[derive(Args)]
pub struct AgentArgs {
    /// environment | planner | asv | drifter | clock | replay-drifter
    role: String,
    /// replay-drifter: the recorded track: a CSV (t,lat,lon[,accuracy_m]) or trajectory K of
    /// a CF trajectory netCDF as OpenDrift writes it, FILE.nc#K (needs the netcdf feature).
    track: Option<PathBuf>,
    /// The drifter's id (0 … drifters − 1).
    #[arg(long)]
    id: Option<u32>,
    /// The router to connect to.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    connect: String,
    /// Join as a peer on this machine: hear of the other agents from the router and reach
    /// them directly (one hop a message instead of two; `launch --processes` does).
    #[arg(long)]
    peer: bool,
    #[command(flatten)]
    net: NetArgs,
    /// The clock writes the run's results here (from every agent's report); every process
    /// writes its bus report (bus-ROLE.json).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Keep the agent's journal in this folder (ROLE.journal): a process started again
    /// with the same folder takes the run up where the old one was, invisibly in the
    /// results. Without it, a process started again mid-run starts from nothing. `launch`
    /// passes OUT/state, emptied at the start of each launch.
    #[arg(long)]
    state: Option<PathBuf>,
    /// With --state: a checkpoint of the agent's state every N journal records (ROLE.checkpoint),
    /// after which the journal starts afresh: the journal, and what a process started
    /// again replays, stays within N records. 0: no checkpoints (the whole run's journal).
    #[arg(long, value_name = "N", default_value_t = driftfleet_runtime::CHECKPOINT_EVERY)]
    checkpoint_every: u64,
    #[command(flatten)]
    tls: TlsArgs,
}

/// `driftfleet agent replay-drifter TRACK --id N`: a recorded track published as a real
/// drifter's live fixes into a realtime run, as a GPS peer would, stamped by the run's
/// epoch so that each fix lands at mission time (first fix) + its offset in the track.
fn replay_drifter(a: &AgentArgs) -> anyhow::Result<()> {
    use driftfleet_wire::{ExternalFix, FixTime};
    let (Some(track), Some(id)) = (&a.track, a.id) else {
        bail!("agent replay-drifter: expected TRACK and --id N (the real drifter it plays)");
    };
    let fixes = crate::mission::read_track(track)?;
    let mut scenario = a.net.settings.scenario()?;
    if let Some(r) = &a.net.run {
        scenario.clock.run = r.clone();
    }
    let keys = KeySpace::new(&scenario.clock.run)?;
    let first = fixes.iter().find_map(|f| f.time.unix_s().ok()).unwrap_or(0.0);
    let rt = tokio_runtime()?;
    rt.block_on(async {
        let session = a.tls.secure(NodeConfig::client(&a.connect), &driftfleet_runtime::acl::device_identity(id))?;
        let node = Node::open(&session).await?;
        node.announce(&keys.peer(id)).await?;
        let epoch = driftfleet_runtime::fetch_epoch(&node, &keys, Duration::from_secs(60)).await?;
        if let Some(x) = a.net.speed
            && x != epoch.speed
        {
            bail!(
                "--speed {x}: the run goes at {}×; a track replayed at another speed would move {} times as fast as it was recorded",
                epoch.speed,
                epoch.speed / x
            );
        }
        // Start on a whole mission second a little ahead, so the first fix is not late.
        let m0 = epoch.elapsed_s(driftfleet_runtime::unix_now_s()).ceil() + epoch.speed.max(1.0);
        println!("drifter/{id}: replaying {} fixes from {} at {}×, first at t = {m0} s", fixes.len(), track.display(), epoch.speed);
        for f in &fixes {
            let fix = match f.time.unix_s() {
                Ok(t) => {
                    let stamp = epoch.unix_s(m0 + (t - first));
                    let wait = stamp - driftfleet_runtime::unix_now_s();
                    if wait > 0.0 {
                        tokio::time::sleep(Duration::from_secs_f64(wait)).await;
                    }
                    ExternalFix {
                        time: FixTime::UnixS(stamp),
                        ..f.clone()
                    }
                }
                // A time that does not parse goes out as recorded, for the run to refuse.
                Err(_) => f.clone(),
            };
            let json = serde_json::to_vec(&fix)?;
            node.put(&keys.fix(id), json, driftfleet_bus::Format::Json).await?;
        }
        println!("drifter/{id}: {} fixes sent", fixes.len());
        // Give the last put time to leave before the session closes.
        tokio::time::sleep(Duration::from_millis(200)).await;
        node.close().await;
        Ok(())
    })
}

/// `driftfleet agent`: one agent, or the clock, in this process.
pub fn agent(a: AgentArgs) -> anyhow::Result<()> {
    if a.role == "replay-drifter" {
        return replay_drifter(&a);
    }
    if a.track.is_some() {
        bail!("agent {}: a TRACK is for replay-drifter only", a.role);
    }
    let net = a.net.resolve()?;
    let (truth, cfg, clock, keys) = (net.truth.clone(), net.cfg.clone(), net.clock, net.keys.clone());
    let id = match (a.role.as_str(), a.id) {
        ("environment" | "env", None) => Some(AgentId::Env),
        // `planner` is the fleet's (or ASV 0's on board); --id K is ASV K's own.
        ("planner", id) => Some(AgentId::Planner(id.unwrap_or(0))),
        // `asv` alone is ASV 0.
        ("asv", id) => Some(AgentId::Asv(id.unwrap_or(0))),
        ("drifter", Some(n)) => Some(AgentId::Drifter(n)),
        ("drifter", None) => bail!("agent drifter: expected --id N"),
        ("clock", None) => None,
        (role @ ("environment" | "env" | "clock"), Some(_)) => {
            bail!("agent {role}: --id is for drifters, ASVs and planners on board only")
        }
        (other, _) => bail!("agent {other:?}: expected environment, planner, asv, drifter or clock"),
    };
    let digest = digest(&cfg, &truth);
    let started = Instant::now();
    let rt = tokio_runtime()?;
    let name = id.map_or("clock".to_string(), |i| i.key());
    let session = if a.peer {
        NodeConfig::mesh_peer(&a.connect)
    } else {
        NodeConfig::client(&a.connect)
    };
    if a.peer && a.tls.certs.is_some() {
        bail!(
            "--peer with --certs: the router enforces who may say what, so with certificates every agent is its client (drop --peer)"
        );
    }
    let session = a.tls.secure(session, &driftfleet_runtime::acl::agent_identity(id))?;
    let max_frame_bytes = driftfleet_runtime::limits::frame_cap(&cfg, &truth);
    // Zenoh drops a larger message at reassembly, before any of it reaches the agent.
    let session = NodeConfig {
        max_message_bytes: Some(max_frame_bytes),
        ..session
    };
    rt.block_on(async {
        let node = Node::open(&session).await?;
        match id {
            None => {
                let ids = in_memory::agent_ids(&truth, &cfg).map_err(by_flag)?;
                let pb = progress_bar(&cfg);
                let bar = pb.clone();
                let opts = ClockOptions {
                    clock,
                    lost_after: net.lost_after,
                    max_frame_bytes,
                    progress: Some(Arc::new(move |t: f64| {
                        bar.set_position(((t / 60.0).round() as u64).min(bar.length().unwrap_or(0)))
                    })),
                    ..ClockOptions::default()
                };
                let out = run_clock(&node, &keys, &ids, digest, &opts).await;
                pb.finish_and_clear();
                let out = out?;
                if let Some(dir) = &a.out {
                    write_bus(
                        &dir.join("bus-clock.json"),
                        &out.stats,
                        &[out.bad],
                        started.elapsed().as_secs_f64(),
                        Some(out.steps),
                    )?;
                }
                println!(
                    "clock: {} steps; lost {:?}",
                    out.steps,
                    out.lost.iter().map(|x| x.key()).collect::<Vec<_>>()
                );
                // The driver writes the results, from the reports the agents sent it.
                let result = driftfleet_mission::assemble(&truth, &cfg, out.to_driver).map_err(by_flag)?;
                let line = crate::results::write_results(
                    &net.out(&a.out),
                    &truth,
                    &cfg,
                    &net.scenario.field_name(),
                    &result,
                    started.elapsed().as_secs_f64(),
                    &net.driver("one process per agent"),
                )?;
                println!("{line}");
            }
            Some(id) => {
                let agent = in_memory::build_agent(truth.clone(), &cfg, id, {
                    let t0 = Instant::now();
                    Box::new(move || t0.elapsed().as_secs_f64())
                })
                .map_err(by_flag)?;
                let who = id.key();
                let mut seen_water = false;
                // A line when a drifter goes into the water, for whoever watches the process.
                let mut observe = |e: &driftfleet_mission::msg::Envelope| {
                    if let Body::Position { .. } | Body::Fix(_) = e.body
                        && !seen_water
                    {
                        seen_water = true;
                        println!("{who}: in the water at t = {:.1} s", e.deliver_s);
                    }
                };
                let opts = driftfleet_runtime::AgentOptions {
                    real: driftfleet_runtime::real_drifter_frame(&cfg, id),
                    state_dir: a.state.clone(),
                    lost_after: net.lost_after,
                    checkpoint_every: a.checkpoint_every,
                    max_frame_bytes,
                };
                let out = run_agent_observed(&node, &keys, agent, digest, &opts, &mut observe).await?;
                if let Some(dir) = &a.out {
                    let file = format!("bus-{}.json", name.replace('/', "-"));
                    write_bus(
                        &dir.join(file),
                        &out.stats,
                        std::slice::from_ref(&out.bad),
                        started.elapsed().as_secs_f64(),
                        None,
                    )?;
                }
            }
        }
        node.close().await;
        Ok::<(), anyhow::Error>(())
    })?;
    Ok(())
}

#[derive(Args)]
pub struct LaunchArgs {
    /// One process per agent (the only way `launch` runs; named so that scripts say it).
    #[arg(long)]
    processes: bool,
    #[command(flatten)]
    net: NetArgs,
    /// Where the clock writes the results and every process its bus report
    /// [outputs.dir].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Start the planner's process again when it dies (up to RESTARTS times), as a
    /// supervisor (systemd's Restart=on-failure) would: every agent keeps a journal of what
    /// it took (OUT/state), and the new process reads it back and takes the run up where
    /// the old one was: under lockstep the results are those of the run without the fault,
    /// bit for bit. Without it a dead planner stops the run.
    #[arg(long)]
    restart_planner: bool,
    /// Start the router again when it dies (up to RESTARTS times), on the same port: the
    /// agents' sessions reconnect, and each link sends again what its peer says it lacks.
    /// Without it a dead router stops the run.
    #[arg(long)]
    restart_router: bool,
    /// Start the ASV's process again when it dies (up to RESTARTS times): it reads back its
    /// journal and takes the run up where the old one was.
    #[arg(long)]
    restart_asv: bool,
    /// Start a drifter's process again when it dies (up to RESTARTS times each).
    #[arg(long)]
    restart_drifters: bool,
    /// Every agent checkpoints its state every N journal records (passed to each
    /// `agent --checkpoint-every`); 0: never.
    #[arg(long, value_name = "N", default_value_t = driftfleet_runtime::CHECKPOINT_EVERY)]
    checkpoint_every: u64,
    /// Mutual TLS and access control: every process presents its certificate from this
    /// folder (deploy/certs/make-certs.sh; `driftfleet deploy identities` lists the names),
    /// the router enforces the rules `driftfleet deploy acl` makes for the scenario
    /// (written to OUT/router-rules.json5), and every agent is the router's client.
    #[arg(long, value_name = "DIR")]
    certs: Option<PathBuf>,
    /// Every agent the router's client (as under --certs, and beyond 32 processes) rather
    /// than a mesh of peers: two hops a message instead of one (the drivers bench compares).
    #[arg(long)]
    clients: bool,
}

/// A child process, killed when dropped.
struct Child {
    role: String,
    args: Vec<String>,
    child: std::process::Child,
}

/// The most processes (the agents and the clock) `launch` joins as a full mesh of peers;
/// beyond, every agent is the router's client. A mesh carries each message one hop, but in
/// a large one some pairs never connect directly, and two peers that only share a router
/// exchange nothing (Zenoh 1.10.2): 105 processes (100 drifters) waited at step 0 for two
/// drifters, where 55 ran to the end; as clients of the router the 105 ran to the end.
const MESH_MAX: usize = 32;

/// How many times `launch --restart-…` starts each dead process again.
const RESTARTS: usize = 10;

impl Drop for Child {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// `driftfleet launch --processes`: a router and one process per agent and the clock, on
/// a free loopback port; waits for the run, and stops them all on exit, Ctrl-C, or the
/// failure of a process the run cannot do without (router, clock, environment, planner).
/// An ASV or drifter process that dies is reported; the run goes on without it.
pub fn launch(a: LaunchArgs, raw_args: &[String]) -> anyhow::Result<()> {
    if !a.processes {
        bail!("launch: expected --processes (one process per agent); `driftfleet run` runs them all in one process");
    }
    let net = a.net.resolve()?;
    let out_dir = net.out(&a.out);
    let (truth, cfg) = (net.truth.clone(), net.cfg.clone());
    let exe = std::env::current_exe().context("finding the driftfleet executable")?;
    let port = driftfleet_runtime::free_port().context("finding a free port")?;
    let endpoint = match a.certs {
        Some(_) => format!("tls/127.0.0.1:{port}"),
        None => format!("tcp/127.0.0.1:{port}"),
    };
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let mut router_args = vec!["router".to_string(), "--listen".into(), endpoint.clone()];
    if let Some(dir) = &a.certs {
        let rules = out_dir.join("router-rules.json5");
        crate::deploy::write_rules(&net, &rules)?;
        let dir = dir.display().to_string();
        router_args.extend(["--certs".into(), dir, "--acl".into(), rules.display().to_string()]);
    }
    // The settings pass through as given: every agent parses the same flags.
    let passthrough = passthrough_args(raw_args);
    let spawn = |role: &str, args: &[String]| -> anyhow::Result<Child> {
        let child = std::process::Command::new(&exe)
            .args(args)
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("starting {role}"))?;
        Ok(Child {
            role: role.to_string(),
            args: args.to_vec(),
            child,
        })
    };
    let mut router = spawn("router", &router_args)?;
    wait_for_port(port, Duration::from_secs(20))
        .with_context(|| format!("the router on {endpoint} did not come up"))?;
    let out = out_dir.display().to_string();
    // Each launch is a new run: journals of an earlier one would be refused.
    let state = out_dir.join("state");
    if state.exists() {
        std::fs::remove_dir_all(&state).with_context(|| format!("emptying {}", state.display()))?;
    }
    let state = state.display().to_string();
    let mut roles: Vec<(String, Vec<String>)> = vec![("clock".into(), vec!["clock".into()])];
    let ids = in_memory::agent_ids(&truth, &cfg).map_err(by_flag)?;
    for id in &ids {
        roles.push(match id {
            AgentId::Env => ("env".into(), vec!["environment".into()]),
            AgentId::Drifter(n) => (id.key(), vec!["drifter".into(), "--id".into(), n.to_string()]),
            AgentId::Asv(n) => (id.key(), vec!["asv".into(), "--id".into(), n.to_string()]),
            AgentId::Planner(0) => (id.key(), vec!["planner".into()]),
            AgentId::Planner(n) => (id.key(), vec!["planner".into(), "--id".into(), n.to_string()]),
            other => (other.key(), vec![other.key()]),
        });
    }
    // Under access control every message goes through the router, which enforces it.
    let mesh = roles.len() <= MESH_MAX && a.certs.is_none() && !a.clients;
    let mut children = Vec::new();
    for (role, head) in &roles {
        let mut args = vec!["agent".to_string()];
        args.extend(head.iter().cloned());
        args.extend(["--connect".into(), endpoint.clone(), "--out".into(), out.clone()]);
        if mesh {
            args.push("--peer".into());
        }
        if let Some(dir) = &a.certs {
            args.extend(["--certs".into(), dir.display().to_string()]);
        }
        if role != "clock" {
            args.extend([
                "--state".into(),
                state.clone(),
                "--checkpoint-every".into(),
                a.checkpoint_every.to_string(),
            ]);
        }
        args.extend(passthrough.iter().cloned());
        children.push(spawn(role, &args)?);
    }
    let write_pids = |router: &Child, children: &[Child]| -> anyhow::Result<()> {
        let pids: serde_json::Map<String, serde_json::Value> =
            std::iter::once(("router".to_string(), router.child.id().into()))
                .chain(children.iter().map(|c| (c.role.clone(), c.child.id().into())))
                .collect();
        let path = out_dir.join("processes.json");
        std::fs::write(&path, serde_json::to_string_pretty(&pids)? + "\n")
            .with_context(|| format!("writing {}", path.display()))
    };
    write_pids(&router, &children)?;
    println!(
        "launched {} processes on {endpoint} ({}); pids in {}/processes.json",
        children.len() + 1,
        match (mesh, &a.certs) {
            (true, _) => "peers, each meeting the others through the router",
            (false, Some(_)) =>
                "mutual TLS, every agent the client of a router that enforces the fleet's access control",
            (false, None) if a.clients => "every agent the router's client (--clients)",
            (false, None) => "every agent the router's client: a mesh of this many peers does not connect whole",
        },
        out
    );
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    {
        let stop = stop.clone();
        let _ = ctrlc_flag(stop);
    }
    let essential = |role: &str| matches!(role, "clock" | "env") || role.starts_with("planner");
    let mut failure: Option<String> = None;
    let mut lost = Vec::new();
    let mut restarts: std::collections::BTreeMap<String, usize> = Default::default();
    let mut router_restarts = 0;
    let restartable = |role: &str| match role {
        // Every planner, on board too: it takes the run up from its journal, sharing
        // included (what it made, acknowledged and was sent).
        r if r == "planner" || r.starts_with("planner/") => a.restart_planner,
        r if r.starts_with("asv/") => a.restart_asv,
        r if r.starts_with("drifter/") => a.restart_drifters,
        _ => false,
    };
    loop {
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            failure = Some("stopped by Ctrl-C".into());
            break;
        }
        if let Ok(Some(status)) = router.child.try_wait() {
            if a.restart_router && router_restarts < RESTARTS {
                router_restarts += 1;
                eprintln!(
                    "driftfleet launch: the router exited ({status}); starting it again ({router_restarts} of {RESTARTS})"
                );
                router = spawn("router", &router.args)?;
                write_pids(&router, &children)?;
            } else {
                failure = Some(format!("the router exited ({status})"));
                break;
            }
        }
        let mut running = 0;
        let mut respawned = false;
        for c in &mut children {
            match c.child.try_wait() {
                Ok(None) => running += 1,
                Ok(Some(status)) if !status.success() => {
                    let done = restarts.get(&c.role).copied().unwrap_or(0);
                    if restartable(&c.role) && done < RESTARTS {
                        restarts.insert(c.role.clone(), done + 1);
                        eprintln!(
                            "driftfleet launch: {} exited ({status}); starting it again ({} of {RESTARTS})",
                            c.role,
                            done + 1
                        );
                        *c = spawn(&c.role.clone(), &c.args)?;
                        respawned = true;
                        running += 1;
                    } else if essential(&c.role) {
                        failure.get_or_insert(format!("{} failed ({status})", c.role));
                    } else if !lost.contains(&c.role) {
                        eprintln!(
                            "driftfleet launch: {} exited ({status}); the run goes on without it",
                            c.role
                        );
                        lost.push(c.role.clone());
                    }
                }
                _ => {}
            }
        }
        if respawned {
            write_pids(&router, &children)?;
        }
        if failure.is_some() || running == 0 {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    drop(children);
    drop(router);
    if let Some(f) = failure {
        bail!("launch: {f}; stopped every process");
    }
    Ok(())
}

/// The launch's own arguments minus `--processes` and `--out DIR`, for its children.
fn passthrough_args(raw: &[String]) -> Vec<String> {
    let mut out = Vec::new();
    let mut it = raw.iter().skip_while(|a| a.as_str() != "launch").skip(1);
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--processes" | "--restart-planner" | "--restart-router" | "--restart-asv" | "--restart-drifters"
            | "--clients" => {}
            "--out" | "--checkpoint-every" | "--certs" => {
                it.next();
            }
            s if s.starts_with("--out=") || s.starts_with("--checkpoint-every=") || s.starts_with("--certs=") => {}
            _ => out.push(arg.clone()),
        }
    }
    out
}

fn wait_for_port(port: u16, timeout: Duration) -> anyhow::Result<()> {
    let start = Instant::now();
    while start.elapsed() < timeout {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    bail!("nothing listens on 127.0.0.1:{port} after {} s", timeout.as_secs())
}

/// Sets `flag` on Ctrl-C (SIGINT) or SIGTERM, from a small thread running a signal wait.
fn ctrlc_flag(flag: Arc<std::sync::atomic::AtomicBool>) -> anyhow::Result<()> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    std::thread::spawn(move || {
        rt.block_on(wait_for_stop());
        flag.store(true, std::sync::atomic::Ordering::Relaxed);
    });
    Ok(())
}
