//! What path observations do: a drifter's displacement over its window assimilated as the
//! mean of the field along its path, against the same sample taken as a point at its
//! midpoint. Drifters-at-start missions (the strategy whose estimate the drifters carry)
//! on five NorKyst fields, with exact GPS fixes and windows of 5 s to 2 min, and with 2.5 m
//! GPS fixes (a real drifter's) and windows of 5 s, 60 s and auto. Printed per case: the
//! RMSE at 30 min and at the end of the ASV's time (means over the fields), the drifter
//! samples delivered, their median noise variance against σ², and the share that are path
//! rows.
//!
//! Run: `cargo bench -p driftfleet-mission --bench paths`

use driftfleet_mission::{MissionConfig, SampleSource, Strategy, run_mission};
use driftfleet_ocean::embedded;

struct Case {
    name: &'static str,
    gps_m: f64,
    window_s: Option<f64>,
    paths: bool,
}

fn main() {
    let fields = [0usize, 6, 12, 18, 24];
    let cases = [
        Case {
            name: "exact fixes, 5 s window",
            gps_m: 0.0,
            window_s: Some(5.0),
            paths: true,
        },
        Case {
            name: "exact fixes, 60 s, points",
            gps_m: 0.0,
            window_s: Some(60.0),
            paths: false,
        },
        Case {
            name: "exact fixes, 60 s, paths",
            gps_m: 0.0,
            window_s: Some(60.0),
            paths: true,
        },
        Case {
            name: "exact fixes, 120 s, points",
            gps_m: 0.0,
            window_s: Some(120.0),
            paths: false,
        },
        Case {
            name: "exact fixes, 120 s, paths",
            gps_m: 0.0,
            window_s: Some(120.0),
            paths: true,
        },
        Case {
            name: "2.5 m fixes, 5 s window",
            gps_m: 2.5,
            window_s: Some(5.0),
            paths: true,
        },
        Case {
            name: "2.5 m fixes, 60 s, points",
            gps_m: 2.5,
            window_s: Some(60.0),
            paths: false,
        },
        Case {
            name: "2.5 m fixes, 60 s, paths",
            gps_m: 2.5,
            window_s: Some(60.0),
            paths: true,
        },
        Case {
            name: "2.5 m fixes, auto, points",
            gps_m: 2.5,
            window_s: None,
            paths: false,
        },
        Case {
            name: "2.5 m fixes, auto, paths",
            gps_m: 2.5,
            window_s: None,
            paths: true,
        },
    ];
    println!(
        "path observations: drifters-at-start, 5 drifters, fields {fields:?}; σ² = {}",
        MissionConfig::paper(Strategy::DriftersAtStart, 5.0).gp.kernel.variance
    );
    println!(
        "{:<28} {:>12} {:>10} {:>16} {:>16} {:>7}",
        "case", "RMSE 30 min", "RMSE end", "drifter samples", "median σn²/σ²", "paths"
    );
    for case in &cases {
        let (mut early, mut late, mut count, mut paths) = (0.0, 0.0, 0usize, 0usize);
        let mut noise = Vec::new();
        for &k in &fields {
            let truth = embedded::norkyst(k).expect("embedded");
            let mut cfg = MissionConfig::paper(Strategy::DriftersAtStart, truth.grid().cell_size_m);
            cfg.gps_noise_m = case.gps_m;
            cfg.noise.gps_sd_m = case.gps_m;
            cfg.sample_window_s = case.window_s;
            if !case.paths {
                cfg.gp.path_min_l = f64::INFINITY;
            }
            let r = run_mission(&truth, &cfg, Box::new(|| 0.0), &mut |_| {}).expect("mission");
            early += r.rmse_at(1800.0).expect("an update by 30 min");
            late += r.rmse_at(cfg.asv_time_s).expect("an update by the end");
            for d in r
                .delivered
                .iter()
                .filter(|d| matches!(d.source, SampleSource::Drifter(_)))
            {
                count += 1;
                noise.push(d.sample.noise_var / cfg.gp.kernel.variance);
                if case.paths && d.sample.path_length_m() >= cfg.gp.path_min_m() {
                    paths += 1;
                }
            }
        }
        noise.sort_by(f64::total_cmp);
        let n = fields.len() as f64;
        println!(
            "{:<28} {:>12.4} {:>10.4} {:>16} {:>16.3} {:>6.0}%",
            case.name,
            early / n,
            late / n,
            count,
            noise[noise.len() / 2],
            100.0 * paths as f64 / count.max(1) as f64
        );
    }
}
