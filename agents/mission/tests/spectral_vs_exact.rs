//! The spectral GP (the default) against the exact one on real mission samples, by the
//! fast-mode criterion at every water cell: max |Δmean| ≤ 5e-3 m/s, RMS |Δmean| ≤ 1e-3 m/s,
//! max |ΔU|/σ² ≤ 1e-3. Missions are an hour long to keep the exact reference affordable.

use driftfleet_estimate::{Gp, Mode, Sample};
use driftfleet_mission::{MissionConfig, Strategy, run_mission};
use driftfleet_ocean::embedded;

fn check_field(k: usize) {
    let truth = embedded::norkyst(k).unwrap();
    let mut cfg = MissionConfig::paper(Strategy::AdaptiveDrifters, 5.0);
    cfg.asv_time_s = 3600.0;
    cfg.drifter_life_s = 3600.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    assert_eq!(cfg.gp.mode, Mode::SPECTRAL, "the mission's default is the spectral GP");
    let r = run_mission(&truth, &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
    for t_s in [1800.0, r.end_s] {
        let samples: Vec<Sample> = r.delivered.iter().filter(|d| d.t_s <= t_s).map(|d| d.sample).collect();
        let post = |mode| {
            let mut gp = Gp::new(
                *truth.grid(),
                truth.water().to_vec(),
                driftfleet_estimate::GpConfig { mode, ..cfg.gp },
            )
            .unwrap();
            gp.add(&samples).unwrap();
            gp.posterior()
        };
        let (max, rms, var) = post(Mode::SPECTRAL).criterion_against(&post(Mode::Exact), cfg.gp.kernel.variance);
        println!(
            "field {k}, t = {t_s:.0} s, N = {}: max {max:.2e}, rms {rms:.2e}, var {var:.2e}",
            samples.len()
        );
        assert!(
            max <= 5e-3 && rms <= 1e-3 && var <= 1e-3,
            "field {k} at {t_s} s (N = {}): max |Δmean| {max:.2e}, RMS {rms:.2e}, max |ΔU|/σ² {var:.2e}",
            samples.len()
        );
    }
}

#[test]
fn spectral_is_within_the_criterion_on_field_0() {
    check_field(0);
}

#[test]
fn spectral_is_within_the_criterion_on_field_6() {
    check_field(6);
}

#[test]
fn spectral_is_within_the_criterion_on_field_12() {
    check_field(12);
}

#[test]
fn spectral_is_within_the_criterion_on_field_18() {
    check_field(18);
}

#[test]
fn spectral_is_within_the_criterion_on_field_24() {
    check_field(24);
}
