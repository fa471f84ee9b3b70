//! The project's advection against OpenDrift's own trajectories (../shared/reference,
//! copied to tests/data/opendrift): Euler and OpenDrift's runge-kutta4 at dt 5 s for 4 h
//! must match every written point within 1e-3 m.

use driftfleet_formats::{field_csv, seeds_csv, trajectory_csv};
use driftfleet_ocean::advect::advect_batch;
use driftfleet_ocean::{Advection, Scheme, TrackPoint, catalog};
use driftfleet_test_support::{max_trajectory_difference_m, opendrift_file};

fn rows(scheme: Scheme) -> Vec<trajectory_csv::TrajectoryRow> {
    let field = field_csv::read(&opendrift_file("flow_field.csv")).unwrap();
    let seeds = seeds_csv::read(&opendrift_file("seeds.csv"), "x_m_opendrift", "y_m_opendrift").unwrap();
    let cfg = Advection::new(scheme, 5.0, 4.0 * 3600.0).unwrap();
    let starts: Vec<_> = seeds.iter().map(|s| s.p).collect();
    let tracks = advect_batch(&field, &starts, cfg);
    seeds
        .iter()
        .zip(&tracks)
        .flat_map(|(s, t)| {
            t.points
                .iter()
                .map(move |&point: &TrackPoint| trajectory_csv::TrajectoryRow { id: s.id, point })
        })
        .collect()
}

fn run(scheme: Scheme, reference: &str) -> f64 {
    let reference = trajectory_csv::read(&opendrift_file(reference)).unwrap();
    max_trajectory_difference_m(&rows(scheme), &reference).unwrap()
}

#[test]
fn euler_reproduces_opendrift_within_a_millimetre() {
    let d = run(Scheme::Euler, "traj_euler_dt5.csv");
    assert!(d < 1e-3, "max difference {d} m");
}

#[test]
fn opendrift_rk4_variant_reproduces_opendrift_within_a_millimetre() {
    let d = run(Scheme::OpenDriftRk4, "traj_rk4_dt5.csv");
    assert!(d < 1e-3, "max difference {d} m");
}

#[test]
fn classic_rk4_is_not_opendrifts_variant() {
    // The reference README: the two differ by up to ~4.2 m after 4 h at dt 5 s.
    // Compare at the times both have (their exits differ by a step for some particles).
    let reference = trajectory_csv::read(&opendrift_file("traj_rk4_dt5.csv")).unwrap();
    let ours = rows(Scheme::Rk4);
    let d = ours
        .iter()
        .filter_map(|a| {
            reference
                .iter()
                .find(|b| b.id == a.id && (b.point.t_s - a.point.t_s).abs() < 1e-6)
                .map(|b| a.point.p.distance_m(b.point.p))
        })
        .fold(0.0f64, f64::max);
    assert!(
        d > 0.5 && d < 20.0,
        "classic RK4 should differ from OpenDrift's variant by metres, got {d} m"
    );
}

#[test]
fn embedded_field_zero_is_the_reference_field() {
    let reference = field_csv::read(&opendrift_file("flow_field.csv")).unwrap();
    let embedded = catalog::build("norkyst:k=0,cols=153").unwrap();
    assert_eq!(embedded, reference);
}
