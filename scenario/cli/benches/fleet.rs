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
//! 3. **What sharing costs**: bytes of a share message carrying one update's samples
//!    against the bytes of the spectral GP's statistics (what sending those instead would
//!    cost), for the update sizes of the scale runs.
//!
//! `cargo bench -p driftfleet --bench fleet [-- --no-launch] [-- --fields N]`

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
        let args = [
            "--field",
            "norkyst:7",
            "--strategy",
            "drifters-at-start",
            "--asv-time",
            "20min",
            "--drifter-life",
            "30min",
            "--asvs",
            asvs,
            "--drifters",
            drifters,
        ];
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

fn sharing_cost(batches: &[u64]) {
    use driftfleet_mission::msg::{Announced, Increment, Radio, ShareMsg, SharedSample};
    println!("## What sharing costs (bytes on the bus for one update's samples)\n");
    let grid = driftfleet_ocean::embedded::norkyst(7).unwrap();
    let cfg = driftfleet_mission::MissionConfig::paper(driftfleet_mission::Strategy::DriftersAtStart, 5.0);
    let mut gp = driftfleet_estimate::Gp::new(*grid.grid(), grid.water().to_vec(), cfg.gp).unwrap();
    gp.add(&[driftfleet_estimate::Sample::displacement(
        100.0, 100.0, 0.1, 0.0, 1e-4, 0.0,
    )])
    .unwrap();
    let statistics = gp.information().map_or(0, |i| i.bytes());
    let share_bytes = |n: usize| {
        let sample = SharedSample {
            source: driftfleet_mission::SampleSource::Drifter(7),
            sample: driftfleet_mission::msg::SampleMsg {
                x_m: 101.3,
                y_m: 250.7,
                u_mps: 0.13,
                v_mps: -0.02,
                noise_var: 4.1e-3,
                dt_s: 5.0,
                t_s: 600.0,
            },
        };
        let msg = Radio::Share(Box::new(ShareMsg {
            from: 1,
            increments: vec![Increment {
                seq: 9,
                samples: vec![sample; n],
            }],
            ack_through: 8,
            plan: Announced {
                plan: 12,
                at: (40, 30),
                cells: vec![(41, 31); 15],
                drop: None,
                done: false,
            },
            drifters: Vec::new(),
        }));
        driftfleet_bus::codec::encode_postcard("default", &msg).unwrap().len()
    };
    let mut sorted = batches.to_vec();
    sorted.sort_unstable();
    let pick = |q: f64| {
        sorted
            .get(((sorted.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(0)
    };
    println!("| samples in the update | share message (bytes) | the spectral statistics (bytes) |");
    println!("|---|---|---|");
    for (what, n) in [
        ("median", pick(0.5)),
        ("90th percentile", pick(0.9)),
        ("largest", pick(1.0)),
    ] {
        println!(
            "| {n} ({what} of the scale runs) | {} | {statistics} |",
            share_bytes(n as usize)
        );
    }
    let per_sample = (share_bytes(1001) - share_bytes(1)) as f64 / 1000.0;
    println!(
        "\nA sample costs {per_sample:.1} bytes in a share; the statistics cost as much as {:.0} samples.\n",
        statistics as f64 / per_sample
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
    let batches = scale(dir.path(), launch);
    two_against_one(dir.path(), fields);
    sharing_cost(&batches);
}
