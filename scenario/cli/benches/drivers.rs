//! The three drivers side by side on the default mission (NorKyst field 0, adaptive
//! ASV with 5 drifters, F_n = 15, 2 h): `driftfleet mission` (the in-memory driver),
//! `driftfleet run` (every agent on its own Zenoh session in one process) and
//! `driftfleet launch --processes` (a router and one process per agent, with and without
//! checkpoints, with every agent the router's client over TCP, and over mutual TLS with
//! the router enforcing the fleet's access control, every agent its client:
//! docs/security.md), each timed
//! as a whole command, with the traffic through the bus and a check that all three
//! wrote the same results.
//!
//! `cargo bench -p driftfleet --bench drivers [-- --reps N] [-- --links SPEC]`

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Instant;

const EXE: &str = env!("CARGO_BIN_EXE_driftfleet");

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

/// The default mission's settings, as every driver is given them.
fn mission(links: &str) -> [&str; 8] {
    [
        "--field",
        "norkyst:0",
        "--strategy",
        "adaptive-drifters",
        "--fn",
        "15",
        "--links",
        links,
    ]
}

fn run(head: &[&str], links: &str, out: &Path) -> f64 {
    let started = Instant::now();
    let status = Command::new(EXE)
        .args(head)
        .args(mission(links))
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .status()
        .expect("starting driftfleet");
    assert!(status.success(), "{head:?} failed");
    started.elapsed().as_secs_f64()
}

fn bus(path: &Path) -> driftfleet_formats::run::BusReport {
    driftfleet_formats::run::read_bus(path).unwrap_or_else(|e| panic!("{e}"))
}

/// Envelopes put on the bus, summed over the run's bus reports.
fn envelopes(out: &Path) -> u64 {
    std::fs::read_dir(out)
        .expect("the output directory")
        .filter_map(Result::ok)
        .filter(|e| {
            let n = e.file_name().to_string_lossy().to_string();
            n.starts_with("bus") && n.ends_with(".json")
        })
        .map(|e| bus(&e.path()).envelopes)
        .sum()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        println!("drivers: benchmark");
        return;
    }
    let reps: usize = arg("--reps").and_then(|r| r.parse().ok()).unwrap_or(1).max(1);
    let links = arg("--links").unwrap_or_else(|| "ideal".into());
    let dir = tempfile::tempdir().expect("a temporary directory");
    let certs = dir.path().join("certs");
    driftfleet_test_support::Exe(EXE).fleet_certs(&mission(&links), &certs);
    let certs = certs.display().to_string();
    let drivers: [(&str, &[&str]); 6] = [
        ("in-memory (mission)", &["mission"]),
        ("one process (run)", &["run"]),
        ("processes (launch)", &["launch", "--processes"]),
        (
            "launch, no checkpoints",
            &["launch", "--processes", "--checkpoint-every", "0"],
        ),
        ("launch, TCP clients", &["launch", "--processes", "--clients"]),
        ("launch, TLS + ACL", &["launch", "--processes", "--certs", &certs]),
    ];
    let mut walls = vec![Vec::new(); drivers.len()];
    let mut traffic = vec![(0u64, 0u64); drivers.len()];
    let mut reference = None;
    // Interleaved, so that a slow spell of the machine hits every driver alike.
    for rep in 0..reps {
        for (k, (name, head)) in drivers.iter().enumerate() {
            let out = dir.path().join(format!("{k}-{rep}"));
            let wall = run(head, &links, &out);
            walls[k].push(wall);
            if k > 0 {
                let steps = bus(&out.join(if k == 1 { "bus.json" } else { "bus-clock.json" }))
                    .lockstep_steps
                    .expect("a lockstep run counts its steps");
                traffic[k] = (envelopes(&out), steps);
            }
            let r = driftfleet_test_support::deterministic_outputs(&out);
            match &reference {
                None => reference = Some(r),
                Some(reference) => assert!(
                    &r == reference,
                    "{name} wrote other results than the in-memory driver (metrics, samples, drifters or links)"
                ),
            }
            eprintln!("rep {rep}: {name} {wall:.1} s");
        }
    }
    let base = median(&mut walls[0].clone());
    println!(
        "default mission (norkyst:0, adaptive-drifters, F_n = 15, 2 h), links {links}, {reps} rep(s), median wall of the whole command:"
    );
    println!(
        "{:<22} {:>8} {:>8} {:>10} {:>12} {:>10} {:>16}",
        "driver", "wall_s", "ratio", "envelopes", "envelopes/s", "steps", "overhead_us/step"
    );
    for (k, (name, _)) in drivers.iter().enumerate() {
        let wall = median(&mut walls[k]);
        let (env, steps) = traffic[k];
        // What the driver adds to the science, per lockstep step.
        let (eps, steps_text, over) = if k == 0 {
            ("-".to_string(), "-".to_string(), "-".to_string())
        } else {
            (
                format!("{:.0}", env as f64 / wall),
                steps.to_string(),
                format!("{:.0}", (wall - base) / steps.max(1) as f64 * 1e6),
            )
        };
        println!(
            "{name:<22} {wall:>8.1} {:>7.2}× {:>10} {eps:>12} {steps_text:>10} {over:>16}",
            wall / base,
            if k == 0 { "-".to_string() } else { env.to_string() }
        );
    }
    let (mesh, clients, tls) = (median(&mut walls[2]), median(&mut walls[4]), median(&mut walls[5]));
    println!(
        "mutual TLS with access control against TCP, every agent the router's client in both: {:.2}× the wall time ({:.2}× a TCP mesh of peers, launch's default)",
        tls / clients,
        tls / mesh
    );
    println!("all six wrote identical metrics (wall-time columns aside), samples, drifters and links");
    // What launch's agents keep to be started again (every 4096 records by default).
    println!("launch's state folder at the end (rep 0): per agent, checkpoint bytes and journal records since it");
    let state = dir.path().join("2-0").join("state");
    let mut files: Vec<_> = std::fs::read_dir(&state)
        .expect("launch's state folder")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "journal"))
        .collect();
    files.sort();
    for journal in files {
        let records = driftfleet_runtime::journal::records_in(&journal).unwrap_or_else(|e| panic!("{e}"));
        let cp = std::fs::metadata(driftfleet_runtime::journal::checkpoint_beside(&journal))
            .map_or("none".to_string(), |m| m.len().to_string());
        let role = journal
            .file_stem()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_default();
        println!("  {role:<12} checkpoint {cp:>10} B   journal {records:>6} records");
    }
}
