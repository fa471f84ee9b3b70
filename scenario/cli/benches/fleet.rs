//! The fleet's figures (docs/fleet.md), every one from the commands a user types:
//!
//! 1. **Scale**: drifters at the start on NorKyst field 7 (20 min of ASV time, 30 min
//!    drifter lives) with 1 ASV and 5, 25, 50, 100 drifters, and 4 ASVs carrying 25 each:
//!    `driftfleet mission`, `run` and `launch --processes`, wall time per simulated hour,
//!    envelopes per second on the bus, the planner's update time at the 5-drifter run's
//!    sample count, and whether the three drivers wrote the same results.
//! 2. **Two ASVs against one**: the lawnmower and the adaptive ASV on the first five
//!    embedded fields (2 h), the time the 2-ASV fleet needs to reach the one ASV's 2 h
//!    RMSE.
//! 3. **What sharing costs**: the bytes of one update's samples on the bus against those
//!    of their statistics on the spectral basis, which the planners' rule sends, and the
//!    cost to make the statistics and to apply either, for the update sizes of the scale
//!    runs and more.
//! 4. **The update at the same sample count**: the planner's stages on the same samples
//!    with 5 and with 100 deployed drifters.
//!
//! `cargo bench -p driftfleet --bench fleet [-- --no-launch] [-- --fields N]`; `-- --sharing`
//! runs only sections 3 and 4 (on the in-memory 1 ASV + 100 run).

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

use driftfleet_formats::run;

const EXE: &str = env!("CARGO_BIN_EXE_driftfleet");

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

/// Runs `driftfleet HEAD ARGS --out OUT`; its wall time (s).
fn driftfleet(head: &[&str], args: &[&str], out: &Path) -> f64 {
    let started = Instant::now();
    let status = Command::new(EXE)
        .args(head)
        .args(args)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("starting driftfleet");
    assert!(status.success(), "driftfleet {head:?} {args:?} failed");
    started.elapsed().as_secs_f64()
}

/// Envelopes put on the bus, summed over a run's bus reports.
fn envelopes(out: &Path) -> u64 {
    std::fs::read_dir(out)
        .expect("the output directory")
        .filter_map(Result::ok)
        .filter(|e| {
            let n = e.file_name().to_string_lossy().to_string();
            n.starts_with("bus") && n.ends_with(".json")
        })
        .map(|e| run::read_bus(&e.path()).unwrap_or_else(|err| panic!("{err}")).envelopes)
        .sum()
}

/// Whether two runs wrote the same deterministic results (metrics but wall times,
/// samples, drifters, links).
fn same(a: &Path, b: &Path) -> bool {
    let strip = |p: &Path| -> Vec<String> {
        std::fs::read_to_string(p.join(run::METRICS))
            .unwrap()
            .lines()
            .map(|l| {
                l.split(',')
                    .take(run::METRICS_DETERMINISTIC)
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect()
    };
    let file = |p: &Path, f: &str| std::fs::read(p.join(f)).unwrap();
    strip(a) == strip(b)
        && [run::SAMPLES, run::DRIFTERS, run::LINKS]
            .iter()
            .all(|f| file(a, f) == file(b, f))
}

/// The planner's updates: how many, the mean wall time of one (s, every stage), the
/// mean samples each assimilated, and the mean time of the reward map (s: the deployed
/// drifters' predicted coverage is part of it).
fn update_cost(rows: &[run::MetricsRow]) -> (usize, f64, f64, f64) {
    let n = rows.len().max(1) as f64;
    let total: f64 = rows
        .iter()
        .map(|r| {
            r.assimilate_s + r.reward_s.unwrap_or(0.0) + r.proposals_s.unwrap_or(0.0) + r.decision_s.unwrap_or(0.0)
        })
        .sum();
    let batch = rows.last().map_or(0, |r| r.samples) as f64 / n;
    // From +0.0: a float sum of nothing is −0.0.
    let reward = rows.iter().filter_map(|r| r.reward_s).fold(0.0, |a, b| a + b);
    (rows.len(), total / n, batch, reward / n)
}

/// The scale runs' flags, with the fleet's size to fill in.
const SCALE_ARGS: [&str; 12] = [
    "--field",
    "norkyst:7",
    "--strategy",
    "drifters-at-start",
    "--asv-time",
    "20min",
    "--drifter-life",
    "30min",
    "--asvs",
    "{asvs}",
    "--drifters",
    "{drifters}",
];

fn scale(dir: &Path, launch: bool) -> Vec<u64> {
    println!("## Scale (drifters at the start, norkyst:7, 20 min ASV time, 30 min drifter life)\n");
    println!(
        "| fleet | driver | wall (s) | simulated (h) | wall per simulated hour (s) | envelopes | envelopes/s | updates | update (ms) | samples per update | of which the reward map (ms) | same results |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let fleets: [(&str, &str, &str); 5] = [
        ("1 ASV + 5", "1", "5"),
        ("1 ASV + 25", "1", "25"),
        ("1 ASV + 50", "1", "50"),
        ("1 ASV + 100", "1", "100"),
        ("4 ASVs + 100", "4", "25"),
    ];
    let mut batch_sizes = Vec::new();
    for (name, asvs, drifters) in fleets {
        let args = SCALE_ARGS.map(|a| match a {
            "{asvs}" => asvs,
            "{drifters}" => drifters,
            a => a,
        });
        let tag = format!("{asvs}x{drifters}");
        let memory = dir.join(format!("{tag}-mission"));
        let mut drivers: Vec<(&str, &[&str], std::path::PathBuf)> = vec![
            ("mission", &["mission"], memory.clone()),
            ("run", &["run"], dir.join(format!("{tag}-run"))),
        ];
        if launch {
            drivers.push(("launch", &["launch", "--processes"], dir.join(format!("{tag}-launch"))));
        }
        for (driver, head, out) in &drivers {
            let wall = driftfleet(head, &args, out);
            let summary = run::read_summary(&out.join(run::SUMMARY)).unwrap();
            let rows = run::read_metrics(&out.join(run::METRICS)).unwrap();
            let hours = summary.end_s / 3600.0;
            let (updates, update_s, batch, reward_s) = update_cost(&rows);
            let envs = if *driver == "mission" { 0 } else { envelopes(out) };
            let per_s = if envs > 0 {
                format!("{:.0}", envs as f64 / wall)
            } else {
                "–".into()
            };
            if *driver == "mission" {
                batch_sizes.extend(rows.windows(2).map(|w| w[1].samples - w[0].samples));
            }
            println!(
                "| {name} | {driver} | {wall:.1} | {hours:.2} | {:.1} | {} | {per_s} | {updates} | {:.0} | {batch:.0} | {:.0} | {} |",
                wall / hours,
                if envs > 0 { envs.to_string() } else { "–".into() },
                1e3 * update_s,
                1e3 * reward_s,
                if *driver == "mission" {
                    "–".to_string()
                } else {
                    same(&memory, out).to_string()
                }
            );
        }
    }
    println!();
    batch_sizes
}

fn two_against_one(dir: &Path, fields: usize) {
    println!("## Two ASVs against one (2 h, NorKyst fields 0 … {})\n", fields - 1);
    println!("| strategy | field | 1 ASV at 2 h (m/s) | 2 ASVs reach it at (min) | fraction of 2 h |");
    println!("|---|---|---|---|---|");
    for strategy in ["lawnmower", "adaptive"] {
        let mut fractions = Vec::new();
        for f in 0..fields {
            let field = format!("norkyst:{f}");
            let out = |n: &str| dir.join(format!("{strategy}-{f}-{n}"));
            let common = ["--field", field.as_str(), "--strategy", strategy];
            driftfleet(&["mission"], &common, &out("1"));
            driftfleet(&["mission"], &[&common[..], &["--asvs", "2"]].concat(), &out("2"));
            let one = run::read_metrics(&out("1").join(run::METRICS)).unwrap();
            let two = run::read_metrics(&out("2").join(run::METRICS)).unwrap();
            let target = one.iter().rev().find(|r| r.t_s <= 7200.0).unwrap().rmse_mps;
            let reached = two.iter().find(|r| r.rmse_mps <= target).map(|r| r.t_s);
            match reached {
                Some(t) => {
                    fractions.push(t / 7200.0);
                    println!(
                        "| {strategy} | {f} | {target:.3} | {:.0} | {:.2} |",
                        t / 60.0,
                        t / 7200.0
                    );
                }
                None => println!("| {strategy} | {f} | {target:.3} | not within the run | – |"),
            }
        }
        let mean = fractions.iter().sum::<f64>() / fractions.len().max(1) as f64;
        println!(
            "| {strategy} | mean of {} | | {:.0} | **{mean:.2}** |",
            fractions.len(),
            mean * 120.0
        );
    }
    println!();
}

/// The samples of the scale run with one ASV and 100 drifters (in `dir`), as the GP takes
/// them, with who made each.
fn scale_samples(dir: &Path) -> Vec<(run::SourceName, driftfleet_estimate::Sample)> {
    run::read_samples(&dir.join("1x100-mission").join(run::SAMPLES))
        .unwrap_or_else(|e| panic!("{e}"))
        .into_iter()
        .map(|d| {
            let s = driftfleet_estimate::Sample::displacement(d.x_m, d.y_m, d.u_mps, d.v_mps, d.noise_var, d.dt_s);
            (d.source, s)
        })
        .collect()
}

/// The field, grid and GP settings of the scale runs.
fn scale_setting() -> (driftfleet_ocean::FlowField, driftfleet_mission::MissionConfig) {
    let truth = driftfleet_ocean::embedded::norkyst(7).unwrap();
    let cfg = driftfleet_mission::MissionConfig::paper(driftfleet_mission::Strategy::DriftersAtStart, 5.0);
    (truth, cfg)
}

fn sharing_cost(dir: &Path, batches: &[u64]) {
    use driftfleet_estimate::Gp;
    use driftfleet_mission::msg::{Payload, SampleMsg, SharedSample};
    println!("## What sharing costs: one update's samples, or their statistics\n");
    let (truth, cfg) = scale_setting();
    let samples = scale_samples(dir);
    let new_gp = || Gp::new(*truth.grid(), truth.water().to_vec(), cfg.gp).unwrap();
    // What a planner holds when a share comes: the first 2,000 samples of the run.
    let held = samples.len().min(2_000);
    let mut base = new_gp();
    let firsts: Vec<_> = samples[..held].iter().map(|(_, s)| *s).collect();
    base.add(&firsts).unwrap();
    let mut sorted = batches.to_vec();
    sorted.sort_unstable();
    let pick = |q: f64| {
        sorted
            .get(((sorted.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0)
    };
    println!(
        "| samples in the update | as samples (bytes) | as statistics (bytes) | the rule sends | making the statistics (ms) | adding the samples (ms) | merging the statistics (ms) |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut sizes: Vec<(String, usize)> = [
        ("median of the scale runs", pick(0.5)),
        ("90th percentile", pick(0.9)),
        ("largest", pick(1.0)),
    ]
    .into_iter()
    .map(|(what, n)| (format!("{n} ({what})"), n as usize))
    .collect();
    sizes.extend([1_000, 2_000, 3_000, 4_000, 6_000].map(|n| (n.to_string(), n)));
    sizes.sort_by_key(|(_, n)| *n);
    for (label, n) in sizes {
        let batch: Vec<_> = samples[held..].iter().cycle().take(n).collect();
        let shared: Vec<SharedSample> = batch
            .iter()
            .map(|(source, s)| SharedSample {
                source: match source {
                    run::SourceName::Asv(k) => driftfleet_mission::SampleSource::Asv(*k as u32),
                    run::SourceName::Drifter(k) => driftfleet_mission::SampleSource::Drifter(*k as u32),
                },
                sample: SampleMsg::from_sample(s, 600.0),
            })
            .collect();
        let plain: Vec<_> = batch.iter().map(|(_, s)| *s).collect();
        let started = Instant::now();
        let statistics = base.statistics_of(&plain).unwrap().unwrap();
        let make_s = started.elapsed().as_secs_f64();
        let as_samples = Payload::Samples(shared);
        let as_statistics = Payload::Statistics(Box::new(statistics.clone()));
        let encoded = |p: &Payload| driftfleet_bus::codec::Blob::encode(p).unwrap().0.len();
        let (bytes_samples, bytes_statistics) = (encoded(&as_samples), encoded(&as_statistics));
        assert_eq!(
            (as_samples.wire_bytes(), as_statistics.wire_bytes()),
            (bytes_samples, bytes_statistics),
            "the planner's size rule is the codec's"
        );
        let mut by_samples = base.clone();
        let started = Instant::now();
        by_samples.add(&plain).unwrap();
        let _ = by_samples.posterior();
        let add_s = started.elapsed().as_secs_f64();
        let mut by_statistics = base.clone();
        let started = Instant::now();
        by_statistics.merge_statistics(&statistics).unwrap();
        let _ = by_statistics.posterior();
        let merge_s = started.elapsed().as_secs_f64();
        assert_eq!(
            by_samples.information(),
            by_statistics.information(),
            "the same model either way"
        );
        println!(
            "| {label} | {bytes_samples} | {bytes_statistics} | {} | {:.0} | {:.0} | {:.0} |",
            if bytes_statistics < bytes_samples {
                "statistics"
            } else {
                "samples"
            },
            1e3 * make_s,
            1e3 * add_s,
            1e3 * merge_s
        );
    }
    println!(
        "\nThe GP held {held} samples of the 100-drifter scale run; the update's samples are the ones after them. Adding or merging includes the posterior after it.\n"
    );
}

/// The planner's update stages at one sample count with 5 and with 100 deployed drifters:
/// the same samples assimilated (the samples of the 100-drifter scale run up to its first
/// update), then the reward map with each deployed drifter's predicted coverage, then value
/// iteration on it.
fn same_sample_count(dir: &Path) {
    use driftfleet_plan::reward::{KnownDrifter, reward_map};
    use driftfleet_plan::{ValueIteration, ViParams};
    println!("## The update at the same sample count, 5 drifters against 100\n");
    let (truth, cfg) = scale_setting();
    let samples = scale_samples(dir);
    let metrics = run::read_metrics(&dir.join("1x100-mission").join(run::METRICS)).unwrap();
    let first = metrics
        .first()
        .map_or(samples.len(), |r| r.samples as usize)
        .min(samples.len());
    let batch: Vec<_> = samples[..first].iter().map(|(_, s)| *s).collect();
    // Each drifter's last position in the batch, as the planner's last fix.
    let mut last = std::collections::BTreeMap::new();
    for (source, s) in &samples[..first] {
        if let run::SourceName::Drifter(n) = source {
            last.insert(*n, s.p);
        }
    }
    println!(
        "| drifters deployed | samples | assimilation (ms) | reward map (ms) | value iteration (ms) | update (ms) |"
    );
    println!("|---|---|---|---|---|---|");
    let mut totals = Vec::new();
    for drifters in [5, 100] {
        let mut best = [f64::INFINITY; 3];
        for _ in 0..3 {
            let mut gp = driftfleet_estimate::Gp::new(*truth.grid(), truth.water().to_vec(), cfg.gp).unwrap();
            let t0 = Instant::now();
            gp.add(&batch).unwrap();
            let post = gp.posterior();
            let t1 = Instant::now();
            let known: Vec<KnownDrifter> = last
                .values()
                .take(drifters)
                .map(|&p| KnownDrifter {
                    last_fix: p,
                    remaining_life_s: cfg.drifter_life_s,
                })
                .collect();
            let reward = reward_map(
                &post.mean_field(),
                &post.variance,
                cfg.gp.kernel.variance,
                &known,
                &cfg.coverage,
            );
            let t2 = Instant::now();
            let vi = ValueIteration::new(*truth.grid(), truth.water(), &reward, ViParams { ..cfg.vi });
            std::hint::black_box(vi.value((0, 0)));
            let t3 = Instant::now();
            let stages = [t1 - t0, t2 - t1, t3 - t2].map(|d| d.as_secs_f64());
            for (b, s) in best.iter_mut().zip(stages) {
                *b = b.min(s);
            }
        }
        let total: f64 = best.iter().sum();
        totals.push(total);
        println!(
            "| {} | {first} | {:.0} | {:.1} | {:.0} | {:.0} |",
            drifters.min(last.len()),
            1e3 * best[0],
            1e3 * best[1],
            1e3 * best[2],
            1e3 * total
        );
    }
    println!(
        "\nWith {} drifters deployed (the ASV's time ran out before all 100 were) the update takes {:.2}× the 5-drifter update's time on the same samples (best of 3 each).\n",
        last.len(),
        totals[1] / totals[0]
    );
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        println!("fleet: benchmark");
        return;
    }
    let launch = !std::env::args().any(|a| a == "--no-launch");
    let fields: usize = arg("--fields").and_then(|f| f.parse().ok()).unwrap_or(5).clamp(1, 25);
    let dir = tempfile::tempdir().expect("a temporary directory");
    if std::env::args().any(|a| a == "--sharing") {
        // Sections 3 and 4 alone, on the in-memory 1 ASV + 100 scale run.
        let out = dir.path().join("1x100-mission");
        let args = SCALE_ARGS.map(|a| match a {
            "{asvs}" => "1",
            "{drifters}" => "100",
            a => a,
        });
        driftfleet(&["mission"], &args, &out);
        let rows = run::read_metrics(&out.join(run::METRICS)).unwrap();
        let batches: Vec<u64> = rows.windows(2).map(|w| w[1].samples - w[0].samples).collect();
        sharing_cost(dir.path(), &batches);
        same_sample_count(dir.path());
        return;
    }
    let batches = scale(dir.path(), launch);
    two_against_one(dir.path(), fields);
    sharing_cost(dir.path(), &batches);
    same_sample_count(dir.path());
}
