//! The settings every command that runs a mission shares (`mission`, `run`, `agent`,
//! `launch`): a scenario file (`--scenario`, else the paper's default) and the flags that
//! override its keys one by one. `driftfleet_scenario::Scenario::mission_config` is the one
//! place they become a [`MissionConfig`], so every process of a run builds the same one.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use driftfleet_mission::MissionConfig;
use driftfleet_ocean::FlowField;
use driftfleet_scenario::Scenario;

/// Flags left out keep the scenario's value (`driftfleet scenario show` prints them all).
#[derive(Args, Clone, Default)]
pub struct SettingsArgs {
    /// A scenario file (TOML; `driftfleet scenario show` prints every key and its default).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// The ground-truth field: a spec (see `field list`) or a field CSV [scenario: field].
    #[arg(long)]
    pub field: Option<String>,
    /// variance-drop (lower R over the kernel's disc by the GP's variance drop from each
    /// planned sample) or paper (negate R at each cell entered) [strategy.planner].
    #[arg(long)]
    planner: Option<String>,
    /// Value-iteration discount per straight move (γ; default 0.99 for variance-drop, the
    /// paper's 0.95 for paper) [strategy.gamma].
    #[arg(long)]
    gamma: Option<f64>,
    /// ASV cells between assimilation updates (F_n) [strategy.f_n; 15].
    #[arg(long = "fn")]
    f_n: Option<usize>,
    /// Decision-path length in steps (B_n) [strategy.b_n; 90].
    #[arg(long = "bn")]
    b_n: Option<usize>,
    /// Drifters each ASV carries (N_d) [fleet.drifters; 5].
    #[arg(long)]
    drifters: Option<usize>,
    /// ASVs in the fleet, their starts spread along row 0, one per strip of columns
    /// [fleet.asvs; 1].
    #[arg(long)]
    asvs: Option<usize>,
    /// ASV mission time, e.g. 2h, 30min [fleet.asv_time; 2h].
    #[arg(long)]
    asv_time: Option<String>,
    /// Drifter life, e.g. 4h [fleet.drifter_life; 4h].
    #[arg(long)]
    drifter_life: Option<String>,
    /// Horizontal diffusivity of the true drifters (m²/s) [fleet.diffusivity_m2ps; 0.01].
    #[arg(long)]
    diffusivity: Option<f64>,
    /// Noise of the true ASV current sensor (m/s, sd per component) [fleet.asv_noise_mps; 0].
    #[arg(long)]
    asv_noise: Option<f64>,
    /// Noise of the true drifters' GPS fixes (m, sd per axis) [fleet.gps_noise_m; 0].
    #[arg(long)]
    gps_noise: Option<f64>,
    /// The diffusivity the planner assumes (m²/s; default: the true one)
    /// [estimate.assumed_diffusivity_m2ps].
    #[arg(long)]
    assumed_diffusivity: Option<f64>,
    /// The GPS noise the planner assumes (m; default: the true one) [estimate.assumed_gps_noise_m].
    #[arg(long)]
    assumed_gps_noise: Option<f64>,
    /// The ASV sensor noise the planner assumes (m/s; default: the true one)
    /// [estimate.assumed_asv_noise_mps].
    #[arg(long)]
    assumed_asv_noise: Option<f64>,
    /// σ_floor, added to every sample's noise (m/s) [estimate.noise_floor_mps; 0.01].
    #[arg(long)]
    noise_floor: Option<f64>,
    /// Drifter flow samples from fixes at least this far apart, e.g. 5s, 30s, or auto: from
    /// the fixes' accuracy and the diffusivity (docs/assimilation.md) [estimate.sample_window; auto].
    #[arg(long)]
    sample_window: Option<String>,
    /// GP kernel variance σ² ((m/s)²) [estimate.kernel_variance; 0.025].
    #[arg(long)]
    kernel_variance: Option<f64>,
    /// GP kernel length scale l in cells [estimate.length_scale_cells; 4].
    #[arg(long)]
    length_scale_cells: Option<f64>,
    /// GP prior mean: sample-mean or zero [estimate.prior_mean; sample-mean].
    #[arg(long)]
    prior_mean: Option<String>,
    /// GP kernel: se, matern32 or matern52 [estimate.kernel; se].
    #[arg(long)]
    kernel: Option<String>,
    /// Spectral GP: the highest frequency kept, times l (the accuracy against exact for
    /// each is in docs/assimilation.md) [estimate.omega_l; 5].
    #[arg(long)]
    omega_l: Option<f64>,
    /// Gone with the tiled mode (an error says what replaced it).
    #[arg(long, hide = true)]
    tile_l: Option<f64>,
    /// Gone with the tiled mode (an error says what replaced it).
    #[arg(long, hide = true)]
    halo_l: Option<f64>,
    /// Exact GP (one factor over every sample) instead of the spectral default [estimate.mode].
    #[arg(long)]
    exact: bool,
    /// The scenario's seed: every random choice derives from it [seed; 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Radio links: ideal, lossy (0.5 s latency, 1.5 s jitter, 20 % bursty loss, 400 m
    /// range), or key=value pairs such as
    /// latency=0.5,jitter=1,loss=0.1,burst=0.05/0.2/0/1,range=400/150 [comms.links; ideal].
    #[arg(long)]
    links: Option<String>,
    /// Links between two vehicles (ASV ↔ a planner on another ASV, planner ↔ planner),
    /// with the syntax of --links [comms.vehicle_links; as --links].
    #[arg(long)]
    vehicle_links: Option<String>,
    /// Where a fleet plans: fleet (one planner) or on-board (one per ASV, sharing
    /// samples) [comms.planning; fleet].
    #[arg(long)]
    planning: Option<String>,
    /// Run the planner at a shore station at X,Y (m) instead of on the ASV [comms.shore].
    #[arg(long, value_name = "X,Y")]
    shore: Option<String>,
    /// Drifters send each sample once and do not re-send what was lost
    /// [comms.store_and_forward = false].
    #[arg(long)]
    no_store_and_forward: bool,
    /// lawnmower | adaptive | adaptive-drifters | random-drifters | drifters-at-start
    /// (`mission` also takes all) [strategy.name; adaptive-drifters].
    #[arg(long)]
    pub strategy: Option<String>,
}

fn set<T: Clone>(slot: &mut T, flag: &Option<T>) {
    if let Some(v) = flag {
        *slot = v.clone();
    }
}

impl SettingsArgs {
    /// Only a scenario file, no flags.
    pub fn file(path: PathBuf) -> Self {
        Self {
            scenario: Some(path),
            ..Self::default()
        }
    }

    /// The scenario: the file (or the default), every given flag applied, checked.
    pub fn scenario(&self) -> anyhow::Result<Scenario> {
        let mut s = match &self.scenario {
            Some(path) => {
                let text =
                    std::fs::read_to_string(path).with_context(|| format!("reading scenario {}", path.display()))?;
                Scenario::parse(&path.display().to_string(), &text)?
            }
            None => Scenario::default(),
        };
        set(&mut s.field, &self.field);
        set(&mut s.strategy.planner, &self.planner);
        if self.gamma.is_some() {
            s.strategy.gamma = self.gamma;
        }
        set(&mut s.strategy.f_n, &self.f_n);
        set(&mut s.strategy.b_n, &self.b_n);
        if let Some(name) = self.strategy.as_ref().filter(|n| *n != "all") {
            s.strategy.name = name.clone();
        }
        set(&mut s.fleet.drifters, &self.drifters);
        set(&mut s.fleet.asvs, &self.asvs);
        set(&mut s.fleet.asv_time, &self.asv_time);
        set(&mut s.fleet.drifter_life, &self.drifter_life);
        set(&mut s.fleet.diffusivity_m2ps, &self.diffusivity);
        set(&mut s.fleet.asv_noise_mps, &self.asv_noise);
        set(&mut s.fleet.gps_noise_m, &self.gps_noise);
        for (slot, flag) in [
            (&mut s.estimate.assumed_diffusivity_m2ps, self.assumed_diffusivity),
            (&mut s.estimate.assumed_gps_noise_m, self.assumed_gps_noise),
            (&mut s.estimate.assumed_asv_noise_mps, self.assumed_asv_noise),
        ] {
            if flag.is_some() {
                *slot = flag;
            }
        }
        set(&mut s.estimate.noise_floor_mps, &self.noise_floor);
        set(&mut s.estimate.sample_window, &self.sample_window);
        set(&mut s.estimate.kernel_variance, &self.kernel_variance);
        set(&mut s.estimate.length_scale_cells, &self.length_scale_cells);
        set(&mut s.estimate.prior_mean, &self.prior_mean);
        set(&mut s.estimate.kernel, &self.kernel);
        set(&mut s.estimate.omega_l, &self.omega_l);
        if self.tile_l.is_some() {
            s.estimate.tile_l = self.tile_l;
        }
        if self.halo_l.is_some() {
            s.estimate.halo_l = self.halo_l;
        }
        if self.exact {
            s.estimate.mode = "exact".into();
        }
        set(&mut s.seed, &self.seed);
        set(&mut s.comms.links, &self.links);
        if self.vehicle_links.is_some() {
            s.comms.vehicle_links = self.vehicle_links.clone();
        }
        set(&mut s.comms.planning, &self.planning);
        if let Some(shore) = &self.shore {
            let xy: Vec<f64> = shore.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            let [x_m, y_m] = xy[..] else {
                anyhow::bail!("--shore {shore:?}: expected X,Y in metres, e.g. 400,-50");
            };
            s.comms.shore = Some([x_m, y_m]);
        }
        if self.no_store_and_forward {
            s.comms.store_and_forward = false;
        }
        s.check().map_err(by_flag_if_set)?;
        Ok(s)
    }
}

/// The flag that sets a scenario key.
fn flag_of(key: &str) -> Option<&'static str> {
    Some(match key {
        "field" => "--field",
        "seed" => "--seed",
        "strategy.name" => "--strategy",
        "strategy.planner" => "--planner",
        "fleet.asv_time" => "--asv-time",
        "fleet.drifter_life" => "--drifter-life",
        "estimate.sample_window" => "--sample-window",
        "estimate.prior_mean" => "--prior-mean",
        "estimate.kernel" => "--kernel",
        "estimate.mode" => "--exact",
        "estimate.omega_l" => "--omega-l",
        "estimate.tile_l" => "--tile-l",
        "estimate.halo_l" => "--halo-l",
        "comms.links" => "--links",
        "comms.vehicle_links" => "--vehicle-links",
        "comms.planning" => "--planning",
        "clock.mode" => "--clock",
        "clock.speed" => "--speed",
        _ => return None,
    })
}

/// A scenario error about a value no file set (so a flag did, or a default), told by its
/// flag as the user typed it.
pub fn by_flag_if_set(e: driftfleet_scenario::ScenarioError) -> anyhow::Error {
    use driftfleet_scenario::ScenarioError::{Invalid, Value};
    match &e {
        Value {
            origin,
            key,
            value,
            expected,
        } if origin.is_empty() && flag_of(key).is_some() => {
            anyhow::anyhow!("{} {value}: expected {expected}", flag_of(key).unwrap_or_default())
        }
        Invalid {
            origin,
            key,
            value,
            why,
        } if origin.is_empty() && flag_of(key).is_some() => {
            anyhow::anyhow!("{} {value}: {why}", flag_of(key).unwrap_or_default())
        }
        _ => e.into(),
    }
}

/// The mission `scenario` describes on `truth`, bounded against its grid.
pub fn mission_config(scenario: &Scenario, truth: &FlowField) -> anyhow::Result<MissionConfig> {
    driftfleet_session::mission_config(scenario, truth).map_err(|e| match e {
        driftfleet_session::SessionError::Scenario(e) => e.into(),
        e => crate::flags::by_key_or_flag(e, scenario),
    })
}
