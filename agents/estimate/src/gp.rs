//! [`Gp`]: the posterior on the grid from every sample received so far, exactly (one
//! engine over all water cells) or tiled (one exact engine per tile over the samples near
//! it).
//!
//! Tiling is the locality the squared-exponential kernel allows: the kernel is 1.5e-8 of σ²
//! at 6 l, and the posterior at a cell depends on far samples only through the long-range
//! weights that near-noiseless ASV samples create. With halos of 6 l the tiled posterior
//! is within the fast mode's criterion of the exact one on mission samples
//! (`docs/assimilation.md`, `tests/fast_vs_exact.rs` in `driftfleet-mission`); each new
//! sample touches only the tiles whose halo holds it.

use driftfleet_ocean::Grid;
use faer::Par;
use rayon::prelude::*;

use crate::engine::Engine;
use crate::{GpConfig, GpError, Mode, Posterior, PriorMean, Sample, SampleError};

/// One tile: its engine, the cells it predicts and the region whose samples it takes.
struct Tile {
    engine: Engine,
    /// Sample region [x0, x1) × [y0, y1) (m): the tile and its halo.
    region: [f64; 4],
}

impl Tile {
    fn holds(&self, s: &Sample) -> bool {
        let [x0, x1, y0, y1] = self.region;
        s.p.x_m >= x0 && s.p.x_m < x1 && s.p.y_m >= y0 && s.p.y_m < y1
    }
}

enum Engines {
    Exact(Box<Engine>),
    Tiled(Vec<Tile>),
}

/// The GP. Construct with [`Gp::new`], feed with [`Gp::add`], read with [`Gp::posterior`].
pub struct Gp {
    cfg: GpConfig,
    grid: Grid,
    water: Vec<bool>,
    engines: Engines,
    samples: usize,
    value_sum: [f64; 3],
}

impl Gp {
    pub fn new(grid: Grid, water: Vec<bool>, cfg: GpConfig) -> Result<Self, GpError> {
        cfg.validate()?;
        if water.len() != grid.len() {
            return Err(GpError::Mask {
                got: water.len(),
                expected: grid.len(),
            });
        }
        let comps = if cfg.with_scalar { 3 } else { 2 };
        let engines = match cfg.mode {
            Mode::Exact => {
                let cells: Vec<usize> = (0..grid.len()).filter(|&k| water[k]).collect();
                Engines::Exact(Box::new(Engine::new(grid, &cells, cfg.kernel, comps, Par::rayon(0))))
            }
            Mode::Tiled { tile_l, halo_l } => {
                let l = cfg.kernel.length_scale_m;
                let side = ((tile_l * l / grid.cell_size_m).round() as usize).clamp(1, grid.cols.max(grid.rows));
                let halo_m = halo_l * l;
                let mut tiles = Vec::new();
                for tj in (0..grid.rows).step_by(side) {
                    for ti in (0..grid.cols).step_by(side) {
                        let (i1, j1) = ((ti + side).min(grid.cols), (tj + side).min(grid.rows));
                        let cells: Vec<usize> = (tj..j1)
                            .flat_map(|j| (ti..i1).map(move |i| (i, j)))
                            .map(|(i, j)| grid.index(i, j))
                            .filter(|&k| water[k])
                            .collect();
                        if cells.is_empty() {
                            continue;
                        }
                        let r = grid.cell_size_m;
                        let (x0, y0) = (grid.origin.x_m, grid.origin.y_m);
                        tiles.push(Tile {
                            // Tiles run in parallel: each engine's algebra runs on one thread.
                            engine: Engine::new(grid, &cells, cfg.kernel, comps, Par::Seq),
                            region: [
                                x0 + ti as f64 * r - halo_m,
                                x0 + i1 as f64 * r + halo_m,
                                y0 + tj as f64 * r - halo_m,
                                y0 + j1 as f64 * r + halo_m,
                            ],
                        });
                    }
                }
                Engines::Tiled(tiles)
            }
        };
        Ok(Self {
            cfg,
            grid,
            water,
            engines,
            samples: 0,
            value_sum: [0.0; 3],
        })
    }

    pub fn config(&self) -> &GpConfig {
        &self.cfg
    }

    /// Samples assimilated so far.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Observation rows in the factors (summed over tiles, so a sample in several halos
    /// counts in each).
    pub fn rows(&self) -> usize {
        match &self.engines {
            Engines::Exact(e) => e.rows(),
            Engines::Tiled(tiles) => tiles.iter().map(|t| t.engine.rows()).sum(),
        }
    }

    /// Tiles (1 in exact mode).
    pub fn tiles(&self) -> usize {
        match &self.engines {
            Engines::Exact(_) => 1,
            Engines::Tiled(tiles) => tiles.len(),
        }
    }

    /// Bytes held by the factors and the cross-covariances.
    pub fn memory_bytes(&self) -> usize {
        match &self.engines {
            Engines::Exact(e) => e.memory_bytes(),
            Engines::Tiled(tiles) => tiles.iter().map(|t| t.engine.memory_bytes()).sum(),
        }
    }

    /// K + D over the exact engine's observation rows (after merging), the matrix it
    /// factors: for diagnostics such as its condition number. None in tiled mode.
    pub fn observation_covariance(&self) -> Option<faer::Mat<f64>> {
        match &self.engines {
            Engines::Exact(e) => Some(e.observation_covariance()),
            Engines::Tiled(_) => None,
        }
    }

    /// Adds a batch of samples (already validated: see [`crate::validate_samples`]). On an
    /// error nothing of the batch is kept in exact mode; in tiled mode the tiles that took
    /// it before the failing one keep it, so a failed GP should be rebuilt.
    pub fn add(&mut self, batch: &[Sample]) -> Result<(), GpError> {
        if batch.is_empty() {
            return Ok(());
        }
        if self.cfg.with_scalar
            && let Some(row) = batch.iter().position(|s| s.scalar.is_none())
        {
            return Err(SampleError::MissingScalar { row }.into());
        }
        match &mut self.engines {
            Engines::Exact(e) => e.add(batch)?,
            Engines::Tiled(tiles) => {
                let results: Vec<Result<(), GpError>> = tiles
                    .par_iter_mut()
                    .map(|t| {
                        let (index, mine): (Vec<usize>, Vec<Sample>) = batch
                            .iter()
                            .enumerate()
                            .filter(|(_, s)| t.holds(s))
                            .map(|(n, s)| (n, *s))
                            .unzip();
                        t.engine.add(&mine).map_err(|e| match e {
                            // Back to the sample's index in the whole batch.
                            GpError::NotPositiveDefinite { sample, row, noise_var } => GpError::NotPositiveDefinite {
                                sample: index[sample],
                                row,
                                noise_var,
                            },
                            e => e,
                        })
                    })
                    .collect();
                results.into_iter().collect::<Result<(), GpError>>()?;
            }
        }
        for s in batch {
            self.value_sum[0] += s.u_mps;
            self.value_sum[1] += s.v_mps;
            self.value_sum[2] += s.scalar.unwrap_or(0.0);
        }
        self.samples += batch.len();
        Ok(())
    }

    /// The prior mean per component.
    fn prior_mean(&self) -> [f64; 3] {
        match self.cfg.prior_mean {
            PriorMean::Zero => [0.0; 3],
            PriorMean::SampleMean if self.samples > 0 => {
                let n = self.samples as f64;
                self.value_sum.map(|s| s / n)
            }
            PriorMean::SampleMean => [0.0; 3],
        }
    }

    /// The posterior at every cell (NaN on land).
    pub fn posterior(&self) -> Posterior {
        let len = self.grid.len();
        let mut out = Posterior {
            grid: self.grid,
            water: self.water.clone(),
            mean_u: vec![f64::NAN; len],
            mean_v: vec![f64::NAN; len],
            mean_scalar: self.cfg.with_scalar.then(|| vec![f64::NAN; len]),
            variance: vec![f64::NAN; len],
            samples: self.samples,
            rows: self.rows(),
        };
        let mu = self.prior_mean();
        let mut write = |engine: &Engine, values: Vec<[f64; 4]>| {
            for (k, [u, v, scalar, var]) in engine.cell_indices().zip(values) {
                out.mean_u[k] = u;
                out.mean_v[k] = v;
                out.variance[k] = var;
                if let Some(s) = out.mean_scalar.as_mut() {
                    s[k] = scalar;
                }
            }
        };
        match &self.engines {
            Engines::Exact(e) => write(e, e.values(mu)),
            Engines::Tiled(tiles) => {
                let values: Vec<Vec<[f64; 4]>> = tiles.par_iter().map(|t| t.engine.values(mu)).collect();
                for (t, v) in tiles.iter().zip(values) {
                    write(&t.engine, v);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Sample, SquaredExponential};
    use driftfleet_ocean::Point;

    /// Every test sample's noise variance.
    const NOISE: f64 = 1e-4;

    /// σ² = 1, l = 4 cells of 5 m, zero prior, exact: simple numbers to check against.
    fn unit() -> GpConfig {
        GpConfig {
            kernel: SquaredExponential {
                variance: 1.0,
                length_scale_m: 20.0,
            },
            prior_mean: PriorMean::Zero,
            ..GpConfig::new(5.0)
        }
    }

    fn small() -> (Grid, Vec<bool>) {
        let g = Grid::new(12, 8, 5.0, Point::default()).unwrap();
        let mut water = vec![true; g.len()];
        water[g.index(11, 7)] = false;
        (g, water)
    }

    fn close(a: &Posterior, b: &Posterior, tol: f64) {
        for k in 0..a.grid.len() {
            if a.water[k] {
                assert!(
                    (a.mean_u[k] - b.mean_u[k]).abs() < tol,
                    "mean_u at {k}: {} vs {}",
                    a.mean_u[k],
                    b.mean_u[k]
                );
                assert!((a.mean_v[k] - b.mean_v[k]).abs() < tol);
                assert!((a.variance[k] - b.variance[k]).abs() < tol);
            } else {
                assert!(
                    a.mean_u[k].is_nan() && a.variance[k].is_nan(),
                    "land gets no prediction"
                );
            }
        }
    }

    #[test]
    fn no_samples_is_the_prior_and_land_has_no_prediction() {
        let (g, water) = small();
        let gp = Gp::new(g, water, unit()).unwrap();
        let p = gp.posterior();
        close(
            &p,
            &Posterior {
                mean_u: vec![0.0; g.len()],
                mean_v: vec![0.0; g.len()],
                variance: vec![1.0; g.len()],
                ..p.clone()
            },
            1e-15,
        );
        assert!(p.mean_u[g.index(11, 7)].is_nan());
    }

    #[test]
    fn merging_repeats_equals_keeping_them_and_batches_equal_one_build() {
        // Repeats of unequal noise merge by inverse-variance weights.
        let (g, water) = small();
        let s: Vec<Sample> = (0..30)
            .map(|k| {
                let x = 2.5 + 5.0 * (k % 7) as f64;
                Sample::flow(
                    x,
                    2.5 + 5.0 * (k % 4) as f64,
                    0.01 * k as f64,
                    -0.02 * (k % 5) as f64,
                    NOISE,
                )
            })
            .collect();
        let cfg = unit();
        let s: Vec<Sample> = s
            .into_iter()
            .enumerate()
            .map(|(k, x)| Sample {
                noise_var: NOISE * (1.0 + (k % 4) as f64),
                ..x
            })
            .collect();
        let mut merged = Gp::new(g, water.clone(), cfg).unwrap();
        merged.add(&s).unwrap();
        assert!(merged.rows() < s.len(), "repeats at one position become one row");
        let mut separate = Gp::new(g, water.clone(), cfg).unwrap();
        for one in &s {
            separate.add(std::slice::from_ref(one)).unwrap();
        }
        assert_eq!(separate.rows(), s.len());
        close(&merged.posterior(), &separate.posterior(), 1e-9);
    }

    fn tiled(tile_l: f64, halo_l: f64) -> GpConfig {
        GpConfig {
            mode: Mode::Tiled { tile_l, halo_l },
            ..unit()
        }
    }

    fn spread(n: usize) -> Vec<Sample> {
        (0..n)
            .map(|k| {
                let x = 1.0 + 57.3 * ((k as f64 * 0.618_034).fract());
                let y = 1.0 + 37.1 * ((k as f64 * 0.414_214).fract());
                Sample::flow(
                    x,
                    y,
                    0.02 * (k % 7) as f64,
                    -0.01 * (k % 5) as f64,
                    1e-3 + 1e-4 * (k % 3) as f64,
                )
            })
            .collect()
    }

    #[test]
    fn tiles_whose_halos_hold_every_sample_are_exact() {
        let (g, water) = small();
        let s = spread(40);
        let mut e = Gp::new(g, water.clone(), unit()).unwrap();
        e.add(&s[..25]).unwrap();
        e.add(&s[25..]).unwrap();
        // One tile over the whole grid, and 2-cell tiles (l = 4 cells) with halos wider
        // than the grid: every tile sees every sample.
        for cfg in [tiled(10.0, 0.0), tiled(0.5, 4.0)] {
            let mut t = Gp::new(g, water.clone(), cfg).unwrap();
            t.add(&s[..25]).unwrap();
            t.add(&s[25..]).unwrap();
            assert_eq!(t.samples(), 40);
            close(&t.posterior(), &e.posterior(), 1e-12);
        }
        assert_eq!(
            Gp::new(g, water, tiled(0.5, 4.0)).unwrap().tiles(),
            24,
            "6 × 4 tiles of 2 cells"
        );
    }

    #[test]
    fn a_tile_takes_only_the_samples_within_its_halo() {
        let g = Grid::new(60, 8, 5.0, Point::default()).unwrap();
        let water = vec![true; g.len()];
        // Tiles of 5 l = 20 cells, halos of 1 l = 20 m.
        let mut t = Gp::new(g, water.clone(), tiled(5.0, 1.0)).unwrap();
        t.add(&[Sample::flow(10.0, 20.0, 0.3, 0.1, NOISE)]).unwrap();
        let before = t.posterior();
        // A sample 40 m beyond the first tile's halo changes the third tile, not the first.
        t.add(&[Sample::flow(250.0, 20.0, -0.4, 0.2, NOISE)]).unwrap();
        let after = t.posterior();
        for k in 0..g.len() {
            let (i, _) = g.cell(k);
            let same = before.mean_u[k] == after.mean_u[k] && before.variance[k] == after.variance[k];
            if i < 20 {
                assert!(same, "cell {k} in the first tile changed");
            } else if i >= 40 {
                assert!(
                    !same || after.variance[k] > 0.999,
                    "cell {k} in the third tile should see it"
                );
            }
        }
        // Each sample lies in one tile's region (tile 1: [−20, 120) m, tile 3: [180, 320)).
        assert_eq!(t.rows(), 2);
    }

    #[test]
    fn a_tiled_failure_names_the_sample_in_the_whole_batch() {
        let g = Grid::new(60, 8, 5.0, Point::default()).unwrap();
        let mut t = Gp::new(g, vec![true; g.len()], tiled(5.0, 1.0)).unwrap();
        let mut batch = vec![Sample::flow(10.0, 20.0, 0.1, 0.0, NOISE)];
        batch.extend((0..4).map(|k| Sample::flow(250.0 + 1e-4 * k as f64, 20.0, 0.1, 0.0, 1e-30)));
        match t.add(&batch) {
            Err(GpError::NotPositiveDefinite { sample, .. }) => assert!((2..5).contains(&sample), "{sample}"),
            other => panic!("expected a named failure, got {other:?}"),
        }
    }

    #[test]
    fn sample_mean_prior_shifts_far_cells_to_the_mean() {
        let g = Grid::new(40, 8, 5.0, Point::default()).unwrap();
        let water = vec![true; g.len()];
        let cfg = GpConfig {
            prior_mean: PriorMean::SampleMean,
            ..unit()
        };
        let mut gp = Gp::new(g, water, cfg).unwrap();
        gp.add(&[
            Sample::flow(2.5, 2.5, 0.4, 0.2, NOISE),
            Sample::flow(7.5, 2.5, 0.2, 0.0, NOISE),
        ])
        .unwrap();
        let p = gp.posterior();
        let far = g.index(39, 7);
        assert!((p.mean_u[far] - 0.3).abs() < 1e-3 && (p.mean_v[far] - 0.1).abs() < 1e-3);
        let near = g.index(0, 0);
        assert!((p.mean_u[near] - 0.4).abs() < 1e-2 && p.variance[near] < 1e-3);
    }

    #[test]
    fn a_scalar_is_assimilated_like_a_flow_component() {
        let (g, water) = small();
        let cfg = GpConfig {
            with_scalar: true,
            ..unit()
        };
        let mut gp = Gp::new(g, water.clone(), cfg).unwrap();
        let s: Vec<Sample> = (0..12)
            .map(|k| Sample {
                scalar: Some(10.0 + k as f64),
                ..Sample::flow(3.0 + 4.0 * k as f64, 11.0, 0.1, 0.2, NOISE)
            })
            .collect();
        gp.add(&s).unwrap();
        let p = gp.posterior();
        // The same positions with the scalar as u give the same mean.
        let as_u: Vec<Sample> = s
            .iter()
            .map(|x| Sample::flow(x.p.x_m, x.p.y_m, x.scalar.unwrap(), 0.0, NOISE))
            .collect();
        let mut ref_gp = Gp::new(g, water, unit()).unwrap();
        ref_gp.add(&as_u).unwrap();
        let q = ref_gp.posterior();
        let scalar = p.mean_scalar.as_ref().unwrap();
        for k in (0..g.len()).filter(|&k| p.water[k]) {
            assert!((scalar[k] - q.mean_u[k]).abs() < 1e-9 && (p.variance[k] - q.variance[k]).abs() < 1e-12);
        }
        // A batch without the scalar is refused, naming the row.
        let e = gp.add(&[Sample::flow(1.0, 1.0, 0.0, 0.0, NOISE)]).unwrap_err();
        assert!(
            e.to_string().contains("row 0") && e.to_string().contains("scalar"),
            "{e}"
        );
    }

    #[test]
    fn a_covariance_that_is_not_positive_definite_names_the_sample() {
        let (g, water) = small();
        let mut gp = Gp::new(g, water, unit()).unwrap();
        gp.add(&[Sample::flow(30.0, 20.0, 0.1, 0.0, NOISE)]).unwrap();
        // Samples a tenth of a millimetre apart with a vanishing noise variance are
        // numerically one point.
        let batch: Vec<Sample> = (0..4)
            .map(|k| Sample::flow(10.0 + 1e-4 * k as f64, 20.0, 0.1, 0.0, 1e-30))
            .collect();
        match gp.add(&batch) {
            Err(GpError::NotPositiveDefinite { sample, row, noise_var }) => {
                assert!((1..4).contains(&sample), "sample {sample}");
                assert_eq!(row, 1 + sample, "one earlier row, one row per sample");
                assert_eq!(noise_var, 1e-30);
            }
            other => panic!("expected a named failure, got {other:?}"),
        }
    }

    #[test]
    fn a_batch_too_large_for_memory_is_refused_before_allocating() {
        let field = driftfleet_ocean::embedded::norkyst(0).unwrap();
        let g = *field.grid();
        let mut gp = Gp::new(g, field.water().to_vec(), unit()).unwrap();
        // 40,000 distinct positions in exact mode: the factor alone would be 12.8 GB.
        let batch: Vec<Sample> = (0..40_000)
            .map(|k| Sample::flow(10.0 + (k % 700) as f64, 10.0 + (k / 700) as f64 * 0.5, 0.1, 0.0, NOISE))
            .collect();
        let e = gp.add(&batch).unwrap_err();
        assert!(matches!(e, GpError::TooLarge { rows: 40_000, .. }), "{e}");
        assert!(gp.observation_covariance().is_some());
        assert!(e.to_string().contains("over the limit of 16 GiB"), "{e}");
        assert_eq!((gp.rows(), gp.samples()), (0, 0), "nothing was half-added");
    }

    #[test]
    fn bad_settings_are_named() {
        let (g, water) = small();
        let cfg = GpConfig {
            kernel: SquaredExponential {
                variance: 0.0,
                length_scale_m: 20.0,
            },
            ..unit()
        };
        assert!(
            Gp::new(g, water.clone(), cfg)
                .err()
                .unwrap()
                .to_string()
                .contains("kernel.variance")
        );
        assert!(
            Gp::new(g, vec![true; 3], unit())
                .err()
                .unwrap()
                .to_string()
                .contains("3 cells")
        );
    }
}
