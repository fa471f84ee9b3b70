//! A planner on board chooses between sending an increment's samples and their statistics
//! by `Payload::wire_bytes`, which counts bytes as the codec writes them without encoding
//! (the science knows no codec). Here it is checked against the codec on a real model, and
//! the choice is checked to be the smaller on either side of the crossover.

use driftfleet_bus::codec::Blob;
use driftfleet_estimate::{Gp, Sample};
use driftfleet_mission::msg::{Payload, SampleMsg, SharedSample};
use driftfleet_mission::{MissionConfig, SampleSource, Strategy};

/// `n` samples, a third the ASVs' readings, the rest drifters' displacements over `dt_s`.
fn shared(n: usize, dt_s: f64) -> Vec<SharedSample> {
    (0..n)
        .map(|k| {
            let f = k as f64;
            SharedSample {
                source: if k % 3 == 0 {
                    SampleSource::Asv((k % 70) as u32)
                } else {
                    SampleSource::Drifter((k * 37 % 300) as u32)
                },
                sample: SampleMsg {
                    x_m: 25.0 + (f * 41.3) % 7_000.0,
                    y_m: 25.0 + (f * 17.9) % 4_500.0,
                    u_mps: 0.4 * (f * 0.37).sin(),
                    v_mps: -0.3 * (f * 0.11).cos(),
                    noise_var: if k % 3 == 0 { 1e-4 } else { 2.5e-3 },
                    dt_s: if k % 3 == 0 { 0.0 } else { dt_s },
                    t_s: 60.0 + f,
                },
            }
        })
        .collect()
}

#[test]
fn a_shares_size_rule_counts_bytes_as_the_codec_writes_them() {
    let truth = driftfleet_ocean::embedded::norkyst(7).unwrap();
    let cfg = MissionConfig::paper(Strategy::DriftersAtStart, 5.0);
    let gp = Gp::new(*truth.grid(), truth.water().to_vec(), cfg.gp).unwrap();
    let encoded = |p: &Payload| Blob::encode(p).unwrap().0.len();
    // Drifters fixing every 5 s make point samples; over 10 min they make paths, whose
    // statistics carry the whole packed Gram (m(m+1)/2 sums).
    let mut bytes = std::collections::BTreeMap::new();
    for (n, dt_s) in [(0, 5.0), (1, 5.0), (300, 5.0), (6_000, 5.0), (6_000, 600.0)] {
        let samples = shared(n, dt_s);
        let batch: Vec<Sample> = samples.iter().map(|s| s.sample.sample()).collect();
        let statistics = gp.statistics_of(&batch).unwrap().expect("the default GP is spectral");
        let pair = [Payload::Samples(samples), Payload::Statistics(Box::new(statistics))].map(|p| {
            assert_eq!(p.wire_bytes(), encoded(&p), "{n} samples over {dt_s} s");
            p.wire_bytes()
        });
        bytes.insert((n, dt_s as u32), pair);
    }
    println!("(samples, dt) → [as samples, as statistics] bytes: {bytes:?}");
    // A few hundred point samples are fewer bytes than their statistics, thousands more;
    // with paths among them the statistics are the larger by far.
    let [s, st] = bytes[&(300, 5)];
    assert!(s < st, "300 samples: {s} against {st}");
    let [s, st] = bytes[&(6_000, 5)];
    assert!(s > st, "6,000 point samples: {s} against {st}");
    let [s, st] = bytes[&(6_000, 600)];
    assert!(s < st / 10, "6,000 samples with paths: {s} against {st}");
}
