//! The settings every command that runs a mission shares (`mission`, `run`, `agent`,
//! `launch`): the flags, and the one place they become a [`MissionConfig`], so that every
//! process of a run builds the same one from the same flags.

use anyhow::Context;
use clap::Args;
use driftfleet_estimate::{Mode, NoiseModel, PriorMean, SquaredExponential};
use driftfleet_mission::{LinkConfig, MissionConfig, Planner, PlannerSite, Strategy};
use driftfleet_ocean::FlowField;

pub const STRATEGIES: [&str; 5] = [
    "lawnmower",
    "adaptive",
    "adaptive-drifters",
    "random-drifters",
    "drifters-at-start",
];

#[derive(Args)]
pub struct SettingsArgs {
    /// The ground-truth field: a spec (see `field list`) or a field CSV.
    #[arg(long, default_value = "norkyst:0")]
    pub field: String,
    /// How paths look ahead between assimilations: variance-drop (lower R over the kernel's
    /// disc by the GP's variance drop from each planned sample) or paper (negate R at each
    /// cell entered).
    #[arg(long, default_value = "variance-drop")]
    planner: String,
    /// Value-iteration discount per straight move (γ; default: 0.99 for the variance-drop
    /// planner, the paper's 0.95 for the paper's).
    #[arg(long)]
    gamma: Option<f64>,
    /// ASV cells between assimilation updates (F_n).
    #[arg(long = "fn", default_value_t = 15)]
    pub f_n: usize,
    /// Decision-path length in steps (B_n).
    #[arg(long = "bn", default_value_t = 90)]
    pub b_n: usize,
    /// Drifters carried (N_d).
    #[arg(long, default_value_t = 5)]
    drifters: usize,
    /// ASV mission time, e.g. 2h, 30min.
    #[arg(long, default_value = "2h")]
    asv_time: String,
    /// Drifter life, e.g. 4h.
    #[arg(long, default_value = "4h")]
    drifter_life: String,
    /// Horizontal diffusivity of the true drifters (m²/s).
    #[arg(long, default_value_t = 0.01)]
    diffusivity: f64,
    /// Noise of the true ASV current sensor (m/s, sd per component).
    #[arg(long, default_value_t = 0.0)]
    asv_noise: f64,
    /// Noise of the true drifters' GPS fixes (m, sd per axis).
    #[arg(long, default_value_t = 0.0)]
    gps_noise: f64,
    /// The diffusivity the planner assumes for drifter samples' noise (m²/s; default: the
    /// true --diffusivity).
    #[arg(long)]
    assumed_diffusivity: Option<f64>,
    /// The GPS noise the planner assumes (m; default: the true --gps-noise).
    #[arg(long)]
    assumed_gps_noise: Option<f64>,
    /// The ASV sensor noise the planner assumes (m/s; default: the true --asv-noise).
    #[arg(long)]
    assumed_asv_noise: Option<f64>,
    /// σ_floor, added to every sample's noise (m/s).
    #[arg(long, default_value_t = 0.01)]
    noise_floor: f64,
    /// Drifter flow samples from fixes at least this far apart, e.g. 5s, 30s (default:
    /// one fix period, 5 s).
    #[arg(long, default_value = "5s")]
    sample_window: String,
    /// GP kernel variance σ² ((m/s)²).
    #[arg(long, default_value_t = driftfleet_estimate::SquaredExponential::DEFAULT_VARIANCE)]
    kernel_variance: f64,
    /// GP kernel length scale l in cells.
    #[arg(long, default_value_t = 4.0)]
    length_scale_cells: f64,
    /// GP prior mean: sample-mean (default) or zero.
    #[arg(long, default_value = "sample-mean")]
    prior_mean: String,
    /// Tiled GP: tile side in kernel length scales (default 5).
    #[arg(long, default_value_t = 5.0)]
    tile_l: f64,
    /// Tiled GP: halo around each tile in kernel length scales (default 6; the error of
    /// smaller halos is in docs/assimilation.md).
    #[arg(long, default_value_t = 6.0)]
    halo_l: f64,
    /// Exact GP (one factor over every sample) instead of the tiled default.
    #[arg(long)]
    exact: bool,
    /// The scenario's seed: every random choice derives from it.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Radio links: ideal, lossy (0.5 s latency, 1.5 s jitter, 20 % bursty loss, 400 m
    /// range), or key=value pairs such as latency=0.5,jitter=1,loss=0.1,burst=0.05/0.2/0/1,range=400/150.
    #[arg(long, default_value = "ideal")]
    pub links: String,
    /// Run the planner at a shore station at X,Y (m) instead of on the ASV.
    #[arg(long, value_name = "X,Y")]
    pub shore: Option<String>,
    /// Drifters send each sample once and do not re-send what was lost.
    #[arg(long)]
    pub no_store_and_forward: bool,
}

pub fn duration(name: &str, text: &str) -> anyhow::Result<f64> {
    Ok(humantime::parse_duration(text)
        .with_context(|| format!("--{name} {text:?}: expected a duration such as 2h or 30min"))?
        .as_secs_f64())
}

pub fn strategy(name: &str) -> anyhow::Result<Strategy> {
    Strategy::parse(name).with_context(|| format!("--strategy {name:?}: expected one of {}", STRATEGIES.join(", ")))
}

impl SettingsArgs {
    /// The mission these flags describe on `truth`.
    pub fn config(&self, truth: &FlowField, strategy: Strategy) -> anyhow::Result<MissionConfig> {
        let mut cfg = MissionConfig::paper(strategy, truth.grid().cell_size_m);
        cfg.planner = Planner::parse(&self.planner)
            .with_context(|| format!("--planner {:?}: expected variance-drop or paper", self.planner))?;
        cfg.vi.gamma = self.gamma.unwrap_or(cfg.planner.default_gamma());
        cfg.f_n = self.f_n;
        cfg.b_n = self.b_n;
        cfg.drifters = self.drifters;
        cfg.asv_time_s = duration("asv-time", &self.asv_time)?;
        cfg.drifter_life_s = duration("drifter-life", &self.drifter_life)?;
        cfg.proposals.horizon_s = cfg.drifter_life_s;
        cfg.physics.diffusivity_m2ps = self.diffusivity;
        cfg.asv_noise_mps = self.asv_noise;
        cfg.gps_noise_m = self.gps_noise;
        cfg.noise = NoiseModel {
            floor_mps: self.noise_floor,
            asv_sd_mps: self.assumed_asv_noise.unwrap_or(self.asv_noise),
            diffusivity_m2ps: self.assumed_diffusivity.unwrap_or(self.diffusivity),
            gps_sd_m: self.assumed_gps_noise.unwrap_or(self.gps_noise),
        };
        cfg.sample_window_s = duration("sample-window", &self.sample_window)?;
        cfg.seed = self.seed;
        cfg.gp.kernel = SquaredExponential {
            variance: self.kernel_variance,
            length_scale_m: self.length_scale_cells * truth.grid().cell_size_m,
        };
        cfg.gp.mode = if self.exact {
            Mode::Exact
        } else {
            Mode::Tiled {
                tile_l: self.tile_l,
                halo_l: self.halo_l,
            }
        };
        cfg.gp.prior_mean = PriorMean::parse(&self.prior_mean)
            .with_context(|| format!("--prior-mean {:?}: expected sample-mean or zero", self.prior_mean))?;
        cfg.comms.link =
            LinkConfig::parse(&self.links).map_err(|e| anyhow::anyhow!("--links {:?}: {e}", self.links))?;
        if let Some(shore) = &self.shore {
            let xy: Vec<f64> = shore.split(',').filter_map(|x| x.trim().parse().ok()).collect();
            let [x_m, y_m] = xy[..] else {
                anyhow::bail!("--shore {shore:?}: expected X,Y in metres, e.g. 400,-50");
            };
            cfg.comms.planner_site = PlannerSite::Shore { x_m, y_m };
        }
        cfg.comms.store_and_forward = !self.no_store_and_forward;
        Ok(cfg)
    }
}
