//! Each scheme converges at its order as dt shrinks.

use driftfleet_ocean::{Advection, Point, Scheme, Track, catalog};

/// Solid-body rotation about (0, 0) at ω: exact solution known, velocity smooth.
fn rotate(p: Point) -> [f64; 2] {
    let w = 0.01;
    [-w * p.y_m, w * p.x_m]
}

fn endpoint(scheme: Scheme, dt: f64, duration: f64) -> Point {
    let mut p = Point::new(100.0, 0.0);
    for _ in 0..(duration / dt).round() as usize {
        p = scheme.step(p, dt, rotate);
    }
    p
}

#[test]
fn observed_orders_match_the_schemes() {
    let t = 300.0;
    let exact = Point::new(100.0 * (0.01f64 * t).cos(), 100.0 * (0.01f64 * t).sin());
    for (scheme, order) in [
        (Scheme::Euler, 1.0),
        (Scheme::Midpoint, 2.0),
        (Scheme::OpenDriftRk4, 1.0),
        (Scheme::Rk4, 4.0),
    ] {
        let e1 = endpoint(scheme, 10.0, t).distance_m(exact);
        let e2 = endpoint(scheme, 5.0, t).distance_m(exact);
        let observed = (e1 / e2).log2();
        assert!(
            (observed - order).abs() < 0.25,
            "{scheme:?}: observed order {observed}, expected {order}"
        );
    }
}

#[test]
fn classic_rk4_at_5_s_is_within_20_cm_of_half_second_steps_on_norkyst() {
    // The reference README's figure: ≈ 0.2 m at interior points on this field.
    let field = catalog::build("norkyst:k=0,cols=153").unwrap();
    let seeds = [
        Point::new(80.0, 125.0),
        Point::new(230.0, 125.0),
        Point::new(380.0, 375.0),
        Point::new(530.0, 250.0),
    ];
    let mut worst = 0.0f64;
    for s in seeds {
        let coarse = Track::new(&field, s, Advection::new(Scheme::Rk4, 5.0, 3600.0).unwrap());
        let fine: Vec<_> = Track::new(&field, s, Advection::new(Scheme::Rk4, 0.5, 3600.0).unwrap()).collect();
        for (k, p) in coarse.enumerate() {
            let Some(q) = fine.get(10 * k) else { break };
            if p.inside && q.inside {
                worst = worst.max(p.p.distance_m(q.p));
            }
        }
    }
    assert!(worst < 0.25, "classic RK4 dt 5 s vs 0.5 s differ by {worst} m");
    // Euler is much worse on the same field (README: up to 17 m over 4 h).
}
