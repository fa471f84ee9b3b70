//! The smallest Ω l within the fast criterion on the tests' sets: the spectral GP (fed as a
//! mission feeds it: half at once, then batches of 100) against the exact one on the
//! sample sets of `tests/spectral_vs_exact.rs` (hour-long adaptive-drifters missions on
//! fields 0, 6, 12, 18 and 24, at 30 min and at the end) and of `driftfleet-estimate`'s
//! `tests/accuracy.rs` (mission-like sets of 2,000 and 8,000 samples), for Ω l from 4.5 to 5;
//! with `--big` also a mission-like set of 20,000 (the exact posterior takes 14 GiB).
//! Per Ω l, the worst of each criterion number over the sets.
//!
//! Run: `cargo bench -p driftfleet-mission --bench omega [-- --big]` (`--only-big`: the
//! 20,000-sample set alone, at Ω l 4.8 to 5).
use driftfleet_estimate::{Gp, GpConfig, Mode, Resolution, Sample, mission_like};
use driftfleet_mission::{MissionConfig, Strategy, run_mission};
use driftfleet_ocean::embedded;
fn main() {
    let only_big = std::env::args().any(|a| a == "--only-big");
    let omegas: Vec<f64> = if only_big {
        vec![4.8, 4.9, 5.0]
    } else {
        vec![4.5, 4.6, 4.7, 4.8, 4.9, 5.0]
    };
    let mut sets: Vec<(String, usize, Vec<Sample>)> = Vec::new();
    for k in if only_big { vec![] } else { vec![0usize, 6, 12, 18, 24] } {
        let truth = embedded::norkyst(k).unwrap();
        let mut cfg = MissionConfig::paper(Strategy::AdaptiveDrifters, 5.0);
        cfg.asv_time_s = 3600.0;
        cfg.drifter_life_s = 3600.0;
        cfg.proposals.horizon_s = cfg.drifter_life_s;
        let r = run_mission(&truth, &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
        for t in [1800.0, r.end_s] {
            sets.push((
                format!("mission f{k} t{t:.0}"),
                k,
                r.delivered.iter().filter(|d| d.t_s <= t).map(|d| d.sample).collect(),
            ));
        }
    }
    if !only_big {
        sets.push((
            "mission_like f0 2000".into(),
            0,
            mission_like::samples(&embedded::norkyst(0).unwrap(), 2000, 3),
        ));
        sets.push((
            "mission_like f12 8000".into(),
            12,
            mission_like::samples(&embedded::norkyst(12).unwrap(), 8000, 3),
        ));
    }
    if std::env::args().any(|a| a == "--big" || a == "--only-big") {
        sets.push((
            "mission_like f18 20000".into(),
            18,
            mission_like::samples(&embedded::norkyst(18).unwrap(), 20000, 7),
        ));
    }
    let mut worst = vec![(0.0f64, 0.0f64, 0.0f64); omegas.len()];
    for (name, k, s) in &sets {
        let f = embedded::norkyst(*k).unwrap();
        let cfg = GpConfig::new(5.0);
        let mut e = Gp::new(
            *f.grid(),
            f.water().to_vec(),
            GpConfig {
                mode: Mode::Exact,
                ..cfg
            },
        )
        .unwrap();
        e.add(s).unwrap();
        let ep = e.posterior();
        drop(e);
        for (i, &w) in omegas.iter().enumerate() {
            let c = GpConfig {
                mode: Mode::Spectral(Resolution {
                    omega_l: w,
                    pad_l: 2.25,
                }),
                ..cfg
            };
            let mut g = Gp::new(*f.grid(), f.water().to_vec(), c).unwrap();
            g.add(&s[..s.len() / 2]).unwrap();
            for ch in s[s.len() / 2..].chunks(100) {
                g.add(ch).unwrap();
            }
            let (a, b, v) = g.posterior().criterion_against(&ep, cfg.kernel.variance);
            println!(
                "{name} N={} Ω l {w}: m {} max {a:.2e} rms {b:.2e} var {v:.2e}",
                s.len(),
                g.rows()
            );
            worst[i] = (worst[i].0.max(a), worst[i].1.max(b), worst[i].2.max(v));
        }
    }
    for (i, &w) in omegas.iter().enumerate() {
        let (a, b, v) = worst[i];
        println!(
            "Ω l {w}: worst max {a:.2e} rms {b:.2e} var {v:.2e} {}",
            if a <= 5e-3 && b <= 1e-3 && v <= 1e-3 {
                "pass"
            } else {
                "FAIL"
            }
        );
    }
}
