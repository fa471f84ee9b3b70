//! The spectral GP's cost and its distance from the exact posterior, on a mission-scale
//! sample set (`mission_like::samples`: an ASV walk with repeats and 21+ drifter tracks from
//! the true drifter model, each sample with its own noise) on NorKyst field 18, at the
//! project's defaults (SE, σ² = 0.025, l = 20 m, the sample-mean prior).
//!
//! Printed, in order:
//! 1. Accuracy against exact at N = 2,000 and 8,000 for Ω l from 4 to 6 and paddings of
//!    1.5 to 3 l, by the fast criterion (max |Δmean|, RMS |Δmean| in m/s, max |ΔU|/σ²).
//! 2. Speed, median of 5 runs: from scratch (build and read the whole posterior), +100
//!    mission-like samples (the set's next 100: many tracks and the ASV) and +100 of one
//!    drifter track (a compact batch), each added to the built state and the posterior
//!    read; the peak memory a build from scratch takes above what the process held; the exact engine beside it
//!    once (at 20,000 only with `--exact-20000`: 14 GiB, several minutes).
//! 3. The exact sums' share of a +100 update, and the statistics' size.
//! 4. The path-row configuration (every drifter sample the mean along its path).
//! 5. Matérn 3/2 and 5/2: accuracy against their exact posteriors at N = 2,000 for Ω l up
//!    to 12, and their speed from scratch at 20,000.
//!
//! Run: `cargo bench -p driftfleet-estimate --bench assimilation [-- --exact-20000] [-- --quick]`
//! (`--quick`: N = 2,000 and 8,000 only, 3 runs).

use std::time::Instant;

use driftfleet_estimate::{Family, Gp, GpConfig, Kernel, Mode, Posterior, Resolution, Sample, mission_like};
use driftfleet_ocean::{FlowField, embedded};

fn passes((max, rms, var): (f64, f64, f64)) -> &'static str {
    if max <= 5e-3 && rms <= 1e-3 && var <= 1e-3 {
        "pass"
    } else {
        "FAIL"
    }
}

/// Resets the process's peak resident set (Linux), so the next reading is this phase's.
fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

/// A line of /proc/self/status in MiB.
fn status_mib(key: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(key))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kib| kib / 1024.0)
}

/// Peak resident set since the last reset (MiB).
fn peak_mib() -> f64 {
    status_mib("VmHWM:")
}

/// Resident set now (MiB).
fn rss_mib() -> f64 {
    status_mib("VmRSS:")
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Bench {
    field: FlowField,
    runs: usize,
}

impl Bench {
    fn gp(&self, cfg: GpConfig, samples: &[Sample]) -> Gp {
        let mut gp = Gp::new(*self.field.grid(), self.field.water().to_vec(), cfg).expect("gp");
        gp.add(samples).expect("add");
        gp
    }

    fn posterior(&self, cfg: GpConfig, samples: &[Sample]) -> Posterior {
        self.gp(cfg, samples).posterior()
    }

    /// Median wall time (s) of `f` over the runs, each on a fresh clone of `base`.
    fn time_add(&self, base: &Gp, batch: &[Sample]) -> f64 {
        median(
            (0..self.runs)
                .map(|_| {
                    let mut gp = base.clone();
                    let t = Instant::now();
                    gp.add(batch).expect("add");
                    drop(gp.posterior());
                    t.elapsed().as_secs_f64()
                })
                .collect(),
        )
    }

    /// Median time from scratch, and the peak memory a build takes above what the process
    /// held before it (the GP's own: the process keeps earlier phases' freed memory).
    fn time_scratch(&self, cfg: GpConfig, samples: &[Sample]) -> (f64, f64) {
        reset_peak();
        let before = rss_mib();
        let mut times = Vec::new();
        for _ in 0..self.runs {
            let t = Instant::now();
            drop(self.posterior(cfg, samples));
            times.push(t.elapsed().as_secs_f64());
        }
        (median(times), peak_mib() - before)
    }
}

fn spectral(cfg: GpConfig, omega_l: f64, pad_l: f64) -> GpConfig {
    GpConfig {
        mode: Mode::Spectral(Resolution { omega_l, pad_l }),
        ..cfg
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let exact_big = args.iter().any(|a| a == "--exact-20000");
    let quick = args.iter().any(|a| a == "--quick");
    let field = embedded::norkyst(18).expect("embedded field");
    let g = *field.grid();
    let cfg = GpConfig::new(g.cell_size_m);
    let b = Bench {
        field: field.clone(),
        runs: if quick { 3 } else { 5 },
    };
    let sizes: Vec<usize> = if quick {
        vec![2000, 8000]
    } else {
        vec![2000, 8000, 20_000]
    };
    let t = Instant::now();
    let set = mission_like::samples(&field, 20_100, 7);
    let track = mission_like::track(&field, g.cell_centre(40, 30), 99);
    println!(
        "assimilation benchmark: norkyst:18, {} × {} grid ({} water cells), {} threads; mission-like set of {} samples, a compact track of {} ({:.1} s to make)",
        g.cols,
        g.rows,
        field.water().iter().filter(|w| **w).count(),
        rayon::current_num_threads(),
        set.len(),
        track.len(),
        t.elapsed().as_secs_f64()
    );
    let basis = Gp::new(g, field.water().to_vec(), cfg).expect("gp");
    println!(
        "defaults: SE, σ² = {}, l = {} m, Ω l = {}, padding {} l: m = {} basis functions",
        cfg.kernel.variance,
        cfg.kernel.length_scale_m,
        Resolution::DEFAULT.omega_l,
        Resolution::DEFAULT.pad_l,
        basis.rows()
    );
    drop(basis);
    let exact_cfg = GpConfig {
        mode: Mode::Exact,
        ..cfg
    };
    let s2 = cfg.kernel.variance;

    println!("\n1. accuracy against exact (max |Δmean| m/s, RMS |Δmean| m/s, max |ΔU|/σ²)");
    println!(
        "{:>6} {:>6} {:>6} {:>6} {:>11} {:>11} {:>11}",
        "N", "Ω l", "pad l", "m", "max", "rms", "var"
    );
    for &n in &[2000usize, 8000] {
        let exact = b.posterior(exact_cfg, &set[..n]);
        let mut cases: Vec<(f64, f64)> = [4.0, 4.5, 4.6, 4.7, 4.8, 5.0, 5.5, 6.0]
            .iter()
            .map(|&w| (w, 2.25))
            .collect();
        cases.extend([(5.0, 1.5), (5.0, 3.0)]);
        for (omega_l, pad_l) in cases {
            let c = spectral(cfg, omega_l, pad_l);
            let gp = b.gp(c, &set[..n]);
            let crit = gp.posterior().criterion_against(&exact, s2);
            println!(
                "{n:>6} {omega_l:>6} {pad_l:>6} {:>6} {:>11.2e} {:>11.2e} {:>11.2e} {}",
                gp.rows(),
                crit.0,
                crit.1,
                crit.2,
                passes(crit)
            );
        }
    }

    println!(
        "\n2. speed (median of {} runs; +100 added to the built state, posterior read)",
        b.runs
    );
    println!(
        "{:>7} {:<9} {:>13} {:>17} {:>15} {:>16} {:>6}",
        "N", "mode", "scratch (ms)", "+100 mixed (ms)", "+100 track (ms)", "GP's peak (MiB)", "rank"
    );
    for &n in &sizes {
        let (base, mixed) = (&set[..n], &set[n..n + 100]);
        let compact = &track[..100];
        let (scratch, peak) = b.time_scratch(cfg, base);
        let built = b.gp(cfg, base);
        let t_mixed = b.time_add(&built, mixed);
        let mut probe = built.clone();
        probe.add(mixed).expect("add");
        let rank_mixed = probe.spectral_counters().map_or(0, |c| c.2);
        let t_compact = b.time_add(&built, compact);
        let mut probe = built.clone();
        probe.add(compact).expect("add");
        let rank_compact = probe.spectral_counters().map_or(0, |c| c.2);
        println!(
            "{n:>7} {:<9} {:>13.1} {:>17.1} {:>15.1} {:>16.0} {rank_mixed}/{rank_compact}",
            "spectral",
            scratch * 1e3,
            t_mixed * 1e3,
            t_compact * 1e3,
            peak,
        );
        if n <= 8000 || exact_big {
            reset_peak();
            let before = rss_mib();
            let t = Instant::now();
            let mut e = Gp::new(g, field.water().to_vec(), exact_cfg).expect("gp");
            e.add(base).expect("add");
            drop(e.posterior());
            let scratch = t.elapsed().as_secs_f64();
            let t = Instant::now();
            e.add(mixed).expect("add");
            drop(e.posterior());
            let inc = t.elapsed().as_secs_f64();
            println!(
                "{n:>7} {:<9} {:>13.1} {:>17.1} {:>15} {:>16.0}",
                "exact",
                scratch * 1e3,
                inc * 1e3,
                "",
                peak_mib() - before
            );
        }
    }

    let n = *sizes.last().expect("a size");
    println!("\n3. the exact sums, at N = {n}");
    {
        let built = b.gp(cfg, &set[..n]);
        let info = built.information().expect("spectral").clone();
        let mixed = &set[n..n + 100];
        let sums = median(
            (0..b.runs)
                .map(|_| {
                    let mut i = info.clone();
                    let t = Instant::now();
                    i.add(mixed).expect("add");
                    t.elapsed().as_secs_f64()
                })
                .collect(),
        );
        let whole = b.time_add(&built, mixed);
        println!(
            "+100 mixed: the statistics' exact sums {:.2} ms of the update's {:.1} ms ({:.1} %); statistics {:.0} kB",
            sums * 1e3,
            whole * 1e3,
            100.0 * sums / whole,
            info.bytes() as f64 / 1e3
        );
        let (a, c) = set[..n].split_at(n / 2);
        let t = Instant::now();
        let mut first = b.gp(cfg, c);
        first
            .merge(b.gp(cfg, a).information().expect("spectral"))
            .expect("merge");
        let merged = t.elapsed().as_secs_f64();
        println!(
            "two halves, the second built first, merged and rebuilt: the same statistics as all at once: {} ({:.2} s for both halves and the merge)",
            first.information() == built.information(),
            merged
        );
    }

    println!("\n4. path rows: every drifter sample the mean along its path (path_min_l = 0)");
    {
        let paths = GpConfig { path_min_l: 0.0, ..cfg };
        for &n in &sizes {
            let (scratch, peak) = b.time_scratch(paths, &set[..n]);
            let built = b.gp(paths, &set[..n]);
            let t_mixed = b.time_add(&built, &set[n..n + 100]);
            println!(
                "N = {n:>6}: from scratch {:.1} ms, +100 mixed {:.1} ms, peak {peak:.0} MiB ({} path rows)",
                scratch * 1e3,
                t_mixed * 1e3,
                built.information().map_or(0, |i| i.paths())
            );
        }
    }

    println!("\n5. Matérn kernels against their exact posteriors at N = 2,000, and their speed");
    for family in [Family::Matern32, Family::Matern52] {
        let kernel = Kernel { family, ..cfg.kernel };
        let k_cfg = GpConfig { kernel, ..cfg };
        let exact = b.posterior(
            GpConfig {
                mode: Mode::Exact,
                ..k_cfg
            },
            &set[..2000],
        );
        for omega_l in [5.0, 8.0, 10.0, 12.0] {
            let c = spectral(k_cfg, omega_l, 2.25);
            let t = Instant::now();
            let gp = b.gp(c, &set[..2000]);
            let post = gp.posterior();
            let took = t.elapsed().as_secs_f64();
            let crit = post.criterion_against(&exact, s2);
            println!(
                "{:<9} Ω l = {omega_l:>4}: m = {:>6}, max {:.2e}, rms {:.2e}, var {:.2e} {} ({:.2} s at N = 2,000)",
                family.name(),
                gp.rows(),
                crit.0,
                crit.1,
                crit.2,
                passes(crit),
                took
            );
        }
        let (scratch, peak) = b.time_scratch(spectral(k_cfg, Resolution::DEFAULT.omega_l, 2.25), &set[..n]);
        println!(
            "{:<9} at the default Ω l, N = {n}: from scratch {:.1} ms, peak {peak:.0} MiB",
            family.name(),
            scratch * 1e3
        );
    }
}
