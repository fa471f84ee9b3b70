//! Studies: many missions over fields × strategies × parameters, run in a deterministic
//! order, sliced into shards for a cluster, each run in its own folder so that an
//! interrupted study resumes and never mixes in a half-written run, and the tidy tables
//! and statistics (the bootstrapped first-order regression of RMSE on time) built from
//! those folders alone. Running a mission is the caller's: this crate knows scenarios,
//! folders and tables, not drivers.
//!
//! A study folder holds `runs/{id}/` (one per finished run: `scenario.toml`,
//! `metrics.csv`, `summary.json`, written under `runs/{id}.partial/` and renamed when
//! complete), and the tables built from them: `metrics.csv` (one row per run per update)
//! and `summary.csv` (one row per run). Rows are in run-id order, so shards merged give the
//! same tables as one whole run.

use std::path::{Path, PathBuf};

/// A comms study's point is part of each run's record (its summary.json).
pub use driftfleet_formats::run::{BURST_LONG_RUN_LOSS, CRITICAL_OF_RANGE, LinkPoint, Swept};
use driftfleet_mission::Strategy;
use driftfleet_scenario::Scenario;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

/// The paper's strategies: (label, strategy, B_n).
pub const PAPER_VARIANTS: [(&str, &str, usize); 7] = [
    ("lawnmower", "lawnmower", 90),
    ("adaptive", "adaptive", 90),
    ("adaptive-drifters-b30", "adaptive-drifters", 30),
    ("adaptive-drifters-b90", "adaptive-drifters", 90),
    ("adaptive-drifters-b150", "adaptive-drifters", 150),
    ("random-drifters", "random-drifters", 90),
    ("drifters-at-start", "drifters-at-start", 90),
];

/// The paper's F_n values.
pub const PAPER_F_N: [usize; 2] = [5, 15];

/// The embedded NorKyst fields.
pub const FIELDS: u32 = 25;

#[derive(Debug, Error)]
pub enum StudyError {
    #[error("--strategies: `{0}` is not one of {1}")]
    Strategy(String, String),
    #[error("--fields: field {0} is not one of 0 to 24")]
    Field(u32),
    #[error("--shard `{0}`: expected i/n with 1 ≤ i ≤ n, e.g. 3/8")]
    Shard(String),
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
    #[error("{0}: no finished runs")]
    Empty(String),
    #[error(transparent)]
    Run(#[from] driftfleet_formats::FormatError),
}

fn file_err(path: &Path, e: impl std::fmt::Display) -> StudyError {
    StudyError::File {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// One run of a study.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyRun {
    pub field: u32,
    pub label: String,
    pub strategy: String,
    pub f_n: usize,
    pub b_n: usize,
    /// A comms study's link for this run; `None`: the base scenario's links.
    pub link: Option<LinkPoint>,
    /// A fleet study's vehicles, drifters, link between vehicles and planning; `None`: the
    /// base scenario's fleet.
    pub fleet: Option<FleetPoint>,
}

/// The link between vehicles a fleet study runs with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum FleetLink {
    Ideal,
    /// 30 % independent loss.
    Loss30,
    /// 30 % long-run loss in bursts of 10 messages on average.
    Bursts10,
}

impl FleetLink {
    pub const ALL: [FleetLink; 3] = [FleetLink::Ideal, FleetLink::Loss30, FleetLink::Bursts10];

    pub fn name(self) -> &'static str {
        match self {
            FleetLink::Ideal => "ideal",
            FleetLink::Loss30 => "loss30",
            FleetLink::Bursts10 => "bursts10",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.name() == s)
    }

    /// The link spec (`[comms] vehicle_links`).
    pub fn links(self) -> String {
        match self {
            FleetLink::Ideal => "ideal".into(),
            FleetLink::Loss30 => "loss=0.3".into(),
            FleetLink::Bursts10 => LinkPoint {
                swept: Swept::Burst,
                value: 10.0,
                store_and_forward: true,
            }
            .links(),
        }
    }
}

/// One configuration of a fleet study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FleetPoint {
    pub asvs: usize,
    /// Drifters in the whole fleet, shared out as evenly as whole drifters allow (the
    /// first vehicles carry one more).
    pub drifters: usize,
    pub vehicle_link: FleetLink,
    /// Planners on board each ASV (else one planner for the fleet, on ASV 0).
    pub on_board: bool,
}

impl FleetPoint {
    /// Its label in the study's tables and run ids: `asvs2-d020-bursts10-on-board`.
    pub fn label(&self) -> String {
        format!(
            "asvs{}-d{:03}-{}-{}",
            self.asvs,
            self.drifters,
            self.vehicle_link.name(),
            if self.on_board { "on-board" } else { "fleet" }
        )
    }

    /// The inverse of [`FleetPoint::label`].
    pub fn parse(label: &str) -> Option<Self> {
        let mut parts = label.splitn(4, '-');
        let asvs = parts.next()?.strip_prefix("asvs")?.parse().ok()?;
        let drifters = parts.next()?.strip_prefix('d')?.parse().ok()?;
        let vehicle_link = FleetLink::parse(parts.next()?)?;
        let on_board = match parts.next()? {
            "on-board" => true,
            "fleet" => false,
            _ => return None,
        };
        Some(FleetPoint {
            asvs,
            drifters,
            vehicle_link,
            on_board,
        })
    }
}

impl StudyRun {
    /// The run's folder name, sortable: `f07-adaptive-drifters-b90-fn05`, and for a comms
    /// study's run its link after it (`…-fn15-loss-0.400-saf`).
    pub fn id(&self) -> String {
        let base = format!("f{:02}-{}-fn{:02}", self.field, self.label, self.f_n);
        match &self.link {
            Some(l) => format!("{base}-{}", l.suffix()),
            None => base,
        }
    }

    /// The base scenario with this run's field, strategy, F_n and B_n (and link, and fleet).
    pub fn scenario(&self, base: &Scenario) -> Scenario {
        let mut s = base.clone();
        s.source = None;
        s.field = format!("norkyst:{}", self.field);
        s.strategy.name = self.strategy.clone();
        s.strategy.f_n = self.f_n;
        s.strategy.b_n = self.b_n;
        if let Some(l) = &self.link {
            s.comms.links = l.links();
            s.comms.store_and_forward = l.store_and_forward;
        }
        if let Some(p) = &self.fleet {
            let asvs = p.asvs.max(1);
            s.fleet.asvs = asvs;
            s.fleet.drifters = p.drifters / asvs;
            s.fleet.asv = (0..asvs)
                .map(|k| driftfleet_scenario::AsvSpec {
                    drifters: Some(p.drifters / asvs + usize::from(k < p.drifters % asvs)),
                    ..driftfleet_scenario::AsvSpec::default()
                })
                .collect();
            s.comms.vehicle_links = Some(p.vehicle_link.links());
            s.comms.planning = if p.on_board { "on-board" } else { "fleet" }.into();
        }
        s
    }
}

/// The comms study's default sweep: loss, burst length, latency and range, each with and
/// without store and forward (latency loses nothing, so only with).
pub fn default_sweep() -> Vec<(Swept, Vec<f64>)> {
    vec![
        (Swept::Loss, vec![0.2, 0.4, 0.6, 0.8]),
        (Swept::Burst, vec![2.0, 10.0, 50.0]),
        (Swept::Latency, vec![10.0, 60.0, 300.0]),
        (Swept::Range, vec![100.0, 200.0, 400.0, 800.0]),
    ]
}

/// The strategies a comms study runs by default: the paper's default drifter strategy
/// and its ASV-only counterpart, the reference drifters must beat.
pub const COMMS_LABELS: [&str; 2] = ["adaptive-drifters-b90", "adaptive"];

/// The comms study's runs: every drifter strategy of `labels` at the ideal link and at
/// every point of `sweep` (with and without store and forward, except latency, which
/// loses nothing), and every strategy without drifters once, at the ideal link (the
/// drifters' links cannot change it), in id order.
pub fn comms_runs(
    fields: &[u32],
    labels: &[String],
    f_ns: &[usize],
    sweep: &[(Swept, Vec<f64>)],
) -> Result<Vec<StudyRun>, StudyError> {
    let base = paper_runs(fields, labels, f_ns)?;
    let mut points = vec![LinkPoint::IDEAL];
    for (swept, values) in sweep {
        for &value in values {
            for store_and_forward in [true, false] {
                if *swept == Swept::Latency && !store_and_forward {
                    continue;
                }
                points.push(LinkPoint {
                    swept: *swept,
                    value,
                    store_and_forward,
                });
            }
        }
    }
    let mut runs = Vec::new();
    for r in base {
        let with_drifters = Strategy::parse(&r.strategy).is_some_and(|s| s.carries_drifters());
        for p in if with_drifters { &points[..] } else { &points[..1] } {
            runs.push(StudyRun {
                link: Some(*p),
                ..r.clone()
            });
        }
    }
    runs.sort_by_key(StudyRun::id);
    Ok(runs)
}

/// The paper's run matrix over `fields`, the strategies labelled `labels` (all when
/// empty) and `f_ns`, in id order.
pub fn paper_runs(fields: &[u32], labels: &[String], f_ns: &[usize]) -> Result<Vec<StudyRun>, StudyError> {
    let known: Vec<&str> = PAPER_VARIANTS.iter().map(|v| v.0).collect();
    for l in labels {
        if !known.contains(&l.as_str()) {
            return Err(StudyError::Strategy(l.clone(), known.join(", ")));
        }
    }
    if let Some(&f) = fields.iter().find(|&&f| f >= FIELDS) {
        return Err(StudyError::Field(f));
    }
    let mut runs = Vec::new();
    for &field in fields {
        for (label, strategy, b_n) in PAPER_VARIANTS {
            if !labels.is_empty() && !labels.iter().any(|l| l == label) {
                continue;
            }
            for &f_n in f_ns {
                runs.push(StudyRun {
                    field,
                    label: label.into(),
                    strategy: strategy.into(),
                    f_n,
                    b_n,
                    link: None,
                    fleet: None,
                });
            }
        }
    }
    runs.sort_by_key(StudyRun::id);
    runs.dedup();
    Ok(runs)
}

/// A fleet study's runs: every field × ASV count × drifter count, and for more than one
/// ASV every link between vehicles × planning (with one ASV neither applies: it runs once,
/// ideal, one planner), in id order. Drifters are dropped at the start (every drifter in
/// the water early, so that their number is what differs); with none, the ASVs are
/// adaptive.
pub fn fleet_runs(
    fields: &[u32],
    asvs: &[usize],
    drifters: &[usize],
    links: &[FleetLink],
    on_board: &[bool],
) -> Result<Vec<StudyRun>, StudyError> {
    if let Some(&f) = fields.iter().find(|&&f| f >= FIELDS) {
        return Err(StudyError::Field(f));
    }
    let mut runs = Vec::new();
    for &field in fields {
        for &n in asvs {
            for &d in drifters {
                let (ls, ps): (&[FleetLink], &[bool]) = if n > 1 {
                    (links, on_board)
                } else {
                    (&[FleetLink::Ideal], &[false])
                };
                for &vehicle_link in ls {
                    for &on_board in ps {
                        let p = FleetPoint {
                            asvs: n,
                            drifters: d,
                            vehicle_link,
                            on_board,
                        };
                        runs.push(StudyRun {
                            field,
                            label: p.label(),
                            strategy: if d > 0 { "drifters-at-start" } else { "adaptive" }.into(),
                            f_n: 15,
                            b_n: 90,
                            link: None,
                            fleet: Some(p),
                        });
                    }
                }
            }
        }
    }
    runs.sort_by_key(StudyRun::id);
    runs.dedup();
    Ok(runs)
}

/// A slice of a study: shard `i` of `n` (1-based) takes every n-th run from the i-th.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub i: usize,
    pub n: usize,
}

impl Shard {
    pub const WHOLE: Shard = Shard { i: 1, n: 1 };

    pub fn parse(text: &str) -> Result<Shard, StudyError> {
        let bad = || StudyError::Shard(text.to_string());
        let (i, n) = text.split_once('/').ok_or_else(bad)?;
        let (i, n): (usize, usize) = (
            i.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if n == 0 || i == 0 || i > n {
            return Err(bad());
        }
        Ok(Shard { i, n })
    }

    pub fn select(&self, runs: &[StudyRun]) -> Vec<StudyRun> {
        runs.iter()
            .enumerate()
            .filter(|(k, _)| k % self.n == self.i - 1)
            .map(|(_, r)| r.clone())
            .collect()
    }
}

/// Where a run's finished folder is.
pub fn run_dir(study: &Path, id: &str) -> PathBuf {
    study.join("runs").join(id)
}

/// Where a run is written until it is complete.
pub fn partial_dir(study: &Path, id: &str) -> PathBuf {
    study.join("runs").join(format!("{id}.partial"))
}

/// Whether a run has finished (its folder exists with its summary).
pub fn is_done(study: &Path, id: &str) -> bool {
    run_dir(study, id).join("summary.json").is_file()
}

/// Clears what an interrupted run left and returns the folder to write it in.
pub fn begin(study: &Path, id: &str) -> Result<PathBuf, StudyError> {
    let p = partial_dir(study, id);
    if p.exists() {
        std::fs::remove_dir_all(&p).map_err(|e| file_err(&p, e))?;
    }
    std::fs::create_dir_all(&p).map_err(|e| file_err(&p, e))?;
    Ok(p)
}

/// Makes a written run part of the study, in one rename.
pub fn commit(study: &Path, id: &str) -> Result<(), StudyError> {
    let (from, to) = (partial_dir(study, id), run_dir(study, id));
    if to.exists() {
        std::fs::remove_dir_all(&to).map_err(|e| file_err(&to, e))?;
    }
    std::fs::rename(&from, &to).map_err(|e| file_err(&from, e))
}

/// One finished run, read back from its folder.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    pub id: String,
    pub field: String,
    pub label: String,
    /// The strategy the run flew (its label may add a B_n).
    pub strategy: String,
    pub f_n: u64,
    pub b_n: u64,
    pub seed: u64,
    /// (t_s, rmse_mps, samples, drifters_deployed) per update.
    pub updates: Vec<(f64, f64, u64, u64)>,
    /// RMSE at 15, 30, 60, 120 min and at the end.
    pub rmse_at: [Option<f64>; 4],
    pub final_rmse: f64,
    pub samples: u64,
    pub drifters_deployed: u64,
    /// A comms study's link point (from the run's summary).
    pub link: Option<LinkPoint>,
    /// Drifter samples made and received by the planner (summary.json's `comms`).
    pub drifter_samples_made: u64,
    pub drifter_samples_received: u64,
}

impl RunRecord {
    /// Whether the run's strategy carries drifters.
    pub fn carries_drifters(&self) -> bool {
        Strategy::parse(&self.strategy).is_some_and(|s| s.carries_drifters())
    }

    /// Drifter samples that never reached the planner.
    pub fn samples_lost(&self) -> u64 {
        self.drifter_samples_made.saturating_sub(self.drifter_samples_received)
    }
}

fn read_run(dir: &Path) -> Result<RunRecord, StudyError> {
    use driftfleet_formats::run;
    let id = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let s = run::read_summary(&dir.join(run::SUMMARY))?;
    let updates = run::read_metrics(&dir.join(run::METRICS))?
        .into_iter()
        .map(|m| (m.t_s, m.rmse_mps, m.samples, m.drifters_deployed))
        .collect();
    Ok(RunRecord {
        id,
        label: s.label.clone(),
        strategy: s.strategy.clone(),
        link: s.link_sweep,
        rmse_at: s.rmse_at(),
        field: s.field,
        f_n: s.f_n,
        b_n: s.b_n,
        seed: s.seed,
        final_rmse: s.final_rmse_mps,
        samples: s.samples,
        drifters_deployed: s.drifters_deployed,
        drifter_samples_made: s.comms.drifter_samples_made,
        drifter_samples_received: s.comms.drifter_samples_received,
        updates,
    })
}

/// Every finished run of a study folder, in id order.
pub fn read_runs(study: &Path) -> Result<Vec<RunRecord>, StudyError> {
    let runs = study.join("runs");
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(&runs)
        .map_err(|e| file_err(&runs, e))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.is_dir() && p.join("summary.json").is_file() && p.extension().is_none_or(|x| x != "partial"))
        .collect();
    dirs.sort();
    dirs.iter().map(|d| read_run(d)).collect()
}

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), |v| format!("{v:.6}"))
}

/// Writes the study's tables (`metrics.csv`, `summary.csv`) from its finished runs.
pub fn write_tables(study: &Path, runs: &[RunRecord]) -> Result<(), StudyError> {
    let mut m = String::from("run,field,strategy,f_n,b_n,seed,t_s,rmse_mps,samples,drifters_deployed\n");
    let mut s = String::from(
        "run,field,strategy,f_n,b_n,seed,updates,rmse_15_min_mps,rmse_30_min_mps,rmse_60_min_mps,rmse_120_min_mps,final_rmse_mps,samples,drifters_deployed,link,link_value,store_and_forward,drifter_samples_made,drifter_samples_received\n",
    );
    for r in runs {
        for (t, rmse, n, d) in &r.updates {
            m += &format!(
                "{},{},{},{},{},{},{t:.1},{rmse:.6},{n},{d}\n",
                r.id, r.field, r.label, r.f_n, r.b_n, r.seed
            );
        }
        let (link, value, saf) = match &r.link {
            Some(l) => (
                l.swept.name().to_string(),
                format!("{}", l.value),
                l.store_and_forward.to_string(),
            ),
            None => Default::default(),
        };
        s += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{:.6},{},{},{link},{value},{saf},{},{}\n",
            r.id,
            r.field,
            r.label,
            r.f_n,
            r.b_n,
            r.seed,
            r.updates.len(),
            opt(r.rmse_at[0]),
            opt(r.rmse_at[1]),
            opt(r.rmse_at[2]),
            opt(r.rmse_at[3]),
            r.final_rmse,
            r.samples,
            r.drifters_deployed,
            r.drifter_samples_made,
            r.drifter_samples_received
        );
    }
    for (name, text) in [("metrics.csv", m), ("summary.csv", s)] {
        let p = study.join(name);
        std::fs::write(&p, text).map_err(|e| file_err(&p, e))?;
    }
    Ok(())
}

/// A first-order regression y = a + b·t with its bootstrapped band.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// (t, fit on all data, 2.5 % and 97.5 % of the bootstrap fits).
    pub points: Vec<(f64, f64, f64, f64)>,
}

fn fit_line(points: &[(f64, f64)]) -> Option<(f64, f64)> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let mt = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mt).powi(2)).sum();
    let sxy: f64 = points.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    Some((my - b * mt, b))
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let k = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

/// The first-order regression of y on t over the points of every run, with a 95 % band
/// from `resamples` bootstrap resamples of whole runs (a run's points stay together:
/// they are not independent), evaluated at `ts`. Seeded: the same input gives the same
/// band.
pub fn bootstrap_regression(runs: &[Vec<(f64, f64)>], ts: &[f64], resamples: usize, seed: u64) -> Option<Band> {
    let all: Vec<(f64, f64)> = runs.iter().flatten().copied().collect();
    let (a, b) = fit_line(&all)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut fits: Vec<Vec<f64>> = vec![Vec::with_capacity(resamples); ts.len()];
    let mut pooled = Vec::with_capacity(all.len());
    for _ in 0..resamples {
        pooled.clear();
        for _ in 0..runs.len() {
            pooled.extend_from_slice(&runs[rng.random_range(0..runs.len())]);
        }
        let Some((ra, rb)) = fit_line(&pooled) else { continue };
        for (k, &t) in ts.iter().enumerate() {
            fits[k].push(ra + rb * t);
        }
    }
    let points = ts
        .iter()
        .zip(fits.iter_mut())
        .map(|(&t, f)| {
            f.sort_by(f64::total_cmp);
            if f.is_empty() {
                (t, a + b * t, a + b * t, a + b * t)
            } else {
                (t, a + b * t, percentile(f, 0.025), percentile(f, 0.975))
            }
        })
        .collect();
    Some(Band { points })
}

/// The mean of `values` (one per run) with a 95 % band from `resamples` bootstrap
/// resamples of the runs. Seeded: the same input gives the same band.
pub fn mean_band(values: &[f64], resamples: usize, seed: u64) -> Option<(f64, f64, f64)> {
    if values.is_empty() {
        return None;
    }
    let mean = |v: &mut dyn Iterator<Item = f64>| {
        let (sum, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
        sum / n as f64
    };
    let m = mean(&mut values.iter().copied());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| mean(&mut (0..values.len()).map(|_| values[rng.random_range(0..values.len())])))
        .collect();
    means.sort_by(f64::total_cmp);
    if means.is_empty() {
        return Some((m, m, m));
    }
    Some((m, percentile(&means, 0.025), percentile(&means, 0.975)))
}

/// Where a curve (x in the order to walk it, its value) first reaches `reference`: the x of
/// the crossing, linearly interpolated from the point before (the point itself when the one
/// before is at an infinite x, the ideal link's range), or the first x when it starts
/// there. `None` when it never does within the curve.
pub fn first_crossing(curve: &[(f64, f64)], reference: f64) -> Option<f64> {
    let k = curve.iter().position(|p| p.1 >= reference)?;
    if k == 0 {
        return Some(curve[0].0);
    }
    let ((x0, y0), (x1, y1)) = (curve[k - 1], curve[k]);
    if !x0.is_finite() {
        return Some(x1);
    }
    Some(x0 + (x1 - x0) * (reference - y0) / (y1 - y0))
}

/// Copies the finished runs of `shards` into `out/runs` (a run found in two shards must be
/// the same run; the first is kept).
pub fn merge(out: &Path, shards: &[PathBuf]) -> Result<usize, StudyError> {
    let runs = out.join("runs");
    std::fs::create_dir_all(&runs).map_err(|e| file_err(&runs, e))?;
    let mut copied = 0;
    for shard in shards {
        let from = shard.join("runs");
        let entries = std::fs::read_dir(&from).map_err(|e| file_err(&from, e))?;
        for e in entries.filter_map(Result::ok) {
            let p = e.path();
            let name = e.file_name().to_string_lossy().to_string();
            if !p.join("summary.json").is_file() || name.ends_with(".partial") {
                continue;
            }
            let to = runs.join(&name);
            if to.exists() {
                continue;
            }
            std::fs::create_dir_all(&to).map_err(|e| file_err(&to, e))?;
            for f in std::fs::read_dir(&p)
                .map_err(|e| file_err(&p, e))?
                .filter_map(Result::ok)
            {
                if f.path().is_file() {
                    std::fs::copy(f.path(), to.join(f.file_name())).map_err(|e| file_err(&f.path(), e))?;
                }
            }
            copied += 1;
        }
    }
    Ok(copied)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_matrix_is_25_fields_by_7_strategies_by_2_f_n_in_id_order() {
        let fields: Vec<u32> = (0..25).collect();
        let runs = paper_runs(&fields, &[], &PAPER_F_N).unwrap();
        assert_eq!(runs.len(), 350);
        // Every variant flies a strategy of the one list.
        for (label, strategy, _) in PAPER_VARIANTS {
            assert!(Strategy::parse(strategy).is_some(), "{label}: {strategy}");
        }
        let ids: Vec<String> = runs.iter().map(StudyRun::id).collect();
        let mut sorted = ids.clone();
        sorted.sort();
        assert_eq!(ids, sorted);
        assert!(paper_runs(&[25], &[], &[5]).is_err());
        assert!(
            paper_runs(&[0], &["zigzag".into()], &[5])
                .unwrap_err()
                .to_string()
                .contains("lawnmower")
        );
    }

    #[test]
    fn a_comms_sweep_runs_drifter_strategies_at_every_point_and_the_rest_once() {
        let labels = vec!["adaptive-drifters-b90".to_string(), "adaptive".to_string()];
        let sweep = vec![(Swept::Loss, vec![0.2, 0.6]), (Swept::Latency, vec![60.0])];
        let runs = comms_runs(&[0, 3], &labels, &[15], &sweep).unwrap();
        // Per field: drifters at ideal + 2 loss × (saf, nosaf) + 1 latency (saf), ASV alone once.
        assert_eq!(runs.len(), 2 * (1 + 4 + 1 + 1));
        let ids: Vec<String> = runs.iter().map(StudyRun::id).collect();
        assert!(
            ids.contains(&"f03-adaptive-drifters-b90-fn15-loss-0.600-nosaf".to_string()),
            "{ids:?}"
        );
        assert!(ids.contains(&"f00-adaptive-fn15-ideal".to_string()));
        assert!(!ids.iter().any(|i| i.contains("latency") && i.ends_with("nosaf")));
        let s = runs[1].scenario(&Scenario::default());
        assert!(!s.comms.links.is_empty());
        // The burst point's chain: mean burst L = 1 / p_bg and long-run loss 0.3.
        let b = LinkPoint {
            swept: Swept::Burst,
            value: 10.0,
            store_and_forward: true,
        };
        assert_eq!(b.links(), format!("burst={}/0.1/0/1", 0.3 * 0.1 / 0.7));
    }

    #[test]
    fn mean_bands_and_crossings() {
        let (m, lo, hi) = mean_band(&[1.0, 2.0, 3.0, 4.0], 1000, 1).unwrap();
        assert_eq!(m, 2.5);
        assert!(lo < m && m < hi && lo >= 1.0 && hi <= 4.0, "{lo} {hi}");
        assert_eq!(mean_band(&[2.0], 1000, 1), Some((2.0, 2.0, 2.0)));
        assert_eq!(mean_band(&[], 1000, 1), None);
        let curve = [(0.0, 0.10), (0.2, 0.12), (0.4, 0.16), (0.6, 0.20)];
        assert!((first_crossing(&curve, 0.14).unwrap() - 0.3).abs() < 1e-12);
        assert_eq!(first_crossing(&curve, 0.05), Some(0.0));
        assert_eq!(first_crossing(&curve, 0.30), None);
        // A range walked from the ideal link (infinite) down.
        let range = [(f64::INFINITY, 0.10), (800.0, 0.11), (100.0, 0.20)];
        assert_eq!(first_crossing(&range, 0.105), Some(800.0));
        assert!((first_crossing(&range, 0.155).unwrap() - 450.0).abs() < 1e-9);
    }

    #[test]
    fn shards_partition_a_study() {
        let runs = paper_runs(&[0, 1, 2], &[], &PAPER_F_N).unwrap();
        let mut all: Vec<StudyRun> = (1..=4).flat_map(|i| Shard { i, n: 4 }.select(&runs)).collect();
        all.sort_by_key(StudyRun::id);
        assert_eq!(all, runs);
        assert_eq!(Shard::parse("3/8").unwrap(), Shard { i: 3, n: 8 });
        for bad in ["0/4", "5/4", "1/0", "x", "1/2/3"] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_regression_recovers_a_line_and_its_band_narrows_with_data() {
        // y = 0.3 − 0.001 t with run-level offsets.
        let runs: Vec<Vec<(f64, f64)>> = (0..40)
            .map(|r| {
                let off = ((r * 7919) % 13) as f64 * 0.002 - 0.012;
                (0..20)
                    .map(|k| (k as f64 * 6.0, 0.3 - 0.001 * k as f64 * 6.0 + off))
                    .collect()
            })
            .collect();
        let band = bootstrap_regression(&runs, &[0.0, 60.0, 120.0], 1000, 1).unwrap();
        for &(t, mid, lo, hi) in &band.points {
            let truth = 0.3 - 0.001 * t;
            assert!((mid - truth).abs() < 0.003, "{t}: {mid}");
            assert!(lo <= mid && mid <= hi && hi - lo < 0.01, "{t}: {lo} {mid} {hi}");
        }
        let few = bootstrap_regression(&runs[..5], &[60.0], 1000, 1).unwrap();
        let (_, _, lo5, hi5) = few.points[0];
        let (_, _, lo, hi) = band.points[1];
        assert!(hi5 - lo5 > hi - lo, "{} vs {}", hi5 - lo5, hi - lo);
        assert_eq!(
            bootstrap_regression(&runs, &[60.0], 1000, 1),
            bootstrap_regression(&runs, &[60.0], 1000, 1)
        );
    }
}
