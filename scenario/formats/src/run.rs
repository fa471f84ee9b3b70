//! A finished run's folder, the one schema everyone writes and reads it through: the CLI
//! writes it, the study and `report` read it back, the system tests and `replay` compare
//! it. `summary.json` ([`Summary`]), `metrics.csv` ([`MetricsRow`]), `samples.csv`
//! ([`DeliveredRow`]), `drifters.csv` ([`DrifterRow`]), `links.csv` ([`LinkRow`]) and
//! `bus.json` ([`BusReport`]).
//!
//! Reading is strict where a silent default would lie: a missing or renamed key or
//! column is an error naming the file and the key, never a zero. Columns are found by
//! name, so a reader accepts them in any order; writers keep the order below, so the same
//! run writes the same bytes.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Deserializer, Serialize};

use crate::FormatError;
use crate::field_csv::{columns, number, open};

/// The files of a run folder.
pub const SUMMARY: &str = "summary.json";
pub const METRICS: &str = "metrics.csv";
pub const SAMPLES: &str = "samples.csv";
pub const DRIFTERS: &str = "drifters.csv";
pub const LINKS: &str = "links.csv";
pub const BUS: &str = "bus.json";
/// Written when every ASV plans on board: each planner's model over time, and the fleet's.
pub const PLANNERS: &str = "planners.csv";

/// A key whose value may be null but must be there (serde would default a missing
/// `Option` to None, which is the silent zero this schema exists to refuse).
fn present<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Option<T>, D::Error> {
    Option::<T>::deserialize(d)
}

/// summary.json: what the run was and what it reached.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Summary {
    /// The field as the scenario named it (`norkyst:7`, a file, …).
    pub field: String,
    /// in-memory, one-process, processes, …
    pub driver: String,
    /// What the run is called in a study's tables (a strategy with its B_n,
    /// `adaptive-drifters-b90`); a single run's strategy name.
    pub label: String,
    /// A comms study's point on its sweep; null outside one.
    #[serde(deserialize_with = "present")]
    pub link_sweep: Option<LinkPoint>,
    pub strategy: String,
    /// The look-ahead model (paper | variance-drop).
    pub planner: String,
    pub gamma: f64,
    pub seed: u64,
    pub f_n: u64,
    pub b_n: u64,
    pub drifters_carried: u64,
    pub gp: GpSummary,
    pub truth: TruthSummary,
    pub updates: u64,
    pub end_s: f64,
    pub final_rmse_mps: f64,
    /// Null when the mission ended before.
    #[serde(deserialize_with = "present")]
    pub rmse_at_15_min_mps: Option<f64>,
    #[serde(deserialize_with = "present")]
    pub rmse_at_30_min_mps: Option<f64>,
    #[serde(deserialize_with = "present")]
    pub rmse_at_60_min_mps: Option<f64>,
    #[serde(deserialize_with = "present")]
    pub rmse_at_120_min_mps: Option<f64>,
    /// One entry per drifter, in order of release.
    pub drifter_prediction_error_m: Vec<PredictionError>,
    pub true_speed_range_mps: [f64; 2],
    pub estimated_speed_range_mps: [f64; 2],
    pub samples: u64,
    pub gp_rows: u64,
    pub drifters_deployed: u64,
    pub asv_distance_m: f64,
    pub wall_time_s: f64,
    pub comms: CommsSummary,
}

impl Summary {
    /// The RMSE at 15, 30, 60 and 120 min, in that order.
    pub fn rmse_at(&self) -> [Option<f64>; 4] {
        [
            self.rmse_at_15_min_mps,
            self.rmse_at_30_min_mps,
            self.rmse_at_60_min_mps,
            self.rmse_at_120_min_mps,
        ]
    }
}

/// A link parameter a comms study sweeps, each from the ideal link (lossless, instant)
/// one at a time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Swept {
    /// No impairment: every curve's reference.
    Ideal,
    /// Independent loss probability per message.
    Loss,
    /// Mean burst length (messages) of Gilbert–Elliott loss at [`BURST_LONG_RUN_LOSS`].
    Burst,
    /// Fixed latency (s).
    Latency,
    /// Comms range (m), the critical range [`CRITICAL_OF_RANGE`] of it.
    Range,
}

/// The long-run loss of the burst sweep: only the burst length changes along it.
pub const BURST_LONG_RUN_LOSS: f64 = 0.3;

/// The critical range as a share of the comms range in the range sweep (uFldNodeComms's
/// defaults, 30 m of 100 m).
pub const CRITICAL_OF_RANGE: f64 = 0.3;

impl Swept {
    pub const ALL: [Swept; 4] = [Swept::Loss, Swept::Burst, Swept::Latency, Swept::Range];

    pub fn name(self) -> &'static str {
        match self {
            Swept::Ideal => "ideal",
            Swept::Loss => "loss",
            Swept::Burst => "burst",
            Swept::Latency => "latency",
            Swept::Range => "range",
        }
    }

    /// What the swept value is, for axes and tables.
    pub fn describe(self) -> &'static str {
        match self {
            Swept::Ideal => "ideal link",
            Swept::Loss => "independent loss probability",
            Swept::Burst => "mean burst length (messages), 30 % long-run loss",
            Swept::Latency => "latency (s)",
            Swept::Range => "comms range (m), critical range 0.3 of it",
        }
    }
}

/// One point of a comms sweep: a parameter's value, with or without store and forward.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkPoint {
    pub swept: Swept,
    pub value: f64,
    pub store_and_forward: bool,
}

impl LinkPoint {
    pub const IDEAL: LinkPoint = LinkPoint {
        swept: Swept::Ideal,
        value: 0.0,
        store_and_forward: true,
    };

    /// The scenario's `comms.links` for this point (docs/actors.md's key=value form).
    pub fn links(&self) -> String {
        match self.swept {
            Swept::Ideal => "ideal".into(),
            Swept::Loss => format!("loss={}", self.value),
            Swept::Burst => {
                // Mean burst length L = 1 / p(bad → good); long-run loss π = p_gb / (p_gb + p_bg).
                let p_bg = 1.0 / self.value;
                let p_gb = BURST_LONG_RUN_LOSS * p_bg / (1.0 - BURST_LONG_RUN_LOSS);
                format!("burst={p_gb}/{p_bg}/0/1")
            }
            Swept::Latency => format!("latency={}", self.value),
            Swept::Range => format!("range={}/{}", self.value, self.value * CRITICAL_OF_RANGE),
        }
    }

    /// How the point is written in a run's id: `loss-0.400-saf`, `range-200.000-nosaf`, `ideal`.
    pub fn suffix(&self) -> String {
        match self.swept {
            Swept::Ideal => "ideal".into(),
            s => format!(
                "{}-{:.3}-{}",
                s.name(),
                self.value,
                if self.store_and_forward { "saf" } else { "nosaf" }
            ),
        }
    }
}

/// The estimator's settings as the run used them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpSummary {
    /// `exact`, or `spectral: omega_l W, pad P l`.
    pub mode: String,
    pub kernel: String,
    pub kernel_variance_m2ps2: f64,
    pub length_scale_m: f64,
    pub prior_mean: String,
    pub noise_floor_mps: f64,
    pub assumed_asv_noise_mps: f64,
    pub assumed_diffusivity_m2ps: f64,
    pub assumed_gps_noise_m: f64,
    /// Null: chosen per window from the fixes' accuracy (the default).
    #[serde(deserialize_with = "present")]
    pub sample_window_s: Option<f64>,
    pub path_min_l: f64,
    pub asv_sample_noise_var: f64,
}

/// The simulated truth's noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthSummary {
    pub diffusivity_m2ps: f64,
    pub asv_noise_mps: f64,
    pub gps_noise_m: f64,
}

/// How far a drifter was from its predicted track (m; null where a track had ended).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictionError {
    pub released_s: f64,
    #[serde(deserialize_with = "present")]
    pub at_release_30_min: Option<f64>,
    #[serde(deserialize_with = "present")]
    pub at_release_60_min: Option<f64>,
    #[serde(deserialize_with = "present")]
    pub final_estimate_30_min: Option<f64>,
    #[serde(deserialize_with = "present")]
    pub final_estimate_60_min: Option<f64>,
}

/// The radio as the run saw it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommsSummary {
    /// The link model, as the mission's settings serialise it (an echo for people: the
    /// study reads [`Summary::link_sweep`]).
    pub link: serde_json::Value,
    /// `"Asv"`, or `{"Shore": {"x_m": …, "y_m": …}}`.
    pub planner_site: serde_json::Value,
    pub store_and_forward: bool,
    pub drifter_samples_made: u64,
    pub drifter_samples_received: u64,
    pub drifter_samples_unsent: u64,
    pub radio_sent: u64,
    pub radio_dropped: u64,
    /// Agents whose process died and did not come back.
    pub lost_agents: Vec<String>,
    /// Each time an agent's process was gone.
    pub outages: Vec<OutageRow>,
    /// With planners on board, what each shared: absent otherwise.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sharing: Vec<SharingRow>,
}

/// One planner on board's sharing over the run (docs/fleet.md): the samples its model
/// ended with, the other planners' increments it added and the repeats it dropped, its own
/// increments sent as statistics rather than samples, and its final statistics' digest
/// (hex; equal digests: the same samples' statistics, bit for bit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SharingRow {
    pub planner: u32,
    pub samples: u64,
    pub increments_added: u64,
    pub increments_repeated: u64,
    pub increments_as_statistics: u64,
    #[serde(deserialize_with = "present")]
    pub statistics_digest: Option<String>,
}

/// An agent's process gone from `lost_s` until `back_s` (null: never came back), `gone_s`
/// in all.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutageRow {
    pub agent: String,
    pub lost_s: f64,
    #[serde(deserialize_with = "present")]
    pub back_s: Option<f64>,
    pub gone_s: f64,
}

/// bus.json (and a process's bus-ROLE.json): the traffic an endpoint carried and what it
/// refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusReport {
    pub envelopes: u64,
    pub puts: u64,
    pub bytes: u64,
    /// Frames the reliability layer sent again (a probe's answer), and their bytes.
    pub frames_again: u64,
    pub bytes_again: u64,
    pub probes: u64,
    pub acks: u64,
    pub wall_s: f64,
    pub envelopes_per_s: f64,
    /// The clock's steps under lockstep; null under the realtime clock and for an agent.
    #[serde(deserialize_with = "present")]
    pub lockstep_steps: Option<u64>,
    /// The largest put (bytes): how far below the frame cap the run's messages stay
    /// (absent from reports written before it was kept: 0).
    #[serde(default)]
    pub largest_put_bytes: u64,
    /// Realtime: how far behind wall × speed the agent's steps ran (mission seconds),
    /// mean and largest; null under lockstep.
    #[serde(default)]
    pub lateness_mean_s: Option<f64>,
    #[serde(default)]
    pub lateness_max_s: Option<f64>,
    pub refused: Vec<RefusedRow>,
}

/// Messages one receiver refused from one sender, of one kind.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefusedRow {
    pub receiver: String,
    pub sender: String,
    pub kind: String,
    pub count: u64,
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), FormatError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| FormatError::content(path, e.to_string()))?;
    std::fs::write(path, text + "\n").map_err(|e| FormatError::io(path, e))
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, FormatError> {
    let text = std::fs::read_to_string(path).map_err(|e| FormatError::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| FormatError::content(path, e.to_string()))
}

pub fn write_summary(path: &Path, s: &Summary) -> Result<(), FormatError> {
    write_json(path, s)
}

pub fn read_summary(path: &Path) -> Result<Summary, FormatError> {
    read_json(path)
}

pub fn write_bus(path: &Path, b: &BusReport) -> Result<(), FormatError> {
    write_json(path, b)
}

pub fn read_bus(path: &Path) -> Result<BusReport, FormatError> {
    read_json(path)
}

/// A CSV file being written: every error names it.
struct CsvOut {
    path: std::path::PathBuf,
    w: std::io::BufWriter<std::fs::File>,
}

impl CsvOut {
    fn create(path: &Path, header: &str) -> Result<CsvOut, FormatError> {
        let f = std::fs::File::create(path).map_err(|e| FormatError::io(path, e))?;
        let mut out = CsvOut {
            path: path.to_path_buf(),
            w: std::io::BufWriter::new(f),
        };
        out.line(header)?;
        Ok(out)
    }

    fn line(&mut self, text: &str) -> Result<(), FormatError> {
        writeln!(self.w, "{text}").map_err(|e| FormatError::io(&self.path, e))
    }

    fn finish(mut self) -> Result<(), FormatError> {
        self.w.flush().map_err(|e| FormatError::io(&self.path, e))
    }
}

/// A CSV file's rows with its columns found by name: `get(row, "name")` is that cell.
struct CsvIn {
    path: std::path::PathBuf,
    header: csv::StringRecord,
    rows: Vec<(u64, csv::StringRecord)>,
}

impl CsvIn {
    fn read(path: &Path) -> Result<CsvIn, FormatError> {
        let mut rdr = open(path)?;
        let header = rdr.headers().map_err(|e| FormatError::csv(path, e))?.clone();
        let mut rows = Vec::new();
        for rec in rdr.records() {
            let rec = rec.map_err(|e| FormatError::csv(path, e))?;
            rows.push((rec.position().map_or(0, |p| p.line()), rec));
        }
        Ok(CsvIn {
            path: path.to_path_buf(),
            header,
            rows,
        })
    }

    /// The columns `names`, in that order; an error names the first one missing.
    fn columns(&self, names: &[&str]) -> Result<Vec<usize>, FormatError> {
        columns(&self.path, &self.header, names)
    }

    fn text<'a>(&self, rec: &'a csv::StringRecord, c: usize) -> &'a str {
        rec.get(c).unwrap_or("")
    }

    fn f64(&self, line: u64, rec: &csv::StringRecord, c: usize) -> Result<f64, FormatError> {
        number(&self.path, line, &self.header[c], self.text(rec, c))
    }

    /// An empty cell is None.
    fn opt_f64(&self, line: u64, rec: &csv::StringRecord, c: usize) -> Result<Option<f64>, FormatError> {
        match self.text(rec, c) {
            "" => Ok(None),
            _ => self.f64(line, rec, c).map(Some),
        }
    }

    fn u64(&self, line: u64, rec: &csv::StringRecord, c: usize) -> Result<u64, FormatError> {
        let t = self.text(rec, c);
        t.parse().map_err(|_| {
            FormatError::line(
                &self.path,
                line,
                format!("`{}` = {t:?}: expected a whole number ≥ 0", &self.header[c]),
            )
        })
    }

    fn u32(&self, line: u64, rec: &csv::StringRecord, c: usize) -> Result<u32, FormatError> {
        let n = self.u64(line, rec, c)?;
        u32::try_from(n).map_err(|_| {
            FormatError::line(
                &self.path,
                line,
                format!("`{}` = {n}: expected an id below 2^32", &self.header[c]),
            )
        })
    }

    fn bool(&self, line: u64, rec: &csv::StringRecord, c: usize) -> Result<bool, FormatError> {
        match self.text(rec, c) {
            "true" => Ok(true),
            "false" => Ok(false),
            t => Err(FormatError::line(
                &self.path,
                line,
                format!("`{}` = {t:?}: expected true or false", &self.header[c]),
            )),
        }
    }
}

/// One row of metrics.csv: the state at one assimilation update.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsRow {
    pub t_s: f64,
    pub rmse_mps: f64,
    pub rmse_u_mps: f64,
    pub rmse_v_mps: f64,
    pub rmse_speed_mps: f64,
    pub samples: u64,
    pub gp_rows: u64,
    pub drifters_deployed: u64,
    pub drifters_active: u64,
    pub asv_distance_m: f64,
    /// What the planner chose at this update (the leg it starts).
    pub decision: String,
    /// Wall time of each stage of the update (s); None where a stage did not run (an empty
    /// cell, not a zero). These are the only columns that differ between runs of one seed.
    pub assimilate_s: f64,
    pub reward_s: Option<f64>,
    pub proposals_s: Option<f64>,
    pub decision_s: Option<f64>,
}

const METRICS_COLUMNS: [&str; 15] = [
    "t_s",
    "rmse_mps",
    "rmse_u_mps",
    "rmse_v_mps",
    "rmse_speed_mps",
    "samples",
    "gp_rows",
    "drifters_deployed",
    "drifters_active",
    "asv_distance_m",
    "decision",
    "assimilate_s",
    "reward_s",
    "proposals_s",
    "decision_s",
];

/// The metrics.csv columns that the seed determines (all but the stage wall times).
pub const METRICS_DETERMINISTIC: usize = 11;

pub fn write_metrics(path: &Path, rows: &[MetricsRow]) -> Result<(), FormatError> {
    let mut w = CsvOut::create(path, &METRICS_COLUMNS.join(","))?;
    let secs = |x: Option<f64>| x.map_or(String::new(), |s| format!("{s:.6}"));
    for u in rows {
        w.line(&format!(
            "{:.1},{:.6},{:.6},{:.6},{:.6},{},{},{},{},{:.1},{},{:.6},{},{},{}",
            u.t_s,
            u.rmse_mps,
            u.rmse_u_mps,
            u.rmse_v_mps,
            u.rmse_speed_mps,
            u.samples,
            u.gp_rows,
            u.drifters_deployed,
            u.drifters_active,
            u.asv_distance_m,
            u.decision,
            u.assimilate_s,
            secs(u.reward_s),
            secs(u.proposals_s),
            secs(u.decision_s)
        ))?;
    }
    w.finish()
}

pub fn read_metrics(path: &Path) -> Result<Vec<MetricsRow>, FormatError> {
    let f = CsvIn::read(path)?;
    let c = f.columns(&METRICS_COLUMNS)?;
    f.rows
        .iter()
        .map(|(l, r)| {
            let l = *l;
            Ok(MetricsRow {
                t_s: f.f64(l, r, c[0])?,
                rmse_mps: f.f64(l, r, c[1])?,
                rmse_u_mps: f.f64(l, r, c[2])?,
                rmse_v_mps: f.f64(l, r, c[3])?,
                rmse_speed_mps: f.f64(l, r, c[4])?,
                samples: f.u64(l, r, c[5])?,
                gp_rows: f.u64(l, r, c[6])?,
                drifters_deployed: f.u64(l, r, c[7])?,
                drifters_active: f.u64(l, r, c[8])?,
                asv_distance_m: f.f64(l, r, c[9])?,
                decision: f.text(r, c[10]).to_string(),
                assimilate_s: f.f64(l, r, c[11])?,
                reward_s: f.opt_f64(l, r, c[12])?,
                proposals_s: f.opt_f64(l, r, c[13])?,
                decision_s: f.opt_f64(l, r, c[14])?,
            })
        })
        .collect()
}

/// Who made a delivered sample: `asv` (ASV 0), `asvK` (ASV K ≥ 1 of a fleet), or
/// `drifterN` (drifter id N). ASV 0 keeps the one-vehicle name, so a one-ASV run's
/// samples.csv reads as it always has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SourceName {
    Asv(usize),
    Drifter(usize),
}

impl std::fmt::Display for SourceName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SourceName::Asv(0) => write!(f, "asv"),
            SourceName::Asv(k) => write!(f, "asv{k}"),
            SourceName::Drifter(n) => write!(f, "drifter{n}"),
        }
    }
}

impl SourceName {
    fn parse(text: &str) -> Option<SourceName> {
        match text {
            "asv" => Some(SourceName::Asv(0)),
            t => match t.strip_prefix("asv") {
                Some(k) => k.parse().ok().filter(|&k| k > 0).map(SourceName::Asv),
                None => t.strip_prefix("drifter")?.parse().ok().map(SourceName::Drifter),
            },
        }
    }
}

/// One row of samples.csv: a sample as it reached the planner, in the layout `assimilate`
/// reads (`formats::samples_csv`), with when and from whom it came.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeliveredRow {
    pub t_s: f64,
    pub source: SourceName,
    pub x_m: f64,
    pub y_m: f64,
    pub u_mps: f64,
    pub v_mps: f64,
    pub noise_var: f64,
    pub dt_s: f64,
}

const SAMPLES_COLUMNS: [&str; 8] = ["t_s", "source", "x_m", "y_m", "u_mps", "v_mps", "noise_var", "dt_s"];

pub fn write_samples(path: &Path, rows: &[DeliveredRow]) -> Result<(), FormatError> {
    let mut w = CsvOut::create(path, &SAMPLES_COLUMNS.join(","))?;
    for d in rows {
        w.line(&format!(
            "{:.3},{},{},{},{},{},{:e},{}",
            d.t_s, d.source, d.x_m, d.y_m, d.u_mps, d.v_mps, d.noise_var, d.dt_s
        ))?;
    }
    w.finish()
}

pub fn read_samples(path: &Path) -> Result<Vec<DeliveredRow>, FormatError> {
    let f = CsvIn::read(path)?;
    let c = f.columns(&SAMPLES_COLUMNS)?;
    f.rows
        .iter()
        .map(|(l, r)| {
            let l = *l;
            let source = f.text(r, c[1]);
            Ok(DeliveredRow {
                t_s: f.f64(l, r, c[0])?,
                source: SourceName::parse(source).ok_or_else(|| {
                    FormatError::line(
                        &f.path,
                        l,
                        format!("`source` = {source:?}: expected asv, asvK or drifterN"),
                    )
                })?,
                x_m: f.f64(l, r, c[2])?,
                y_m: f.f64(l, r, c[3])?,
                u_mps: f.f64(l, r, c[4])?,
                v_mps: f.f64(l, r, c[5])?,
                noise_var: f.f64(l, r, c[6])?,
                dt_s: f.f64(l, r, c[7])?,
            })
        })
        .collect()
}

/// One row of drifters.csv: what became of a drifter's samples.
#[derive(Debug, Clone, PartialEq)]
pub struct DrifterRow {
    pub drifter: u32,
    /// None for a drifter never released.
    pub released_s: Option<f64>,
    pub made: u64,
    pub received: u64,
    pub unsent: u64,
    pub overflowed: u64,
    /// Its process died and did not come back.
    pub lost: bool,
    /// A real drifter's refused fixes by class (written `future:2;malformed:1`).
    pub fixes_rejected: Vec<(String, u64)>,
}

const DRIFTERS_COLUMNS: [&str; 8] = [
    "drifter",
    "released_s",
    "made",
    "received",
    "unsent",
    "overflowed",
    "lost",
    "fixes_rejected",
];

pub fn write_drifters(path: &Path, rows: &[DrifterRow]) -> Result<(), FormatError> {
    let mut w = CsvOut::create(path, &DRIFTERS_COLUMNS.join(","))?;
    for d in rows {
        let released = d.released_s.map_or(String::new(), |t| format!("{t:.1}"));
        let rejected: Vec<String> = d.fixes_rejected.iter().map(|(k, n)| format!("{k}:{n}")).collect();
        w.line(&format!(
            "{},{released},{},{},{},{},{},{}",
            d.drifter,
            d.made,
            d.received,
            d.unsent,
            d.overflowed,
            d.lost,
            rejected.join(";")
        ))?;
    }
    w.finish()
}

pub fn read_drifters(path: &Path) -> Result<Vec<DrifterRow>, FormatError> {
    let f = CsvIn::read(path)?;
    let c = f.columns(&DRIFTERS_COLUMNS)?;
    f.rows
        .iter()
        .map(|(l, r)| {
            let l = *l;
            let rejected = f.text(r, c[7]);
            let fixes_rejected = rejected
                .split(';')
                .filter(|p| !p.is_empty())
                .map(|p| {
                    p.split_once(':')
                        .and_then(|(k, n)| Some((k.to_string(), n.parse().ok()?)))
                        .ok_or_else(|| {
                            FormatError::line(
                                &f.path,
                                l,
                                format!("`fixes_rejected` = {rejected:?}: expected class:count;…"),
                            )
                        })
                })
                .collect::<Result<_, _>>()?;
            Ok(DrifterRow {
                drifter: f.u32(l, r, c[0])?,
                released_s: f.opt_f64(l, r, c[1])?,
                made: f.u64(l, r, c[2])?,
                received: f.u64(l, r, c[3])?,
                unsent: f.u64(l, r, c[4])?,
                overflowed: f.u64(l, r, c[5])?,
                lost: f.bool(l, r, c[6])?,
                fixes_rejected,
            })
        })
        .collect()
}

/// One row of links.csv: a directed radio link's counters.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkRow {
    pub from: String,
    pub to: String,
    pub sent: u64,
    pub delivered: u64,
    pub dropped_loss: u64,
    pub dropped_burst: u64,
    pub dropped_range: u64,
    /// Delivered messages per delay bin: ≤ each of the table's bins, then > the last.
    pub delay_histogram: Vec<u64>,
    pub longest_silence_s: f64,
}

/// One row of planners.csv: a model's estimate at one update, scored against the truth.
/// `model` is a planner's index (`0`, `1`, …) or `fleet`: every sample any planner had by
/// then, in one model (what perfect links would give each).
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerRow {
    pub t_s: f64,
    pub model: String,
    pub rmse_mps: f64,
    pub samples: u64,
}

const PLANNERS_COLUMNS: [&str; 4] = ["t_s", "model", "rmse_mps", "samples"];

pub fn write_planners(path: &Path, rows: &[PlannerRow]) -> Result<(), FormatError> {
    let mut w = CsvOut::create(path, &PLANNERS_COLUMNS.join(","))?;
    for r in rows {
        w.line(&format!("{:.3},{},{},{}", r.t_s, r.model, r.rmse_mps, r.samples))?;
    }
    w.finish()
}

pub fn read_planners(path: &Path) -> Result<Vec<PlannerRow>, FormatError> {
    let f = CsvIn::read(path)?;
    let c = f.columns(&PLANNERS_COLUMNS)?;
    f.rows
        .iter()
        .map(|(l, r)| {
            Ok(PlannerRow {
                t_s: f.f64(*l, r, c[0])?,
                model: f.text(r, c[1]).to_string(),
                rmse_mps: f.f64(*l, r, c[2])?,
                samples: f.u64(*l, r, c[3])?,
            })
        })
        .collect()
}

/// links.csv: its delay bins (s) and its rows.
#[derive(Debug, Clone, PartialEq)]
pub struct LinksTable {
    pub delay_bins_s: Vec<f64>,
    pub rows: Vec<LinkRow>,
}

/// links.csv's delay histogram columns for `bins` (s).
pub fn delay_columns(bins: &[f64]) -> Vec<String> {
    bins.iter()
        .map(|b| format!("delay_le_{b}s"))
        .chain(bins.last().map(|b| format!("delay_gt_{b}s")))
        .collect()
}

pub fn write_links(path: &Path, t: &LinksTable) -> Result<(), FormatError> {
    let mut w = CsvOut::create(
        path,
        &format!(
            "from,to,sent,delivered,dropped_loss,dropped_burst,dropped_range,{},longest_silence_s",
            delay_columns(&t.delay_bins_s).join(",")
        ),
    )?;
    for l in &t.rows {
        let h: Vec<String> = l.delay_histogram.iter().map(|n| n.to_string()).collect();
        w.line(&format!(
            "{},{},{},{},{},{},{},{},{:.3}",
            l.from,
            l.to,
            l.sent,
            l.delivered,
            l.dropped_loss,
            l.dropped_burst,
            l.dropped_range,
            h.join(","),
            l.longest_silence_s
        ))?;
    }
    w.finish()
}

pub fn read_links(path: &Path) -> Result<LinksTable, FormatError> {
    let f = CsvIn::read(path)?;
    let c = f.columns(&[
        "from",
        "to",
        "sent",
        "delivered",
        "dropped_loss",
        "dropped_burst",
        "dropped_range",
        "longest_silence_s",
    ])?;
    // The bins are the header's own: `delay_le_{b}s` columns in order.
    let mut delay_bins_s = Vec::new();
    for h in f.header.iter() {
        if let Some(b) = h.strip_prefix("delay_le_").and_then(|r| r.strip_suffix('s')) {
            delay_bins_s.push(
                b.parse().map_err(|_| {
                    FormatError::content(&f.path, format!("column `{h}`: expected delay_le_{{seconds}}s"))
                })?,
            );
        }
    }
    let names = delay_columns(&delay_bins_s);
    let bins = f.columns(&names.iter().map(String::as_str).collect::<Vec<_>>())?;
    let rows = f
        .rows
        .iter()
        .map(|(l, r)| {
            let l = *l;
            Ok(LinkRow {
                from: f.text(r, c[0]).to_string(),
                to: f.text(r, c[1]).to_string(),
                sent: f.u64(l, r, c[2])?,
                delivered: f.u64(l, r, c[3])?,
                dropped_loss: f.u64(l, r, c[4])?,
                dropped_burst: f.u64(l, r, c[5])?,
                dropped_range: f.u64(l, r, c[6])?,
                delay_histogram: bins.iter().map(|&b| f.u64(l, r, b)).collect::<Result<_, _>>()?,
                longest_silence_s: f.f64(l, r, c[7])?,
            })
        })
        .collect::<Result<_, FormatError>>()?;
    Ok(LinksTable { delay_bins_s, rows })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary() -> Summary {
        Summary {
            field: "norkyst:7".into(),
            driver: "in-memory".into(),
            label: "adaptive-drifters-b90".into(),
            link_sweep: Some(LinkPoint {
                swept: Swept::Loss,
                value: 0.4,
                store_and_forward: true,
            }),
            strategy: "adaptive-drifters".into(),
            planner: "paper".into(),
            gamma: 0.95,
            seed: 7,
            f_n: 5,
            b_n: 90,
            drifters_carried: 5,
            gp: GpSummary {
                mode: "exact".into(),
                kernel: "squared-exponential".into(),
                kernel_variance_m2ps2: 0.04,
                length_scale_m: 800.0,
                prior_mean: "zero".into(),
                noise_floor_mps: 0.01,
                assumed_asv_noise_mps: 0.05,
                assumed_diffusivity_m2ps: 0.1,
                assumed_gps_noise_m: 3.0,
                sample_window_s: Some(60.0),
                path_min_l: 0.1,
                asv_sample_noise_var: 0.0026,
            },
            truth: TruthSummary {
                diffusivity_m2ps: 0.1,
                asv_noise_mps: 0.05,
                gps_noise_m: 3.0,
            },
            updates: 24,
            end_s: 7200.0,
            final_rmse_mps: 0.1,
            rmse_at_15_min_mps: Some(0.3),
            rmse_at_30_min_mps: Some(0.2),
            rmse_at_60_min_mps: None,
            rmse_at_120_min_mps: None,
            drifter_prediction_error_m: vec![PredictionError {
                released_s: 300.0,
                at_release_30_min: Some(120.0),
                at_release_60_min: None,
                final_estimate_30_min: Some(20.0),
                final_estimate_60_min: None,
            }],
            true_speed_range_mps: [0.0, 1.0],
            estimated_speed_range_mps: [0.0, 0.9],
            samples: 3000,
            gp_rows: 6000,
            drifters_deployed: 5,
            asv_distance_m: 12_000.0,
            wall_time_s: 3.2,
            comms: CommsSummary {
                link: serde_json::json!({"latency_s": 0.0}),
                planner_site: serde_json::json!("Asv"),
                store_and_forward: true,
                drifter_samples_made: 10,
                drifter_samples_received: 9,
                drifter_samples_unsent: 1,
                radio_sent: 10,
                radio_dropped: 1,
                lost_agents: vec![],
                outages: vec![OutageRow {
                    agent: "planner".into(),
                    lost_s: 100.0,
                    back_s: None,
                    gone_s: 7100.0,
                }],
                sharing: vec![SharingRow {
                    planner: 1,
                    samples: 3000,
                    increments_added: 12,
                    increments_repeated: 3,
                    increments_as_statistics: 1,
                    statistics_digest: Some("00ff".into()),
                }],
            },
        }
    }

    #[test]
    fn a_summary_reads_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(SUMMARY);
        write_summary(&p, &summary()).unwrap();
        assert_eq!(read_summary(&p).unwrap(), summary());
    }

    /// The study's tables come from these keys: a key gone or renamed must stop the study
    /// with its name, not put a zero in every table.
    #[test]
    fn a_missing_or_renamed_key_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(SUMMARY);
        let full = serde_json::to_value(summary()).unwrap();
        for key in ["rmse_at_15_min_mps", "samples", "label", "link_sweep"] {
            let mut v = full.clone();
            v.as_object_mut().unwrap().remove(key);
            std::fs::write(&p, v.to_string()).unwrap();
            let e = read_summary(&p).unwrap_err().to_string();
            assert!(
                e.contains("summary.json") && e.contains(&format!("missing field `{key}`")),
                "{e}"
            );
        }
        let mut v = full.clone();
        let m = v["comms"].as_object_mut().unwrap();
        let x = m.remove("drifter_samples_received").unwrap();
        m.insert("drifter_samples_recv".into(), x);
        std::fs::write(&p, v.to_string()).unwrap();
        let e = read_summary(&p).unwrap_err().to_string();
        assert!(e.contains("summary.json") && e.contains("drifter_samples_recv"), "{e}");
    }

    fn metrics() -> Vec<MetricsRow> {
        vec![MetricsRow {
            t_s: 300.0,
            rmse_mps: 0.25,
            rmse_u_mps: 0.2,
            rmse_v_mps: 0.15,
            rmse_speed_mps: 0.1,
            samples: 30,
            gp_rows: 60,
            drifters_deployed: 1,
            drifters_active: 1,
            asv_distance_m: 450.0,
            decision: "deploy".into(),
            assimilate_s: 0.01,
            reward_s: None,
            proposals_s: Some(0.002),
            decision_s: None,
        }]
    }

    #[test]
    fn every_table_reads_back_as_written() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(METRICS);
        write_metrics(&p, &metrics()).unwrap();
        assert_eq!(read_metrics(&p).unwrap(), metrics());
        let samples = vec![
            DeliveredRow {
                t_s: 12.5,
                source: SourceName::Asv(0),
                x_m: 1.5,
                y_m: 2.0,
                u_mps: 0.1,
                v_mps: -0.2,
                noise_var: 2.5e-3,
                dt_s: 0.0,
            },
            DeliveredRow {
                source: SourceName::Drifter(3),
                dt_s: 60.0,
                ..DeliveredRow {
                    t_s: 70.0,
                    source: SourceName::Asv(0),
                    x_m: 3.0,
                    y_m: 4.0,
                    u_mps: 0.3,
                    v_mps: 0.4,
                    noise_var: 1e-4,
                    dt_s: 0.0,
                }
            },
        ];
        let p = dir.path().join(SAMPLES);
        write_samples(&p, &samples).unwrap();
        assert_eq!(read_samples(&p).unwrap(), samples);
        let drifters = vec![
            DrifterRow {
                drifter: 0,
                released_s: Some(300.0),
                made: 10,
                received: 9,
                unsent: 1,
                overflowed: 0,
                lost: false,
                fixes_rejected: vec![],
            },
            DrifterRow {
                drifter: 1000,
                released_s: None,
                made: 0,
                received: 0,
                unsent: 0,
                overflowed: 0,
                lost: true,
                fixes_rejected: vec![("future".into(), 2), ("malformed".into(), 1)],
            },
        ];
        let p = dir.path().join(DRIFTERS);
        write_drifters(&p, &drifters).unwrap();
        assert_eq!(read_drifters(&p).unwrap(), drifters);
        let links = LinksTable {
            delay_bins_s: vec![0.0, 0.1, 10.0],
            rows: vec![LinkRow {
                from: "drifter/0".into(),
                to: "planner".into(),
                sent: 10,
                delivered: 8,
                dropped_loss: 1,
                dropped_burst: 1,
                dropped_range: 0,
                delay_histogram: vec![5, 2, 1, 0],
                longest_silence_s: 61.5,
            }],
        };
        let p = dir.path().join(LINKS);
        write_links(&p, &links).unwrap();
        assert_eq!(read_links(&p).unwrap(), links);
        let bus = BusReport {
            envelopes: 5,
            puts: 6,
            bytes: 700,
            frames_again: 1,
            bytes_again: 100,
            probes: 1,
            acks: 3,
            wall_s: 1.5,
            envelopes_per_s: 3.3,
            lockstep_steps: None,
            largest_put_bytes: 300,
            lateness_mean_s: Some(0.004),
            lateness_max_s: Some(0.02),
            refused: vec![RefusedRow {
                receiver: "planner".into(),
                sender: "drifter/9".into(),
                kind: "Fix".into(),
                count: 2,
            }],
        };
        let p = dir.path().join(BUS);
        write_bus(&p, &bus).unwrap();
        assert_eq!(read_bus(&p).unwrap(), bus);
    }

    #[test]
    fn a_missing_or_renamed_column_is_an_error_naming_file_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(METRICS);
        write_metrics(&p, &metrics()).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        std::fs::write(&p, text.replacen("drifters_deployed", "drifters_dropped", 1)).unwrap();
        let e = read_metrics(&p).unwrap_err().to_string();
        assert!(
            e.contains("metrics.csv") && e.contains("no column `drifters_deployed`"),
            "{e}"
        );
        std::fs::write(&p, text.replacen("300.0,0.250000", "300.0,", 1)).unwrap();
        let e = read_metrics(&p).unwrap_err().to_string();
        assert!(e.contains("metrics.csv, line 2"), "{e}");
        let p = dir.path().join(DRIFTERS);
        std::fs::write(
            &p,
            "drifter,released_s,made,received,unsent,lost,fixes_rejected\n0,1.0,1,1,0,false,\n",
        )
        .unwrap();
        let e = read_drifters(&p).unwrap_err().to_string();
        assert!(
            e.contains("drifters.csv") && e.contains("no column `overflowed`"),
            "{e}"
        );
    }
}
