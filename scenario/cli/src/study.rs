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

#[derive(Subcommand)]
pub enum StudyCommand {
    /// The paper's experiment: the 25 embedded NorKyst fields × lawnmower, adaptive,
    /// adaptive + drifters (B_n 30, 90, 150), random deployment and deploy at start ×
    /// F_n 5 and 15, each mission the base scenario with those changed.
    Paper(PaperArgs),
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
    /// The study folder: runs/ and the tables and figures.
    #[arg(long, default_value = "runs/study-paper")]
    out: PathBuf,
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
        StudyCommand::Merge { out, dirs } => {
            let n = driftfleet_study::merge(&out, &dirs)?;
            println!("merged {n} runs into {}", out.display());
            report(&out)
        }
    }
}

fn paper(a: PaperArgs) -> anyhow::Result<()> {
    let base = match &a.scenario {
        Some(p) => SettingsArgs::file(p.clone()).scenario()?,
        None => Scenario::default(),
    };
    let (fields, f_ns) = if a.quick {
        (vec![0, 12], vec![15])
    } else {
        ((0..25).collect(), PAPER_F_N.to_vec())
    };
    let fields: Vec<u32> = match &a.fields {
        Some(t) => numbers("--fields", t)?
            .into_iter()
            .map(|x| x.min(u32::MAX as u64) as u32)
            .collect(),
        None => fields,
    };
    let f_ns: Vec<usize> = match &a.f_n {
        Some(t) => numbers("--fn", t)?.into_iter().map(|x| x as usize).collect(),
        None => f_ns,
    };
    let labels: Vec<String> = a
        .strategies
        .as_deref()
        .map(|t| {
            t.split(',')
                .map(|s| s.trim().to_string())
                .filter(|s| !s.is_empty())
                .collect()
        })
        .unwrap_or_default();
    let shard = a
        .shard
        .as_deref()
        .map(Shard::parse)
        .transpose()?
        .unwrap_or(Shard::WHOLE);
    let runs = shard.select(&driftfleet_study::paper_runs(&fields, &labels, &f_ns)?);
    if !matches!(a.driver.as_str(), "memory" | "zenoh") {
        bail!("--driver {:?}: expected memory or zenoh", a.driver);
    }
    // Every run's mission is checked before any runs: a bad setting fails now, not later.
    for r in &runs {
        let s = r.scenario(&base);
        let truth = load_scenario_field(&s)?;
        mission_config(&s, &truth).with_context(|| format!("run {}", r.id()))?;
    }
    let out = &a.out;
    std::fs::create_dir_all(out.join("runs")).with_context(|| format!("creating {}", out.display()))?;
    let todo: Vec<StudyRun> = runs
        .iter()
        .filter(|r| !driftfleet_study::is_done(out, &r.id()))
        .cloned()
        .collect();
    let jobs = a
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
                    match run_one(out, r, &base, &a.driver, a.figures_for.as_deref() == Some(&r.id())) {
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
                    &driftfleet_runtime::Topology::Mesh,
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
    write_run(&dir, &truth, &cfg, &s.field, &result, wall, driver, how)?;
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
    let mut f_ns: Vec<u64> = runs.iter().map(|r| r.f_n).collect();
    f_ns.sort();
    f_ns.dedup();
    let order: Vec<&str> = driftfleet_study::PAPER_VARIANTS.iter().map(|v| v.0).collect();
    let mut labels: Vec<String> = runs.iter().map(|r| r.label.clone()).collect();
    labels.sort_by_key(|l| (order.iter().position(|o| o == l).unwrap_or(usize::MAX), l.clone()));
    labels.dedup();
    let mut md = format!(
        "# Study {}\n\n{} runs. Tables: `metrics.csv` (one row per run per update), `summary.csv` (one row per run).\n",
        dir.display(),
        runs.len()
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
    std::fs::write(dir.join("report.md"), md)
        .with_context(|| format!("writing {}", dir.join("report.md").display()))?;
    println!(
        "wrote {}/report.md, metrics.csv, summary.csv and the figures",
        dir.display()
    );
    Ok(())
}
