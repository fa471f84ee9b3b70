//! What path observations do: a drifter's displacement over its window assimilated as the
//! mean of the field along its path, against the same sample taken as a point at its
//! midpoint. Drifters-at-start missions (the strategy whose estimate the drifters carry)
//! on five NorKyst fields, with exact GPS fixes and windows of 5 s to 2 min, and with 2.5 m
//! GPS fixes (a real drifter's) and windows of 5 s, 60 s and auto. Printed per case: the
//! RMSE at 30 min and at the end of the ASV's time (means over the fields), the drifter
//! samples delivered, their median noise variance against σ², and the share that are path
//! rows. Two missions part ways at their first differing decision, so each case's own
//! samples are also assimilated both ways: the RMSE at the end of the same samples taken
//! as points and as paths.
//!
//! Run: `cargo bench -p driftfleet-mission --bench paths`

use driftfleet_estimate::{Gp, GpConfig, Sample};
use driftfleet_mission::{MissionConfig, SampleSource, Strategy, rmse, run_mission};
use driftfleet_ocean::{FlowField, embedded};

/// RMSE of the spectral posterior of `samples` with and without path observations.
fn both_ways(truth: &FlowField, cfg: GpConfig, samples: &[Sample]) -> [f64; 2] {
    [f64::INFINITY, cfg.path_min_l].map(|path_min_l| {
        let mut gp = Gp::new(*truth.grid(), truth.water().to_vec(), GpConfig { path_min_l, ..cfg }).expect("gp");
        gp.add(samples).expect("add");
        rmse(truth, &gp.posterior()).vector_mps
    })
}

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
        "{:<28} {:>12} {:>10} {:>16} {:>16} {:>7} {:>22}",
        "case", "RMSE 30 min", "RMSE end", "drifter samples", "median σn²/σ²", "paths", "same samples: pt / path"
    );
    for case in &cases {
        let (mut early, mut late, mut count, mut paths) = (0.0, 0.0, 0usize, 0usize);
        let mut replay = [0.0; 2];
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
            let upto: Vec<Sample> = r
                .delivered
                .iter()
                .filter(|d| d.t_s <= cfg.asv_time_s)
                .map(|d| d.sample)
                .collect();
            let gp = GpConfig {
                path_min_l: MissionConfig::paper(Strategy::DriftersAtStart, 5.0).gp.path_min_l,
                ..cfg.gp
            };
            let [pt, path] = both_ways(&truth, gp, &upto);
            replay[0] += pt;
            replay[1] += path;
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
            "{:<28} {:>12.4} {:>10.4} {:>16} {:>16.3} {:>6.0}% {:>13.4} / {:.4}",
            case.name,
            early / n,
            late / n,
            count,
            noise[noise.len() / 2],
            100.0 * paths as f64 / count.max(1) as f64,
            replay[0] / n,
            replay[1] / n
        );
    }
}
