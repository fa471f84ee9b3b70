//! Synthetic flow fields for tests and stress runs. All but `uniform` derive from a
//! streamfunction ψ (u = −∂ψ/∂y, v = ∂ψ/∂x), so they are divergence-free; all are water
//! everywhere (add land with [`FlowField::with_land`]).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;

use crate::{FlowField, Grid, OceanError, Point};

fn check(name: &'static str, value: f64, positive: bool) -> Result<(), OceanError> {
    let ok = value.is_finite() && (!positive || value > 0.0);
    if ok {
        Ok(())
    } else {
        Err(OceanError::Setting {
            name,
            value: value.to_string(),
            expected: if positive {
                "a positive finite number"
            } else {
                "a finite number"
            },
        })
    }
}

/// Samples `velocity` at every cell centre.
pub fn from_velocity_fn(grid: &Grid, velocity: impl Fn(Point) -> [f64; 2]) -> Result<FlowField, OceanError> {
    let mut u = Vec::with_capacity(grid.len());
    let mut v = Vec::with_capacity(grid.len());
    for j in 0..grid.rows {
        for i in 0..grid.cols {
            let [a, b] = velocity(grid.cell_centre(i, j));
            u.push(a);
            v.push(b);
        }
    }
    FlowField::all_water(*grid, u, v)
}

/// Velocity of a streamfunction by central differences (step 1 mm: truncation error
/// ~1e-6 of ψ''' and rounding ~1e-13 of ψ, both far below m/s resolution).
fn from_streamfunction(grid: &Grid, psi: impl Fn(f64, f64) -> f64) -> Result<FlowField, OceanError> {
    let h = 1e-3;
    from_velocity_fn(grid, |p| {
        let (x, y) = (p.x_m, p.y_m);
        let dpsi_dy = (psi(x, y + h) - psi(x, y - h)) / (2.0 * h);
        let dpsi_dx = (psi(x + h, y) - psi(x - h, y)) / (2.0 * h);
        [-dpsi_dy, dpsi_dx]
    })
}

/// The same velocity everywhere.
pub fn uniform(grid: &Grid, u_mps: f64, v_mps: f64) -> Result<FlowField, OceanError> {
    check("u_mps", u_mps, false)?;
    check("v_mps", v_mps, false)?;
    FlowField::all_water(*grid, vec![u_mps; grid.len()], vec![v_mps; grid.len()])
}

/// The steady double gyre (two counter-rotating cells side by side across the grid),
/// scaled so the fastest component reaches `speed_mps`.
pub fn double_gyre(grid: &Grid, speed_mps: f64) -> Result<FlowField, OceanError> {
    check("speed_mps", speed_mps, true)?;
    let (w, h) = (grid.width_m(), grid.height_m());
    let (x0, y0) = (grid.origin.x_m, grid.origin.y_m);
    let a = speed_mps / (PI * (1.0 / h).max(2.0 / w));
    from_velocity_fn(grid, |p| {
        let xs = 2.0 * (p.x_m - x0) / w;
        let ys = (p.y_m - y0) / h;
        [
            -a * PI / h * (PI * xs).sin() * (PI * ys).cos(),
            a * PI * 2.0 / w * (PI * xs).cos() * (PI * ys).sin(),
        ]
    })
}

/// `count` Gaussian eddies of radius about `radius_m` (peak speed `speed_mps` at the
/// radius), random centres and senses of rotation from `seed`.
pub fn gaussian_eddies(
    grid: &Grid,
    count: usize,
    radius_m: f64,
    speed_mps: f64,
    seed: u64,
) -> Result<FlowField, OceanError> {
    check("radius_m", radius_m, true)?;
    check("speed_mps", speed_mps, true)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let eddies: Vec<(f64, f64, f64, f64)> = (0..count)
        .map(|_| {
            let cx = grid.origin.x_m + rng.random::<f64>() * grid.width_m();
            let cy = grid.origin.y_m + rng.random::<f64>() * grid.height_m();
            let r = radius_m * rng.random_range(0.7..1.3);
            let sense = if rng.random::<bool>() { 1.0 } else { -1.0 };
            // |∇ψ| of Γ·exp(−d²/2R²) peaks at d = R with value Γ·e^{−1/2}/R.
            (cx, cy, r, sense * speed_mps * r * 0.5f64.exp())
        })
        .collect();
    from_streamfunction(grid, |x, y| {
        eddies
            .iter()
            .map(|&(cx, cy, r, g)| g * (-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * r * r)).exp())
            .sum()
    })
}

/// A meandering jet (Bower 1991): a jet of core speed `speed_mps` and half-width
/// `width_m` along the grid's middle row, meandering with `amplitude_m` over
/// `wavelength_m`.
pub fn meandering_jet(
    grid: &Grid,
    speed_mps: f64,
    width_m: f64,
    amplitude_m: f64,
    wavelength_m: f64,
) -> Result<FlowField, OceanError> {
    check("speed_mps", speed_mps, true)?;
    check("width_m", width_m, true)?;
    check("amplitude_m", amplitude_m, false)?;
    check("wavelength_m", wavelength_m, true)?;
    let y_mid = grid.origin.y_m + 0.5 * grid.height_m();
    let k = 2.0 * PI / wavelength_m;
    from_streamfunction(grid, |x, y| {
        let yc = y_mid + amplitude_m * (k * x).sin();
        let cos_a = (amplitude_m * k * (k * x).cos()).atan().cos();
        -speed_mps * width_m * ((y - yc) * cos_a / width_m).tanh()
    })
}

/// A random divergence-free field: ψ is a sum of 64 random Fourier modes whose wave
/// vectors are drawn from a Gaussian spectrum of length scale `length_scale_m` (ψ's
/// covariance is then ≈ exp(−d²/2L²)); scaled so the RMS speed over the grid is
/// `speed_mps`.
pub fn random_divergence_free(
    grid: &Grid,
    length_scale_m: f64,
    speed_mps: f64,
    seed: u64,
) -> Result<FlowField, OceanError> {
    check("length_scale_m", length_scale_m, true)?;
    check("speed_mps", speed_mps, true)?;
    const MODES: usize = 64;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let k_dist = Normal::new(0.0, 1.0 / length_scale_m).expect("positive std");
    let modes: Vec<(f64, f64, f64)> = (0..MODES)
        .map(|_| {
            (
                k_dist.sample(&mut rng),
                k_dist.sample(&mut rng),
                rng.random::<f64>() * 2.0 * PI,
            )
        })
        .collect();
    let raw = from_velocity_fn(grid, |p| {
        let (mut u, mut v) = (0.0, 0.0);
        for &(kx, ky, phase) in &modes {
            let s = (kx * p.x_m + ky * p.y_m + phase).sin();
            u += ky * s;
            v -= kx * s;
        }
        [u, v]
    })?;
    let ms = raw
        .u_mps()
        .iter()
        .zip(raw.v_mps())
        .map(|(u, v)| u * u + v * v)
        .sum::<f64>()
        / grid.len() as f64;
    let scale = if ms > 0.0 { speed_mps / ms.sqrt() } else { 0.0 };
    FlowField::all_water(
        *grid,
        raw.u_mps().iter().map(|u| u * scale).collect(),
        raw.v_mps().iter().map(|v| v * scale).collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Discrete divergence at interior cells, relative to speed / cell.
    fn max_divergence(f: &FlowField) -> f64 {
        let g = f.grid();
        let r = g.cell_size_m;
        let (u, v) = (f.u_mps(), f.v_mps());
        let mut worst = 0.0f64;
        for j in 1..g.rows - 1 {
            for i in 1..g.cols - 1 {
                let du = (u[g.index(i + 1, j)] - u[g.index(i - 1, j)]) / (2.0 * r);
                let dv = (v[g.index(i, j + 1)] - v[g.index(i, j - 1)]) / (2.0 * r);
                worst = worst.max((du + dv).abs());
            }
        }
        worst
    }

    fn max_speed(f: &FlowField) -> f64 {
        f.speed_range_mps().1
    }

    #[test]
    fn streamfunction_fields_are_divergence_free_and_scaled() {
        let g = Grid::PAPER;
        let fields = [
            double_gyre(&g, 0.3).unwrap(),
            gaussian_eddies(&g, 5, 60.0, 0.4, 1).unwrap(),
            meandering_jet(&g, 0.5, 40.0, 60.0, 400.0).unwrap(),
            random_divergence_free(&g, 80.0, 0.3, 2).unwrap(),
        ];
        for f in &fields {
            let s = max_speed(f);
            // Central differences of a smooth field leave O(r²) divergence only.
            assert!(
                max_divergence(f) < 2e-3 * s / g.cell_size_m,
                "divergence {}",
                max_divergence(f)
            );
        }
        assert!((max_speed(&fields[0]) - 0.3).abs() < 0.01);
        assert!((max_speed(&fields[2]) - 0.5).abs() < 0.05);
        let f = &fields[3];
        let rms = (f.u_mps().iter().zip(f.v_mps()).map(|(u, v)| u * u + v * v).sum::<f64>() / g.len() as f64).sqrt();
        assert!((rms - 0.3).abs() < 1e-9);
    }

    #[test]
    fn random_fields_are_seeded() {
        let g = Grid::PAPER;
        let a = random_divergence_free(&g, 50.0, 0.2, 9).unwrap();
        let b = random_divergence_free(&g, 50.0, 0.2, 9).unwrap();
        let c = random_divergence_free(&g, 50.0, 0.2, 10).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_eq!(
            gaussian_eddies(&g, 3, 50.0, 0.2, 4).unwrap(),
            gaussian_eddies(&g, 3, 50.0, 0.2, 4).unwrap()
        );
    }

    #[test]
    fn bad_parameters_name_themselves() {
        let e = random_divergence_free(&Grid::PAPER, -1.0, 0.2, 0).unwrap_err();
        assert!(e.to_string().contains("length_scale_m"), "{e}");
    }
}
