//! Scenario files: one TOML file that says everything a run needs (the field, the fleet,
//! the strategy and its parameters, the estimate, the links, the clock, the seed and where
//! the outputs go), every key with `SPEC.md`'s default so that an empty file is the paper's
//! default mission. This crate owns the file's shape, its errors (file, line, key, what was
//! expected) and the one place a scenario becomes a [`MissionConfig`]; it reads no files
//! itself (the caller passes the text) and knows no field loading (the caller passes the
//! truth's cell size).
//!
//! The command-line flags of `mission`, `run`, `agent` and `launch` override a scenario's
//! keys one by one; `driftfleet scenario show` prints the result.

use driftfleet_estimate::{Family, Kernel, Mode, NoiseModel, PriorMean, Resolution};
use driftfleet_mission::{LinkConfig, LookAhead, MissionConfig, PlannerSite, Planning, Strategy, VehicleSettings};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A whole scenario. Every section and key may be left out; its default is the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Every random choice of the run derives from this seed.
    pub seed: u64,
    /// The ground-truth field: a catalog spec (`norkyst:0` … `norkyst:24`, `uniform:u=0.2`,
    /// `double-gyre`, `eddies:…`, `jet:…`, `random:…`; see `driftfleet field list`) or the
    /// path of a field CSV (relative to the directory the command runs in).
    pub field: String,
    /// A field imported from a CF/ROMS netCDF file instead of `field` (needs a build with
    /// the `netcdf` feature).
    pub import: Option<Import>,
    /// Where the grid is on the Earth (needed for real drifters' latitude and longitude).
    pub frame: Option<Frame>,
    pub fleet: Fleet,
    pub strategy: StrategySpec,
    pub estimate: EstimateSpec,
    pub comms: CommsSpec,
    pub clock: ClockSpec,
    pub outputs: Outputs,
    /// The file and text it was parsed from, to name the line of a key in errors.
    #[serde(skip)]
    pub source: Option<(String, String)>,
}

/// One time step of a CF/ROMS netCDF file, windowed and resampled to square cells (what
/// `driftfleet field import` does).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Import {
    /// The netCDF file (relative to the directory the command runs in).
    pub file: String,
    /// Time index.
    pub time: usize,
    /// Window rows (Y index) "START:END", end excluded.
    pub rows: String,
    /// Window columns (X index) "START:END", end excluded.
    pub cols: String,
    /// Target cell size (m).
    pub cell_size_m: f64,
    /// Depth index of 4-D variables.
    pub depth: usize,
    pub u_var: String,
    pub v_var: String,
}

impl Default for Import {
    fn default() -> Self {
        Self {
            file: String::new(),
            time: 0,
            rows: "100:200".into(),
            cols: "0:155".into(),
            cell_size_m: 5.0,
            depth: 0,
            u_var: "u".into(),
            v_var: "v".into(),
        }
    }
}

/// The local frame pinned to WGS84: its (0, 0), the grid's origin, at this latitude and
/// longitude, its x axis turned anticlockwise from east by `rotation_deg`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Frame {
    /// Latitude of the grid's origin (degrees north).
    pub origin_lat_deg: f64,
    /// Longitude of the grid's origin (degrees east).
    pub origin_lon_deg: f64,
    /// The grid's x axis, degrees anticlockwise from east (0: x east, y north).
    #[serde(default)]
    pub rotation_deg: f64,
}

/// The vehicles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Fleet {
    /// ASVs in the fleet (agents `asv/0` …), each with the keys below unless its own
    /// `[[fleet.asv]]` table says otherwise; their starts are spread along row 0, one per
    /// strip of columns (docs/fleet.md).
    pub asvs: usize,
    /// ASV speed over ground (m/s).
    pub asv_speed_mps: f64,
    /// ASV mission time, e.g. "2h", "30min".
    pub asv_time: String,
    /// Drifters each ASV carries (N_d).
    pub drifters: usize,
    /// A drifter's life in the water, e.g. "4h".
    pub drifter_life: String,
    /// How long a deployment stops the ASV (D_p), e.g. "10s".
    pub deploy_time: String,
    /// Horizontal diffusivity of the true drifters (m²/s; a random walk).
    pub diffusivity_m2ps: f64,
    /// The true ASV current sensor's noise (m/s, sd per component).
    pub asv_noise_mps: f64,
    /// The true drifters' GPS noise (m, sd per axis).
    pub gps_noise_m: f64,
    /// Drifter model: velocity = (1 + slip_factor) · water velocity + slip_velocity_mps (a
    /// drogued drifter lags the water slightly; a constant slip is wind-driven leeway).
    pub slip_factor: f64,
    /// Constant slip (m/s, grid x and y).
    pub slip_velocity_mps: [f64; 2],
    /// One GPS fix (and flow sample) per drifter this often, e.g. "5s".
    pub fix_period: String,
    /// Real drifters: ids whose fixes come from outside (a GPS peer publishing on
    /// `…/drifter/{id}/fix`, a replayed track). An id below `drifters` is carried by the
    /// ASV and dropped on its order (published on `…/drifter/{id}/deploy`); any other is
    /// in the water from its first fix. Needs `[frame]`.
    pub external_drifters: Vec<u32>,
    /// One vehicle's own settings, one `[[fleet.asv]]` table per vehicle in index order
    /// (the first is ASV 0); a key left out takes the fleet's.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub asv: Vec<AsvSpec>,
}

/// One vehicle's settings apart from the fleet's (`[[fleet.asv]]`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AsvSpec {
    /// Its start cell, [column, row]; left out: its strip's first column on row 0.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start_cell: Option<[usize; 2]>,
    /// Its speed over ground (m/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed_mps: Option<f64>,
    /// Its mission time, e.g. "90min".
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time: Option<String>,
    /// The drifters it carries.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drifters: Option<usize>,
}

/// The survey strategy and the planner's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StrategySpec {
    /// lawnmower | adaptive | adaptive-drifters | random-drifters | drifters-at-start.
    pub name: String,
    /// How paths look ahead between updates: "variance-drop" or "paper" (negate R at each
    /// cell entered).
    pub planner: String,
    /// Value-iteration discount per straight move (γ); left out: 0.99 for variance-drop,
    /// the paper's 0.95 for paper.
    pub gamma: Option<f64>,
    /// ASV cells between assimilation updates (F_n).
    pub f_n: usize,
    /// Decision-path length in steps (B_n).
    pub b_n: usize,
    /// Seeds per deployed drifter for its predicted coverage (n_f).
    pub n_f: usize,
    /// Radius of those seeds around the drifter's last known position (m).
    pub seed_radius_m: f64,
}

/// The Gaussian-process estimate and the noise the planner assumes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimateSpec {
    /// Kernel variance σ² ((m/s)²).
    pub kernel_variance: f64,
    /// Kernel length scale l, in cells.
    pub length_scale_cells: f64,
    /// "sample-mean" or "zero".
    pub prior_mean: String,
    /// The kernel: "se" (squared exponential, the paper's), "matern32" or "matern52".
    pub kernel: String,
    /// "spectral" (the reduced-rank GP) or "exact".
    pub mode: String,
    /// Spectral: the highest frequency kept, times l.
    pub omega_l: f64,
    /// Spectral: the padding on every side of the grid, in length scales.
    pub pad_l: f64,
    /// A drifter sample whose path is at least this many length scales long is an
    /// observation of the mean along its path (shorter: a point at its midpoint).
    pub path_min_l: f64,
    /// The tiled mode's keys, gone with it: an error that says what replaced them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tile_l: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub halo_l: Option<f64>,
    /// σ_floor added to every sample's noise (m/s).
    pub noise_floor_mps: f64,
    /// Drifter samples from fixes at least this far apart, e.g. "30s", or "auto": chosen
    /// per window from the fixes' accuracy and the diffusivity.
    pub sample_window: String,
    /// The diffusivity the planner assumes (m²/s); left out: the fleet's true one.
    pub assumed_diffusivity_m2ps: Option<f64>,
    /// The GPS noise the planner assumes (m); left out: the fleet's true one.
    pub assumed_gps_noise_m: Option<f64>,
    /// The ASV sensor noise the planner assumes (m/s); left out: the fleet's true one.
    pub assumed_asv_noise_mps: Option<f64>,
}

/// The radio.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommsSpec {
    /// "ideal", "lossy", or key=value pairs: "latency=0.5,jitter=1,loss=0.1,
    /// burst=0.05/0.2/0/1,range=400/150" (docs/actors.md).
    pub links: String,
    /// Run the planner at a shore station at [x_m, y_m] instead of on the ASV.
    pub shore: Option<[f64; 2]>,
    /// Drifters re-send what the planner has not acknowledged.
    pub store_and_forward: bool,
    /// Links between two vehicles (an ASV and a planner on another ASV, two planners on
    /// board), with the syntax of `links`; left out: the same as `links`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vehicle_links: Option<String>,
    /// "fleet" (one planner for every vehicle, at the planner site) or "on-board" (a
    /// planner on every ASV, sharing their samples over the vehicle links; docs/fleet.md).
    pub planning: String,
    /// On board: how long a planner keeps planning around another vehicle's announced
    /// plan without hearing from it, e.g. "5min".
    pub silence: String,
}

/// How simulated time advances under `run`, `agent` and `launch`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClockSpec {
    /// "lockstep" (as fast as possible, identical to the in-memory driver) or "realtime".
    pub mode: String,
    /// Realtime: simulated seconds per wall second.
    pub speed: f64,
    /// The run's name in the bus's keys (driftfleet/v1/NAME/…).
    pub run: String,
    /// How long an agent's liveliness token may be gone before the agent counts as lost
    /// (and, for every agent, the clock's): longer than a link's outage or a process being
    /// started again, which the run rides out.
    pub lost_after: String,
}

/// Where results go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Outputs {
    /// The output directory (metrics.csv, samples.csv, summary.json, figures).
    pub dir: String,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            seed: 1,
            field: "norkyst:0".into(),
            import: None,
            frame: None,
            fleet: Fleet::default(),
            strategy: StrategySpec::default(),
            estimate: EstimateSpec::default(),
            comms: CommsSpec::default(),
            clock: ClockSpec::default(),
            outputs: Outputs::default(),
            source: None,
        }
    }
}

/// The paper's mission, the one source of every default below.
fn paper() -> MissionConfig {
    MissionConfig::paper(Strategy::AdaptiveDrifters, 5.0)
}

fn human(s: f64) -> String {
    humantime::format_duration(std::time::Duration::from_secs_f64(s)).to_string()
}

impl Default for Fleet {
    fn default() -> Self {
        let p = paper();
        Self {
            asvs: p.asvs,
            asv_speed_mps: p.asv_speed_mps,
            asv_time: human(p.asv_time_s),
            drifters: p.drifters,
            drifter_life: human(p.drifter_life_s),
            deploy_time: human(p.deploy_time_s),
            diffusivity_m2ps: p.physics.diffusivity_m2ps,
            asv_noise_mps: p.asv_noise_mps,
            gps_noise_m: p.gps_noise_m,
            slip_factor: p.physics.slip_factor,
            slip_velocity_mps: p.physics.slip_velocity_mps,
            fix_period: human(p.fix_period_s),
            external_drifters: p.external_drifters,
            asv: Vec::new(),
        }
    }
}

impl Default for StrategySpec {
    fn default() -> Self {
        let p = paper();
        Self {
            name: p.strategy.name().into(),
            planner: p.planner.name().into(),
            gamma: None,
            f_n: p.f_n,
            b_n: p.b_n,
            n_f: p.coverage.seeds,
            seed_radius_m: p.coverage.radius_m,
        }
    }
}

impl Default for EstimateSpec {
    fn default() -> Self {
        let p = paper();
        let Mode::Spectral(resolution) = p.gp.mode else {
            unreachable!("the default mode is spectral")
        };
        Self {
            kernel_variance: p.gp.kernel.variance,
            length_scale_cells: p.gp.kernel.length_scale_m / 5.0,
            prior_mean: p.gp.prior_mean.name().into(),
            kernel: p.gp.kernel.family.name().into(),
            mode: "spectral".into(),
            omega_l: resolution.omega_l,
            pad_l: resolution.pad_l,
            path_min_l: p.gp.path_min_l,
            tile_l: None,
            halo_l: None,
            noise_floor_mps: p.noise.floor_mps,
            sample_window: p.sample_window_s.map_or("auto".into(), human),
            assumed_diffusivity_m2ps: None,
            assumed_gps_noise_m: None,
            assumed_asv_noise_mps: None,
        }
    }
}

impl Default for CommsSpec {
    fn default() -> Self {
        Self {
            links: "ideal".into(),
            shore: None,
            store_and_forward: true,
            vehicle_links: None,
            planning: paper().comms.planning.name().into(),
            silence: human(paper().comms.silence_s),
        }
    }
}

impl Default for ClockSpec {
    fn default() -> Self {
        Self {
            mode: "lockstep".into(),
            speed: 1.0,
            run: "default".into(),
            lost_after: "30s".into(),
        }
    }
}

impl Default for Outputs {
    fn default() -> Self {
        Self {
            dir: "runs/default".into(),
        }
    }
}

#[derive(Debug, Error, Clone, PartialEq)]
pub enum ScenarioError {
    /// The file is not TOML of the scenario's shape.
    #[error("{file}:{line}: {key}{message}")]
    Parse {
        file: String,
        line: usize,
        /// "`key`: " when the key is known.
        key: String,
        message: String,
    },
    /// A value of the right type that means nothing (a negative duration, an unknown
    /// strategy).
    #[error("{origin}`{key}` = {value}: expected {expected}")]
    Value {
        /// "FILE:LINE: " when the key was set in a file, "" for a default or a flag.
        origin: String,
        key: String,
        value: String,
        expected: String,
    },
    /// A value that a parser of its own refused, with its reason.
    #[error("{origin}`{key}` = {value}: {why}")]
    Invalid {
        origin: String,
        key: String,
        value: String,
        why: String,
    },
}

/// The line (1-based) of byte `offset` in `text`.
fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// The key of the `key = value` line holding byte `offset`, if it is one.
fn key_at(text: &str, offset: usize) -> Option<String> {
    let start = text[..offset.min(text.len())].rfind('\n').map_or(0, |i| i + 1);
    let line = text[start..].lines().next()?;
    let (key, _) = line.split_once('=')?;
    let key = key.trim().trim_matches('"');
    (!key.is_empty() && !key.starts_with('[')).then(|| key.to_string())
}

impl Scenario {
    /// Parses a scenario from `text`, read from `file` (named in errors).
    pub fn parse(file: &str, text: &str) -> Result<Self, ScenarioError> {
        let mut s: Scenario = toml::from_str(text).map_err(|e| {
            let offset = e.span().map_or(0, |r| r.start);
            let message = e.message().trim().to_string();
            // Unknown keys name themselves; a wrong type's span is its value, on its key's line.
            let key = if message.starts_with("unknown field") {
                String::new()
            } else {
                key_at(text, offset).map_or(String::new(), |k| format!("`{k}`: "))
            };
            ScenarioError::Parse {
                file: file.to_string(),
                line: line_of(text, offset),
                key,
                message,
            }
        })?;
        s.source = Some((file.to_string(), text.to_string()));
        s.check()?;
        Ok(s)
    }
}

fn duration_s(text: &str) -> Option<f64> {
    humantime::parse_duration(text.trim()).ok().map(|d| d.as_secs_f64())
}

impl Scenario {
    /// "FILE:LINE: " of `section.key` when the file sets it, else "".
    pub fn origin(&self, path: &str) -> String {
        let Some((file, text)) = &self.source else {
            return String::new();
        };
        let (section, leaf) = path.rsplit_once('.').unwrap_or(("", path));
        let mut current = String::new();
        for (k, line) in text.lines().enumerate() {
            let t = line.trim();
            if let Some(h) = t.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
                current = h.trim().to_string();
            } else if current == section
                && t.split_once('=')
                    .is_some_and(|(key, _)| key.trim().trim_matches('"') == leaf)
            {
                return format!("{file}:{}: ", k + 1);
            }
        }
        String::new()
    }

    fn bad(&self, key: &str, value: impl std::fmt::Display, expected: &str) -> ScenarioError {
        ScenarioError::Value {
            origin: self.origin(key),
            key: key.to_string(),
            value: value.to_string(),
            expected: expected.to_string(),
        }
    }

    /// `clock.lost_after`, in seconds (at least a second, at most a day).
    pub fn lost_after_s(&self) -> Result<f64, ScenarioError> {
        let s = self.duration("clock.lost_after", &self.clock.lost_after)?;
        if !(1.0..=86_400.0).contains(&s) {
            return Err(self.bad(
                "clock.lost_after",
                format!("{:?}", self.clock.lost_after),
                "a duration from 1 s to 1 day",
            ));
        }
        Ok(s)
    }

    fn duration(&self, key: &str, text: &str) -> Result<f64, ScenarioError> {
        duration_s(text).ok_or_else(|| {
            self.bad(
                key,
                format!("{text:?}"),
                "a duration such as \"2h\", \"30min\" or \"5s\"",
            )
        })
    }

    /// Every value means something (the bounds against the grid and the mission time are
    /// `MissionConfig::validate`'s, once the field is loaded).
    pub fn check(&self) -> Result<(), ScenarioError> {
        self.mission_config(5.0).map(|_| ())?;
        match self.clock.mode.as_str() {
            "lockstep" | "realtime" => {}
            other => return Err(self.bad("clock.mode", format!("{other:?}"), "\"lockstep\" or \"realtime\"")),
        }
        if !(self.clock.speed.is_finite() && self.clock.speed > 0.0 && self.clock.speed <= 1e6) {
            return Err(self.bad("clock.speed", self.clock.speed, "a factor above 0 and at most 1e6"));
        }
        self.lost_after_s()?;
        if let Some(i) = &self.import {
            if i.file.trim().is_empty() {
                return Err(self.bad("import.file", "\"\"", "the netCDF file to import"));
            }
            if !(i.cell_size_m.is_finite() && i.cell_size_m > 0.0) {
                return Err(self.bad("import.cell_size_m", i.cell_size_m, "a positive cell size in metres"));
            }
        }
        if self.field.trim().is_empty() {
            return Err(self.bad("field", "\"\"", "a field spec such as \"norkyst:0\" or a field CSV"));
        }
        if self.outputs.dir.trim().is_empty() {
            return Err(self.bad("outputs.dir", "\"\"", "a directory"));
        }
        Ok(())
    }

    /// The strategy this scenario runs.
    pub fn strategy(&self) -> Result<Strategy, ScenarioError> {
        Strategy::parse(&self.strategy.name).ok_or_else(|| {
            self.bad(
                "strategy.name",
                format!("{:?}", self.strategy.name),
                &format!("one of {}", Strategy::names().join(", ")),
            )
        })
    }

    /// The mission this scenario describes on a grid of `cell_size_m` cells: the one place
    /// scenario keys (and so the flags that override them) become a [`MissionConfig`].
    pub fn mission_config(&self, cell_size_m: f64) -> Result<MissionConfig, ScenarioError> {
        let mut cfg = MissionConfig::paper(self.strategy()?, cell_size_m);
        let f = &self.fleet;
        let st = &self.strategy;
        let e = &self.estimate;
        let c = &self.comms;
        cfg.planner = LookAhead::parse(&st.planner).ok_or_else(|| {
            self.bad(
                "strategy.planner",
                format!("{:?}", st.planner),
                "\"variance-drop\" or \"paper\"",
            )
        })?;
        cfg.vi.gamma = st.gamma.unwrap_or(cfg.planner.default_gamma());
        cfg.f_n = st.f_n;
        cfg.b_n = st.b_n;
        cfg.drifters = f.drifters;
        cfg.asvs = f.asvs;
        cfg.vehicles = f
            .asv
            .iter()
            .enumerate()
            .map(|(k, a)| {
                Ok(VehicleSettings {
                    start_cell: a.start_cell.map(|[i, j]| (i, j)),
                    speed_mps: a.speed_mps,
                    time_s: match &a.time {
                        Some(t) => Some(self.duration(&format!("fleet.asv[{k}].time"), t)?),
                        None => None,
                    },
                    drifters: a.drifters,
                })
            })
            .collect::<Result<_, ScenarioError>>()?;
        cfg.asv_speed_mps = f.asv_speed_mps;
        cfg.asv_time_s = self.duration("fleet.asv_time", &f.asv_time)?;
        cfg.drifter_life_s = self.duration("fleet.drifter_life", &f.drifter_life)?;
        cfg.deploy_time_s = self.duration("fleet.deploy_time", &f.deploy_time)?;
        cfg.proposals.horizon_s = cfg.drifter_life_s;
        cfg.physics.diffusivity_m2ps = f.diffusivity_m2ps;
        cfg.physics.slip_factor = f.slip_factor;
        cfg.physics.slip_velocity_mps = f.slip_velocity_mps;
        cfg.fix_period_s = self.duration("fleet.fix_period", &f.fix_period)?;
        // Predicted tracks are sampled as the drifters are.
        cfg.coverage.dt_s = cfg.fix_period_s;
        cfg.proposals.dt_s = cfg.fix_period_s;
        cfg.coverage.seeds = st.n_f;
        cfg.coverage.radius_m = st.seed_radius_m;
        cfg.asv_noise_mps = f.asv_noise_mps;
        cfg.gps_noise_m = f.gps_noise_m;
        cfg.noise = NoiseModel {
            floor_mps: e.noise_floor_mps,
            asv_sd_mps: e.assumed_asv_noise_mps.unwrap_or(f.asv_noise_mps),
            diffusivity_m2ps: e.assumed_diffusivity_m2ps.unwrap_or(f.diffusivity_m2ps),
            gps_sd_m: e.assumed_gps_noise_m.unwrap_or(f.gps_noise_m),
        };
        cfg.sample_window_s = match e.sample_window.trim() {
            "auto" => None,
            w => Some(self.duration("estimate.sample_window", w).map_err(|_| {
                self.bad(
                    "estimate.sample_window",
                    format!("{w:?}"),
                    "\"auto\" or a duration such as \"30s\"",
                )
            })?),
        };
        cfg.seed = self.seed;
        let family = Family::parse(&e.kernel).ok_or_else(|| {
            self.bad(
                "estimate.kernel",
                format!("{:?}", e.kernel),
                "\"se\", \"matern32\" or \"matern52\"",
            )
        })?;
        cfg.gp.kernel = Kernel {
            family,
            variance: e.kernel_variance,
            length_scale_m: e.length_scale_cells * cell_size_m,
        };
        for (key, set) in [("estimate.tile_l", e.tile_l), ("estimate.halo_l", e.halo_l)] {
            if let Some(v) = set {
                return Err(self.bad(
                    key,
                    v,
                    "nothing: the tiled mode is gone, replaced by the spectral mode (estimate.mode = \"spectral\", its resolution estimate.omega_l and estimate.pad_l)",
                ));
            }
        }
        cfg.gp.mode = match e.mode.as_str() {
            "exact" => Mode::Exact,
            "spectral" => Mode::Spectral(Resolution {
                omega_l: e.omega_l,
                pad_l: e.pad_l,
            }),
            "tiled" => {
                return Err(self.bad(
                    "estimate.mode",
                    "\"tiled\"",
                    "\"spectral\" (which replaced the tiled mode: faster and within the same criterion of exact) or \"exact\"",
                ));
            }
            other => return Err(self.bad("estimate.mode", format!("{other:?}"), "\"spectral\" or \"exact\"")),
        };
        cfg.gp.path_min_l = e.path_min_l;
        cfg.gp.prior_mean = PriorMean::parse(&e.prior_mean).ok_or_else(|| {
            self.bad(
                "estimate.prior_mean",
                format!("{:?}", e.prior_mean),
                "\"sample-mean\" or \"zero\"",
            )
        })?;
        let invalid = |why: String| ScenarioError::Invalid {
            origin: self.origin("comms.links"),
            key: "comms.links".into(),
            value: format!("{:?}", c.links),
            why,
        };
        cfg.comms.link = LinkConfig::parse(&c.links).map_err(invalid)?;
        if let Some(v) = &c.vehicle_links {
            cfg.comms.vehicle_link = Some(LinkConfig::parse(v).map_err(|why| ScenarioError::Invalid {
                origin: self.origin("comms.vehicle_links"),
                key: "comms.vehicle_links".into(),
                value: format!("{v:?}"),
                why,
            })?);
        }
        cfg.comms.planning = Planning::parse(&c.planning).ok_or_else(|| {
            self.bad(
                "comms.planning",
                format!("{:?}", c.planning),
                "\"fleet\" (one planner) or \"on-board\" (one per ASV)",
            )
        })?;
        cfg.comms.silence_s = self.duration("comms.silence", &c.silence)?;
        if let Some([x_m, y_m]) = c.shore {
            if !(x_m.is_finite() && y_m.is_finite()) {
                return Err(self.bad("comms.shore", format!("[{x_m}, {y_m}]"), "[x_m, y_m], finite metres"));
            }
            cfg.comms.planner_site = PlannerSite::Shore { x_m, y_m };
        }
        cfg.comms.store_and_forward = c.store_and_forward;
        cfg.comms
            .validate()
            .map_err(|(name, value, expected)| invalid(format!("{name} = {value}: expected {expected}")))?;
        if let Some(fr) = &self.frame {
            let frame = driftfleet_ocean::GeoFrame::new(fr.origin_lat_deg, fr.origin_lon_deg, fr.rotation_deg)
                .map_err(|e| self.bad("frame", format!("{fr:?}"), &e.to_string()))?;
            cfg.frame = Some(frame);
        }
        cfg.external_drifters = f.external_drifters.clone();
        if !cfg.external_drifters.is_empty() && cfg.frame.is_none() {
            return Err(self.bad(
                "fleet.external_drifters",
                format!("{:?}", cfg.external_drifters),
                "a [frame] section (origin_lat_deg, origin_lon_deg) so that real drifters' fixes can be placed",
            ));
        }
        Ok(cfg)
    }

    /// What the field is called in results: its spec, or the file it is imported from.
    pub fn field_name(&self) -> String {
        match &self.import {
            Some(i) => format!(
                "{} (time {}, rows {}, cols {}, {} m cells)",
                i.file, i.time, i.rows, i.cols, i.cell_size_m
            ),
            None => self.field.clone(),
        }
    }

    /// The scenario as a TOML file, every key written out.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_empty_file_is_the_papers_default_mission() {
        let s = Scenario::parse("empty.toml", "").unwrap();
        let d = Scenario {
            source: s.source.clone(),
            ..Scenario::default()
        };
        assert_eq!(s, d);
        assert_eq!(
            format!("{:?}", s.mission_config(5.0).unwrap()),
            format!("{:?}", paper())
        );
    }

    #[test]
    fn a_written_scenario_reads_back_the_same() {
        let mut s = Scenario {
            seed: 9,
            ..Scenario::default()
        };
        s.comms.shore = Some([400.0, 250.0]);
        s.estimate.assumed_gps_noise_m = Some(2.0);
        let back = Scenario::parse("x.toml", &s.to_toml()).unwrap();
        assert_eq!(back.mission_config(5.0).unwrap().seed, 9);
        let mut back = back;
        back.source = None;
        assert_eq!(back, s);
    }
}
