//! The spectral GP (the default) against the exact one on real mission samples, by the
//! fast-mode criterion at every water cell: max |Δmean| ≤ 5e-3 m/s, RMS |Δmean| ≤ 1e-3 m/s,
//! max |ΔU|/σ² ≤ 1e-3. Missions are an hour long to keep the exact reference affordable.

use driftfleet_estimate::{Gp, Mode, Posterior, Sample};
use driftfleet_mission::{MissionConfig, Strategy, run_mission};
use driftfleet_ocean::embedded;

fn criterion(fast: &Posterior, exact: &Posterior, prior_var: f64) -> (f64, f64, f64) {
    let (mut max, mut sq, mut n, mut var) = (0.0f64, 0.0, 0usize, 0.0f64);
    for k in (0..exact.grid.len()).filter(|&k| exact.water[k]) {
        let (du, dv) = (fast.mean_u[k] - exact.mean_u[k], fast.mean_v[k] - exact.mean_v[k]);
        max = max.max(du.abs()).max(dv.abs());
        sq += du * du + dv * dv;
        n += 2;
        var = var.max((fast.variance[k] - exact.variance[k]).abs() / prior_var);
    }
    (max, (sq / n as f64).sqrt(), var)
}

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
        let (max, rms, var) = criterion(&post(Mode::SPECTRAL), &post(Mode::Exact), cfg.gp.kernel.variance);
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
