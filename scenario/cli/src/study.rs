//! `driftfleet study paper|merge` and `driftfleet report`: the paper's experiment over the
//! embedded fields, sharded and resumable, and its tables and figures rebuilt from a study
//! folder alone (the layout is `driftfleet_study`'s).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use driftfleet_figures::BandSeries;
use driftfleet_scenario::Scenario;
use driftfleet_study::{PAPER_F_N, Shard, StudyRun};
use indicatif::{ProgressBar, ProgressStyle};

use crate::flags::by_flag;
use crate::load_scenario_field;
use crate::results::{Figures, write_run};
use crate::settings::{SettingsArgs, mission_config};
use driftfleet_session::RunTag;

#[derive(Subcommand)]
pub enum StudyCommand {
    /// The paper's experiment: the 25 embedded NorKyst fields × lawnmower, adaptive,
    /// adaptive + drifters (B_n 30, 90, 150), random deployment and deploy at start ×
    /// F_n 5 and 15, each mission the base scenario with those changed.
    Paper(PaperArgs),
    /// What communication loss does to a survey: the drifter strategies over the embedded
    /// fields with each link parameter swept from the ideal link, one at a time (loss,
    /// burst length, latency, comms range), with and without store and forward, against
    /// the ASV alone. Outputs in the study format, with figures of RMSE at 30 and 120 min
    /// and of samples lost against each parameter, and the threshold per strategy beyond
    /// which drifters stop paying off.
    Comms(CommsArgs),
    /// What a fleet buys (docs/fleet.md): the embedded fields × ASVs (1, 2, 4) × drifters
    /// in all (0, 5, 20, 100, dropped at the start) × the link between vehicles (ideal, 30 %
    /// loss, 30 % in bursts of 10) × planning (one planner for the fleet, or one on board
    /// each ASV), at the base scenario's mission time. Outputs in the study format, with a
    /// table of RMSE per configuration, a figure of RMSE against drifters per fleet, and
    /// where adding a vehicle stops paying off.
    Fleet(FleetArgs),
    /// Combine the folders of shards (or of interrupted studies) into one study folder,
    /// whose tables and figures are those of the whole study run at once.
    Merge {
        /// The combined study folder.
        #[arg(long)]
        out: PathBuf,
        /// The study folders to combine.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
    },
}

#[derive(Args)]
pub struct PaperArgs {
    /// Fields to run: comma-separated numbers and ranges, e.g. 0,3,10-14 [default: 0-24].
    #[arg(long)]
    fields: Option<String>,
    /// Strategies to run, by label (lawnmower, adaptive, adaptive-drifters-b30,
    /// adaptive-drifters-b90, adaptive-drifters-b150, random-drifters, drifters-at-start)
    /// [default: all].
    #[arg(long)]
    strategies: Option<String>,
    /// F_n values, e.g. 5,15 [default: 5,15].
    #[arg(long = "fn")]
    f_n: Option<String>,
    /// A subset to try things: fields 0 and 12, F_n 15 (14 missions).
    #[arg(long)]
    quick: bool,
    #[command(flatten)]
    how: HowArgs,
    /// The study folder: runs/ and the tables and figures.
    #[arg(long, default_value = "runs/study-paper")]
    out: PathBuf,
}

#[derive(Args)]
pub struct CommsArgs {
    /// Fields to run, e.g. 0,8,16 or 0-4 [default: 0,8,16].
    #[arg(long)]
    fields: Option<String>,
    /// Strategies, by label as in `study paper`; those with drifters are swept, those
    /// without run once as the reference [default: adaptive-drifters-b90,adaptive].
    #[arg(long)]
    strategies: Option<String>,
    /// F_n values [default: 15].
    #[arg(long = "fn")]
    f_n: Option<String>,
    /// Independent loss probabilities to sweep, or `none` [default: 0.2,0.4,0.6,0.8].
    #[arg(long)]
    loss: Option<String>,
    /// Mean burst lengths (messages) of Gilbert–Elliott loss at 30 % long-run loss, or
    /// `none` [default: 2,10,50].
    #[arg(long)]
    burst: Option<String>,
    /// Latencies (s), or `none` [default: 10,60,300].
    #[arg(long)]
    latency: Option<String>,
    /// Comms ranges (m; the critical range 0.3 of each), or `none` [default: 100,200,400,800].
    #[arg(long)]
    range: Option<String>,
    /// A subset to try things: field 0, one value of each parameter (loss 0.6, burst 10,
    /// latency 60, range 200).
    #[arg(long)]
    quick: bool,
    #[command(flatten)]
    how: HowArgs,
    /// The study folder: runs/ and the tables and figures.
    #[arg(long, default_value = "runs/study-comms")]
    out: PathBuf,
}

#[derive(Args)]
pub struct FleetArgs {
    /// Fields to run, e.g. 0,8,16 or 0-4 [default: 0,8,16].
    #[arg(long)]
    fields: Option<String>,
    /// ASV counts [default: 1,2,4].
    #[arg(long)]
    asvs: Option<String>,
    /// Drifters in the whole fleet [default: 0,5,20,100].
    #[arg(long)]
    drifters: Option<String>,
    /// Links between vehicles: ideal, loss30, bursts10 [default: all three].
    #[arg(long)]
    vehicle_links: Option<String>,
    /// Planning: fleet, on-board [default: both].
    #[arg(long)]
    planning: Option<String>,
    /// A subset to try things: field 0, 1 and 2 ASVs, 0 and 20 drifters, ideal and
    /// bursts10 (10 missions).
    #[arg(long)]
    quick: bool,
    #[command(flatten)]
    how: HowArgs,
    /// The study folder: runs/ and the tables and figures.
    #[arg(long, default_value = "runs/study-fleet")]
    out: PathBuf,
}

/// How a study runs, whatever its matrix.
#[derive(Args)]
pub struct HowArgs {
    /// Run only shard i of n (1-based): every n-th run of the study from the i-th, so
    /// that n machines (a Slurm array, a Kubernetes indexed job) share it.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// Missions at once [default: the machine's cores].
    #[arg(long)]
    jobs: Option<usize>,
    /// memory (the in-memory driver) or zenoh (every mission over the bus in this process;
    /// the same numbers, slower).
    #[arg(long, default_value = "memory")]
    driver: String,
    /// Also draw every figure of this run (e.g. f00-adaptive-drifters-b90-fn15): the
    /// paper's decision-state and final-state figures (3 and 4).
    #[arg(long, value_name = "RUN")]
    figures_for: Option<String>,
    /// The base scenario (its field, strategy, F_n and B_n are the study's) [default: the
    /// paper's default].
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
}

/// `0,3,10-14` → [0, 3, 10, 11, 12, 13, 14].
fn numbers(flag: &str, text: &str) -> anyhow::Result<Vec<u64>> {
    let mut out = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let bad = || anyhow::anyhow!("{flag} {text:?}: `{part}` is not a number or a range a-b");
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (u64, u64) = (
                    a.trim().parse().map_err(|_| bad())?,
                    b.trim().parse().map_err(|_| bad())?,
                );
                if a > b || b - a > 1000 {
                    return Err(bad());
                }
                out.extend(a..=b);
            }
            None => out.push(part.parse().map_err(|_| bad())?),
        }
    }
    if out.is_empty() {
        bail!("{flag} {text:?}: expected at least one value");
    }
    Ok(out)
}

pub fn run(c: StudyCommand) -> anyhow::Result<()> {
    match c {
        StudyCommand::Paper(a) => paper(a),
        StudyCommand::Comms(a) => comms(a),
        StudyCommand::Fleet(a) => fleet(a),
        StudyCommand::Merge { out, dirs } => {
            let n = driftfleet_study::merge(&out, &dirs)?;
            println!("merged {n} runs into {}", out.display());
            report(&out)
        }
    }
}

fn base_scenario(how: &HowArgs) -> anyhow::Result<Scenario> {
    Ok(match &how.scenario {
        Some(p) => SettingsArgs::file(p.clone()).scenario()?,
        None => Scenario::default(),
    })
}

fn fields_flag(text: &Option<String>, default: Vec<u32>) -> anyhow::Result<Vec<u32>> {
    Ok(match text {
        Some(t) => numbers("--fields", t)?
            .into_iter()
            .map(|x| x.min(u32::MAX as u64) as u32)
            .collect(),
        None => default,
    })
}

fn f_n_flag(text: &Option<String>, default: Vec<usize>) -> anyhow::Result<Vec<usize>> {
    Ok(match text {
        Some(t) => numbers("--fn", t)?.into_iter().map(|x| x as usize).collect(),
        None => default,
    })
}

fn labels_flag(text: &Option<String>) -> Vec<String> {
    text.as_deref()
        .map(|t| {
            t.split(',')
                .map(|s| s.trim().to_string())
                .filter(|s| !s.is_empty())
                .collect()
        })
        .unwrap_or_default()
}

fn paper(a: PaperArgs) -> anyhow::Result<()> {
    let base = base_scenario(&a.how)?;
    let (fields, f_ns) = if a.quick {
        (vec![0, 12], vec![15])
    } else {
        ((0..25).collect(), PAPER_F_N.to_vec())
    };
    let fields = fields_flag(&a.fields, fields)?;
    let f_ns = f_n_flag(&a.f_n, f_ns)?;
    let runs = driftfleet_study::paper_runs(&fields, &labels_flag(&a.strategies), &f_ns)?;
    execute(runs, &base, &a.out, &a.how)
}

/// A swept parameter's values: a list of positive numbers, or `none`.
fn sweep_values(
    flag: &str,
    text: &Option<String>,
    default: Vec<f64>,
    valid: impl Fn(f64) -> bool,
    expected: &str,
) -> anyhow::Result<Vec<f64>> {
    let Some(t) = text else { return Ok(default) };
    if t.trim() == "none" {
        return Ok(Vec::new());
    }
    t.split(',')
        .map(str::trim)
        .filter(|p| !p.is_empty())
        .map(|p| {
            p.parse::<f64>()
                .ok()
                .filter(|&v| valid(v))
                .with_context(|| format!("{flag} {t:?}: `{p}` is not {expected}"))
        })
        .collect()
}

fn comms(a: CommsArgs) -> anyhow::Result<()> {
    use driftfleet_study::Swept;
    let base = base_scenario(&a.how)?;
    let fields = fields_flag(&a.fields, if a.quick { vec![0] } else { vec![0, 8, 16] })?;
    let f_ns = f_n_flag(&a.f_n, vec![15])?;
    let mut labels = labels_flag(&a.strategies);
    if labels.is_empty() {
        labels = driftfleet_study::COMMS_LABELS.iter().map(|l| l.to_string()).collect();
    }
    let defaults: BTreeMap<Swept, Vec<f64>> = if a.quick {
        [
            (Swept::Loss, vec![0.6]),
            (Swept::Burst, vec![10.0]),
            (Swept::Latency, vec![60.0]),
            (Swept::Range, vec![200.0]),
        ]
        .into_iter()
        .collect()
    } else {
        driftfleet_study::default_sweep().into_iter().collect()
    };
    let take = |s: Swept| defaults.get(&s).cloned().unwrap_or_default();
    let sweep = vec![
        (
            Swept::Loss,
            sweep_values(
                "--loss",
                &a.loss,
                take(Swept::Loss),
                |v| v > 0.0 && v < 1.0,
                "a probability in (0, 1)",
            )?,
        ),
        (
            Swept::Burst,
            sweep_values(
                "--burst",
                &a.burst,
                take(Swept::Burst),
                |v| v >= 1.0 && v.is_finite(),
                "a mean burst length of at least 1 message",
            )?,
        ),
        (
            Swept::Latency,
            sweep_values(
                "--latency",
                &a.latency,
                take(Swept::Latency),
                |v| v > 0.0 && v.is_finite(),
                "a positive latency in seconds",
            )?,
        ),
        (
            Swept::Range,
            sweep_values(
                "--range",
                &a.range,
                take(Swept::Range),
                |v| v > 0.0 && v.is_finite(),
                "a positive range in metres",
            )?,
        ),
    ];
    let runs = driftfleet_study::comms_runs(&fields, &labels, &f_ns, &sweep)?;
    execute(runs, &base, &a.out, &a.how)
}

fn fleet(a: FleetArgs) -> anyhow::Result<()> {
    use driftfleet_study::FleetLink;
    let base = base_scenario(&a.how)?;
    let fields = fields_flag(&a.fields, if a.quick { vec![0] } else { vec![0, 8, 16] })?;
    let counts = |flag: &str, text: &Option<String>, default: Vec<usize>| -> anyhow::Result<Vec<usize>> {
        Ok(match text {
            Some(t) => numbers(flag, t)?.into_iter().map(|x| x as usize).collect(),
            None => default,
        })
    };
    let asvs = counts("--asvs", &a.asvs, if a.quick { vec![1, 2] } else { vec![1, 2, 4] })?;
    let drifters = counts(
        "--drifters",
        &a.drifters,
        if a.quick { vec![0, 20] } else { vec![0, 5, 20, 100] },
    )?;
    let links = match &a.vehicle_links {
        Some(t) => t
            .split(',')
            .map(str::trim)
            .map(|l| {
                FleetLink::parse(l)
                    .with_context(|| format!("--vehicle-links {t:?}: `{l}` is not ideal, loss30 or bursts10"))
            })
            .collect::<anyhow::Result<Vec<_>>>()?,
        None if a.quick => vec![FleetLink::Ideal, FleetLink::Bursts10],
        None => FleetLink::ALL.to_vec(),
    };
    let on_board = match &a.planning {
        Some(t) => t
            .split(',')
            .map(str::trim)
            .map(|p| match p {
                "fleet" => Ok(false),
                "on-board" => Ok(true),
                other => Err(anyhow::anyhow!("--planning {t:?}: `{other}` is not fleet or on-board")),
            })
            .collect::<anyhow::Result<Vec<_>>>()?,
        None => vec![false, true],
    };
    let runs = driftfleet_study::fleet_runs(&fields, &asvs, &drifters, &links, &on_board)?;
    execute(runs, &base, &a.out, &a.how)
}

/// Runs a study's missions (those not yet done) into `out`, many at once, then its report.
fn execute(runs: Vec<StudyRun>, base: &Scenario, out: &Path, how: &HowArgs) -> anyhow::Result<()> {
    let shard = how
        .shard
        .as_deref()
        .map(Shard::parse)
        .transpose()?
        .unwrap_or(Shard::WHOLE);
    let runs = shard.select(&runs);
    if !matches!(how.driver.as_str(), "memory" | "zenoh") {
        bail!("--driver {:?}: expected memory or zenoh", how.driver);
    }
    // Every run's mission is checked before any runs: a bad setting fails now, not later.
    for r in &runs {
        let s = r.scenario(base);
        let truth = load_scenario_field(&s)?;
        mission_config(&s, &truth).with_context(|| format!("run {}", r.id()))?;
    }
    std::fs::create_dir_all(out.join("runs")).with_context(|| format!("creating {}", out.display()))?;
    let todo: Vec<StudyRun> = runs
        .iter()
        .filter(|r| !driftfleet_study::is_done(out, &r.id()))
        .cloned()
        .collect();
    let jobs = how
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, 64);
    let pb = ProgressBar::new(runs.len() as u64).with_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} runs [{elapsed_precise}, ETA {eta_precise}] {msg}")
            .expect("static template"),
    );
    pb.set_position((runs.len() - todo.len()) as u64);
    if todo.len() < runs.len() {
        pb.println(format!(
            "resuming {}: {} of {} runs already done",
            out.display(),
            runs.len() - todo.len(),
            runs.len()
        ));
    }
    let finals: Mutex<BTreeMap<String, Vec<f64>>> = Mutex::new(BTreeMap::new());
    let next = AtomicUsize::new(0);
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    let started = Instant::now();
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(todo.len()) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= todo.len() || failure.lock().map(|f| f.is_some()).unwrap_or(true) {
                        break;
                    }
                    let r = &todo[k];
                    match run_one(out, r, base, &how.driver, how.figures_for.as_deref() == Some(&r.id())) {
                        Ok(final_rmse) => {
                            if let Ok(mut f) = finals.lock() {
                                f.entry(r.label.clone()).or_default().push(final_rmse);
                                let msg: Vec<String> = f
                                    .iter()
                                    .map(|(l, v)| format!("{l} {:.3}", v.iter().sum::<f64>() / v.len() as f64))
                                    .collect();
                                pb.set_message(format!("mean final RMSE (m/s): {}", msg.join(", ")));
                            }
                            pb.inc(1);
                        }
                        Err(e) => {
                            if let Ok(mut f) = failure.lock() {
                                f.get_or_insert(e.context(format!("run {}", r.id())));
                            }
                        }
                    }
                }
            });
        }
    });
    pb.finish_and_clear();
    if let Some(e) = failure.into_inner().ok().flatten() {
        return Err(e.context(format!(
            "the study in {} stopped; run the same command again to resume",
            out.display()
        )));
    }
    println!(
        "{} runs in {} ({} this time, {:.0} s wall, {jobs} at once)",
        runs.len(),
        out.display(),
        todo.len(),
        started.elapsed().as_secs_f64()
    );
    report(out)
}

/// Runs one mission of a study into its folder; returns its final RMSE.
fn run_one(out: &Path, r: &StudyRun, base: &Scenario, driver: &str, figures: bool) -> anyhow::Result<f64> {
    let s = r.scenario(base);
    let truth = Arc::new(load_scenario_field(&s)?);
    let cfg = mission_config(&s, &truth)?;
    let id = r.id();
    let dir = driftfleet_study::begin(out, &id)?;
    let clock = Instant::now();
    let stopwatch: driftfleet_mission::Stopwatch = Box::new(move || clock.elapsed().as_secs_f64());
    let result = match driver {
        "zenoh" => {
            tokio::runtime::Builder::new_multi_thread()
                .enable_all()
                .build()?
                .block_on(driftfleet_runtime::run_in_process(
                    truth.clone(),
                    &cfg,
                    &format!("study-{id}"),
                    &driftfleet_runtime::ClockOptions::default(),
                    &driftfleet_runtime::Topology::Shared,
                    stopwatch,
                ))
                .map_err(by_flag)?
                .result
        }
        _ => driftfleet_mission::run_mission_with(truth.clone(), &cfg, stopwatch, &mut |_| {}).map_err(by_flag)?,
    };
    let wall = clock.elapsed().as_secs_f64();
    std::fs::write(dir.join("scenario.toml"), s.to_toml()).with_context(|| format!("writing {}", dir.display()))?;
    let how = if figures { Figures::All } else { Figures::None };
    let tag = RunTag {
        label: r.label.clone(),
        link_sweep: r.link,
    };
    write_run(&dir, &truth, &cfg, &s.field, &result, wall, driver, &tag, how)?;
    driftfleet_study::commit(out, &id)?;
    Ok(result.updates.last().map_or(f64::NAN, |u| u.rmse.vector_mps))
}

/// `driftfleet report DIR`: a study's tables, figures and Markdown summary, from its run
/// folders alone.
pub fn report(dir: &Path) -> anyhow::Result<()> {
    let runs = driftfleet_study::read_runs(dir)?;
    if runs.is_empty() {
        return Err(driftfleet_study::StudyError::Empty(dir.display().to_string()).into());
    }
    driftfleet_study::write_tables(dir, &runs)?;
    // A comms study's tables of strategies are of its ideal-link runs; the sweep has its own part.
    let all = runs;
    let ideal = |r: &&driftfleet_study::RunRecord| r.link.is_none_or(|l| l == driftfleet_study::LinkPoint::IDEAL);
    let runs: Vec<driftfleet_study::RunRecord> = all.iter().filter(ideal).cloned().collect();
    let mut f_ns: Vec<u64> = runs.iter().map(|r| r.f_n).collect();
    f_ns.sort();
    f_ns.dedup();
    let order: Vec<&str> = driftfleet_study::PAPER_VARIANTS.iter().map(|v| v.0).collect();
    let mut labels: Vec<String> = runs.iter().map(|r| r.label.clone()).collect();
    labels.sort_by_key(|l| (order.iter().position(|o| o == l).unwrap_or(usize::MAX), l.clone()));
    labels.dedup();
    let mut md = format!(
        "# Study {}\n\n{} runs. Tables: `metrics.csv` (one row per run per update), `summary.csv` (one row per run).{}\n",
        dir.display(),
        all.len(),
        if all.len() > runs.len() {
            " The strategies' tables and Figures 5 and 6 are of the runs at the ideal link."
        } else {
            ""
        }
    );
    let ts: Vec<f64> = (0..=24).map(|k| k as f64 * 5.0).collect();
    for f_n in &f_ns {
        let mine: Vec<_> = runs.iter().filter(|r| r.f_n == *f_n).collect();
        let mut series = Vec::new();
        let mut boxes = Vec::new();
        md += &format!(
            "\n## F_n = {f_n}\n\nMean RMSE (m/s) over the runs that reached each time; in brackets, the number of runs.\n\n| strategy | 15 min | 30 min | 60 min | 120 min | final | drifters deployed |\n|---|---|---|---|---|---|---|\n"
        );
        for label in &labels {
            let these: Vec<_> = mine.iter().filter(|r| &r.label == label).collect();
            if these.is_empty() {
                continue;
            }
            let mean_at = |k: usize| {
                let v: Vec<f64> = these.iter().filter_map(|r| r.rmse_at[k]).collect();
                if v.is_empty() {
                    "–".to_string()
                } else {
                    format!("{:.3} ({})", v.iter().sum::<f64>() / v.len() as f64, v.len())
                }
            };
            let finals: Vec<f64> = these.iter().map(|r| r.final_rmse).collect();
            let deployed = these.iter().map(|r| r.drifters_deployed as f64).sum::<f64>() / these.len() as f64;
            md += &format!(
                "| {label} | {} | {} | {} | {} | {:.3} | {deployed:.1} |\n",
                mean_at(0),
                mean_at(1),
                mean_at(2),
                mean_at(3),
                finals.iter().sum::<f64>() / finals.len() as f64
            );
            let per_run: Vec<Vec<(f64, f64)>> = these
                .iter()
                .map(|r| {
                    r.updates
                        .iter()
                        .filter(|u| u.0 <= 7200.0)
                        .map(|u| (u.0 / 60.0, u.1))
                        .collect()
                })
                .collect();
            // The line only where there are data: no extrapolation past the runs' end.
            let t_end = per_run.iter().flatten().map(|p| p.0).fold(0.0, f64::max);
            let ts: Vec<f64> = ts.iter().copied().filter(|&t| t <= t_end).chain([t_end]).collect();
            if let Some(band) = driftfleet_study::bootstrap_regression(&per_run, &ts, 1000, 1) {
                series.push(BandSeries {
                    name: format!("{label} ({} runs)", these.len()),
                    points: per_run.iter().flatten().copied().collect(),
                    band: band.points,
                });
            }
            boxes.push((
                label.clone(),
                these.iter().filter_map(|r| r.rmse_at[3]).collect::<Vec<f64>>(),
                these.iter().map(|r| r.final_rmse).collect::<Vec<f64>>(),
            ));
        }
        let fig5 = format!("fig5_rmse_fn{f_n:02}.png");
        let fig6 = format!("fig6_rmse_120min_fn{f_n:02}.png");
        driftfleet_figures::rmse_bands_png(
            &dir.join(&fig5),
            &format!(
                "RMSE against time, first-order bootstrapped regression (n = 1000) with its 95 % band, F_n = {f_n}"
            ),
            &series,
        )?;
        // Missions shorter than 2 h have no RMSE at 120 min: then the final one, said so.
        let at_2h = boxes.iter().any(|b| !b.1.is_empty());
        let (title, axis) = if at_2h {
            (
                format!("RMSE after 2 h per strategy, F_n = {f_n}"),
                "RMSE at 120 min (m/s)",
            )
        } else {
            (
                format!("Final RMSE per strategy (no run reached 2 h), F_n = {f_n}"),
                "final RMSE (m/s)",
            )
        };
        let groups: Vec<(String, Vec<f64>)> = boxes
            .into_iter()
            .map(|(l, two_h, last)| (l, if at_2h { two_h } else { last }))
            .collect();
        driftfleet_figures::boxplot_png(&dir.join(&fig6), &title, axis, &groups)?;
        md += &format!("\n![RMSE against time]({fig5})\n\n![RMSE after 2 h]({fig6})\n");
    }
    if all.iter().any(|r| r.link.is_some()) {
        md += &comms_report(dir, &all, &f_ns)?;
    }
    if all
        .iter()
        .any(|r| driftfleet_study::FleetPoint::parse(&r.label).is_some())
    {
        md += &fleet_report(dir, &all)?;
    }
    std::fs::write(dir.join("report.md"), md)
        .with_context(|| format!("writing {}", dir.join("report.md").display()))?;
    println!(
        "wrote {}/report.md, metrics.csv, summary.csv and the figures",
        dir.display()
    );
    Ok(())
}

/// A fleet study's part of the report: per link between vehicles, a figure of RMSE at 60
/// min (or the final one, when the missions were shorter) against the drifters, one
/// series per fleet (mean over fields with a bootstrapped 95 % band, every run a dot);
/// `fleet.csv` (those means); and a table of what each added vehicle buys: the mean RMSE
/// with 1, 2 and 4 ASVs and the relative drop of each step, a step that drops it by less
/// than 5 % being where adding a vehicle stops paying off.
fn fleet_report(dir: &Path, runs: &[driftfleet_study::RunRecord]) -> anyhow::Result<String> {
    use driftfleet_figures::SweepPanel;
    use driftfleet_study::{FleetLink, FleetPoint, mean_band};
    let fleet: Vec<(FleetPoint, &driftfleet_study::RunRecord)> = runs
        .iter()
        .filter_map(|r| FleetPoint::parse(&r.label).map(|p| (p, r)))
        .collect();
    let at_60 = fleet.iter().any(|(_, r)| r.rmse_at[2].is_some());
    type Measure = (&'static str, Box<dyn Fn(&driftfleet_study::RunRecord) -> Option<f64>>);
    let (measure, get): Measure = if at_60 {
        ("RMSE at 60 min (m/s)", Box::new(|r| r.rmse_at[2]))
    } else {
        (
            "final RMSE (m/s; no run reached 60 min)",
            Box::new(|r| Some(r.final_rmse)),
        )
    };
    let mut md = format!(
        "
## The fleet

Mean {measure} over the fields, per configuration.
"
    );
    let mut csv = String::from(
        "asvs,drifters,vehicle_link,planning,runs,mean,low_95,high_95
",
    );
    let mean_of = |pred: &dyn Fn(&FleetPoint) -> bool| -> Option<((f64, f64, f64), Vec<f64>)> {
        let v: Vec<f64> = fleet
            .iter()
            .filter(|(p, _)| pred(p))
            .filter_map(|(_, r)| get(r))
            .collect();
        mean_band(&v, 1000, 1).map(|b| (b, v))
    };
    let mut asvs: Vec<usize> = fleet.iter().map(|(p, _)| p.asvs).collect();
    asvs.sort_unstable();
    asvs.dedup();
    let mut drifters: Vec<usize> = fleet.iter().map(|(p, _)| p.drifters).collect();
    drifters.sort_unstable();
    drifters.dedup();
    let mut links: Vec<FleetLink> = fleet
        .iter()
        .filter(|(p, _)| p.asvs > 1)
        .map(|(p, _)| p.vehicle_link)
        .collect();
    links.sort();
    links.dedup();
    if links.is_empty() {
        links.push(FleetLink::Ideal);
    }
    // One ASV has no link between vehicles and one planner: it is every panel's reference.
    let same = |p: &FleetPoint, n: usize, d: usize, l: FleetLink, on: bool| {
        p.asvs == n && p.drifters == d && (n == 1 || (p.vehicle_link == l && p.on_board == on))
    };
    let mut panels = Vec::new();
    md += &format!(
        "
| drifters | link between vehicles | planning | {} | what each added vehicle buys |
|---|---|---|{}---|
",
        asvs.iter()
            .map(|n| format!("{n} ASV{}", if *n > 1 { "s" } else { "" }))
            .collect::<Vec<_>>()
            .join(" | "),
        "---|".repeat(asvs.len())
    );
    for &l in &links {
        let mut series = Vec::new();
        for &n in &asvs {
            for on in if n > 1 { vec![false, true] } else { vec![false] } {
                let mut band = Vec::new();
                let mut dots = Vec::new();
                for &d in &drifters {
                    if let Some(((m, lo, hi), v)) = mean_of(&|p| same(p, n, d, l, on)) {
                        band.push((d as f64, m, lo, hi));
                        dots.extend(v.iter().map(|y| (d as f64, *y)));
                        if n > 1 || l == links[0] {
                            csv += &format!(
                                "{n},{d},{},{},{},{m:.6},{lo:.6},{hi:.6}\n",
                                if n > 1 { l.name() } else { "none" },
                                if on { "on-board" } else { "fleet" },
                                v.len()
                            );
                        }
                    }
                }
                if !band.is_empty() {
                    series.push(driftfleet_figures::BandSeries {
                        name: match (n, on) {
                            (1, _) => "1 ASV".to_string(),
                            (n, false) => format!("{n} ASVs, one planner"),
                            (n, true) => format!("{n} ASVs, planners on board"),
                        },
                        points: dots,
                        band,
                    });
                }
            }
        }
        panels.push(SweepPanel {
            title: format!("link between vehicles: {}", l.name()),
            x_desc: "drifters in the fleet".into(),
            y_desc: measure.into(),
            series,
        });
        for &d in &drifters {
            for on in [false, true] {
                let cells: Vec<Option<f64>> = asvs
                    .iter()
                    .map(|&n| mean_of(&|p| same(p, n, d, l, on)).map(|b| b.0.0))
                    .collect();
                if cells.iter().skip(1).all(Option::is_none) {
                    continue;
                }
                let steps: Vec<String> = asvs
                    .windows(2)
                    .zip(cells.windows(2))
                    .filter_map(|(n, c)| {
                        let (a, b) = (c[0]?, c[1]?);
                        let drop = 1.0 - b / a;
                        Some(format!(
                            "{} → {}: {:+.0} %{}",
                            n[0],
                            n[1],
                            -100.0 * drop,
                            if drop < 0.05 { " (stops paying off)" } else { "" }
                        ))
                    })
                    .collect();
                md += &format!(
                    "| {d} | {} | {} | {} | {} |\n",
                    l.name(),
                    if on { "on board" } else { "one planner" },
                    cells
                        .iter()
                        .map(|c| c.map_or("–".to_string(), |m| format!("{m:.3}")))
                        .collect::<Vec<_>>()
                        .join(" | "),
                    steps.join("; ")
                );
            }
        }
    }
    let fig = "fleet_rmse_drifters.png";
    driftfleet_figures::sweep_png(
        &dir.join(fig),
        &format!("{measure} against drifters, per fleet"),
        &panels,
    )?;
    std::fs::write(dir.join("fleet.csv"), csv)
        .with_context(|| format!("writing {}", dir.join("fleet.csv").display()))?;
    md += &format!(
        "
![{measure} against drifters]({fig})
"
    );
    Ok(md)
}

/// A comms study's part of the report: per swept parameter, a figure of RMSE at 30 and
/// 120 min and of drifter samples lost against it (mean over fields with a bootstrapped
/// 95 % band, every run a dot), `comms.csv` (those means and bands), and the threshold
/// per strategy beyond which drifters stop paying off: where the strategy's mean RMSE
/// reaches that of the ASV alone (the reference strategy without drifters).
fn comms_report(dir: &Path, runs: &[driftfleet_study::RunRecord], f_ns: &[u64]) -> anyhow::Result<String> {
    use driftfleet_study::{LinkPoint, RunRecord, Swept, first_crossing, mean_band};
    let mut md = String::from("\n## Communication loss\n");
    let mut csv = String::from("f_n,strategy,link,link_value,store_and_forward,measure,runs,mean,low_95,high_95\n");
    let reached = |k: usize| runs.iter().any(|r| r.rmse_at[k].is_some());
    // RMSE at 30 and 120 min, or the final RMSE when the missions were shorter (said so).
    type Measure = (String, Box<dyn Fn(&RunRecord) -> Option<f64>>);
    let mut measures: Vec<Measure> = Vec::new();
    for (k, name) in [(1usize, "RMSE at 30 min (m/s)"), (3, "RMSE at 120 min (m/s)")] {
        if reached(k) {
            measures.push((name.into(), Box::new(move |r: &RunRecord| r.rmse_at[k])));
        }
    }
    if measures.is_empty() {
        measures.push((
            "final RMSE (m/s; no run reached 30 min)".into(),
            Box::new(|r: &RunRecord| Some(r.final_rmse)),
        ));
    }
    measures.push((
        "drifter samples lost".into(),
        Box::new(|r: &RunRecord| Some(r.samples_lost() as f64)),
    ));
    let rmse_measures = measures.len() - 1;
    for &f_n in f_ns {
        let mine: Vec<&RunRecord> = runs.iter().filter(|r| r.f_n == f_n && r.link.is_some()).collect();
        let mut drifter_labels: Vec<String> = mine
            .iter()
            .filter(|r| r.carries_drifters())
            .map(|r| r.label.clone())
            .collect();
        drifter_labels.sort();
        drifter_labels.dedup();
        let reference = ["adaptive", "lawnmower"]
            .into_iter()
            .find(|l| mine.iter().any(|r| r.label == *l));
        let band_of = |these: &[&RunRecord], m: &dyn Fn(&RunRecord) -> Option<f64>| {
            let v: Vec<f64> = these.iter().filter_map(|r| m(r)).filter(|x| x.is_finite()).collect();
            mean_band(&v, 1000, 1).map(|b| (b, v))
        };
        let at = |label: &str, p: &LinkPoint| -> Vec<&RunRecord> {
            mine.iter()
                .filter(|r| r.label == label && r.link.as_ref() == Some(p))
                .copied()
                .collect()
        };
        md += &format!("\n### F_n = {f_n}\n\n");
        if let Some(reference) = reference {
            md += &format!(
                "Drifters stop paying off where a strategy's mean RMSE reaches that of `{reference}` (the ASV alone, whose links the sweep does not touch), interpolated between swept values; mean over {} field(s).\n\n| strategy | parameter | store and forward | {} |\n|---|---|---|{}\n",
                mine.iter().filter(|r| r.label == reference).count(),
                measures[..rmse_measures]
                    .iter()
                    .map(|m| format!("stops paying off at ({})", m.0))
                    .collect::<Vec<_>>()
                    .join(" | "),
                "---|".repeat(rmse_measures)
            );
        } else {
            md += "No strategy without drifters in the study, so no threshold (add `adaptive` to --strategies).\n\n";
        }
        let mut swept: Vec<Swept> = mine
            .iter()
            .filter_map(|r| r.link.map(|l| l.swept))
            .filter(|s| *s != Swept::Ideal)
            .collect();
        swept.sort();
        swept.dedup();
        let mut table = String::new();
        let mut figures = String::new();
        for param in &swept {
            let mut panels = Vec::new();
            // Threshold cells per (strategy, store and forward), one per RMSE measure.
            let mut cells: BTreeMap<(String, bool), Vec<String>> = BTreeMap::new();
            for (mk, (measure, get)) in measures.iter().enumerate() {
                let mut series = Vec::new();
                for label in &drifter_labels {
                    for saf in [true, false] {
                        let mut points: Vec<LinkPoint> = mine
                            .iter()
                            .filter_map(|r| r.link)
                            .filter(|l| l.swept == *param && l.store_and_forward == saf && !at(label, l).is_empty())
                            .collect();
                        points.sort_by(|a, b| a.value.total_cmp(&b.value));
                        points.dedup();
                        if points.is_empty() {
                            continue;
                        }
                        // Loss and latency start from the ideal link at 0.
                        let mut xs: Vec<(f64, LinkPoint)> = points.iter().map(|p| (p.value, *p)).collect();
                        if matches!(param, Swept::Loss | Swept::Latency) && !at(label, &LinkPoint::IDEAL).is_empty() {
                            xs.insert(0, (0.0, LinkPoint::IDEAL));
                        }
                        let mut dots = Vec::new();
                        let mut band = Vec::new();
                        for (x, p) in &xs {
                            let these = at(label, p);
                            if let Some(((m, lo, hi), v)) = band_of(&these, get.as_ref()) {
                                dots.extend(v.iter().map(|y| (*x, *y)));
                                band.push((*x, m, lo, hi));
                                if p.swept != Swept::Ideal || *param == Swept::Loss {
                                    csv += &format!(
                                        "{f_n},{label},{},{x},{saf},{measure},{},{m:.6},{lo:.6},{hi:.6}\n",
                                        param.name(),
                                        these.len()
                                    );
                                }
                            }
                        }
                        if mk < rmse_measures
                            && let Some(reference) = reference
                        {
                            // Walked from the gentlest link to the harshest: a shorter range is
                            // harsher, more loss, longer bursts and more latency are.
                            let mut curve: Vec<(f64, f64)> = band.iter().map(|b| (b.0, b.1)).collect();
                            let (worse, unit) = match param {
                                Swept::Range => ("<", " m"),
                                Swept::Latency => (">", " s"),
                                Swept::Burst => (">", " messages"),
                                _ => (">", ""),
                            };
                            if *param == Swept::Range {
                                curve.reverse();
                                if let Some(((m, _, _), _)) = band_of(&at(label, &LinkPoint::IDEAL), get.as_ref()) {
                                    curve.insert(0, (f64::INFINITY, m));
                                }
                            }
                            let cell = match band_of(&at(reference, &LinkPoint::IDEAL), get.as_ref()) {
                                None => "– (the reference has no value)".to_string(),
                                Some(((base, _, _), _)) => match first_crossing(&curve, base) {
                                    Some(_) if curve.first().is_some_and(|c| c.1 >= base) => {
                                        "never pays off here (not even at the gentlest link)".to_string()
                                    }
                                    Some(x) => format!("{worse} {x:.3}{unit}"),
                                    None => format!(
                                        "pays off across the sweep ({} {}{unit})",
                                        if *param == Swept::Range { "down to" } else { "up to" },
                                        curve.last().map_or(0.0, |c| c.0)
                                    ),
                                },
                            };
                            cells.entry((label.clone(), !saf)).or_default().push(cell);
                        }
                        series.push(BandSeries {
                            name: format!(
                                "{label}, {}",
                                if saf {
                                    "store and forward"
                                } else {
                                    "no store and forward"
                                }
                            ),
                            points: dots,
                            band,
                        });
                    }
                }
                // The references, flat across the sweep: the drifter strategy at the ideal
                // link, and the ASV alone.
                let (x0, x1) = series
                    .iter()
                    .flat_map(|s| s.band.iter().map(|b| b.0))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
                if x0.is_finite() {
                    let mut refs: Vec<(String, Vec<&RunRecord>)> = drifter_labels
                        .iter()
                        .map(|l| (format!("{l}, ideal link"), at(l, &LinkPoint::IDEAL)))
                        .collect();
                    if mk < rmse_measures
                        && let Some(reference) = reference
                    {
                        refs.push((format!("{reference} (ASV alone)"), at(reference, &LinkPoint::IDEAL)));
                    }
                    for (name, these) in refs {
                        if let Some(((m, lo, hi), _)) = band_of(&these, get.as_ref()) {
                            series.push(BandSeries {
                                name,
                                points: Vec::new(),
                                band: vec![(x0, m, lo, hi), (x1, m, lo, hi)],
                            });
                        }
                    }
                }
                panels.push(driftfleet_figures::SweepPanel {
                    title: measure.clone(),
                    x_desc: param.describe().into(),
                    y_desc: measure.clone(),
                    series,
                });
            }
            for ((label, no_saf), row) in cells {
                table += &format!(
                    "| {label} | {} | {} | {} |\n",
                    param.name(),
                    if no_saf { "no" } else { "yes" },
                    row.join(" | ")
                );
            }
            let fig = format!("comms_{}_fn{f_n:02}.png", param.name());
            driftfleet_figures::sweep_png(
                &dir.join(&fig),
                &format!(
                    "{} swept from the ideal link, F_n = {f_n}: mean over fields with its bootstrapped 95 % band",
                    param.describe()
                ),
                &panels,
            )?;
            figures += &format!("![{}]({fig})\n\n", param.describe());
        }
        md += &format!("{table}\n{figures}");
    }
    std::fs::write(dir.join("comms.csv"), csv)
        .with_context(|| format!("writing {}", dir.join("comms.csv").display()))?;
    Ok(md)
}
