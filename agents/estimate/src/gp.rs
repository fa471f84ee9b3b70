//! [`Gp`]: the posterior on the grid from every sample received so far, exactly (one
//! engine over every water cell) or by the reduced-rank spectral GP (the default).

use std::sync::Arc;

use driftfleet_ocean::Grid;
use faer::{MatRef, Par};

use crate::basis::Basis;
use crate::engine::Engine;
use crate::spectral::Spectral;
use crate::{GpConfig, GpError, Information, Mode, Posterior, PriorMean, Sample, SampleError, Statistics};

#[derive(Clone)]
enum Engines {
    Exact(Box<Engine>),
    Spectral(Box<Spectral>),
}

#[derive(Clone)]
/// The GP. Construct with [`Gp::new`], feed with [`Gp::add`], read with [`Gp::posterior`].
pub struct Gp {
    cfg: GpConfig,
    grid: Grid,
    water: Vec<bool>,
    engines: Engines,
    samples: usize,
    value_sum: [f64; 3],
    /// Everything it was fed, in order, when it keeps it ([`Gp::keeping_batches`]): the
    /// GP's state is a function of it, so it is what the GP saves (its m × m factors
    /// would be tens of MB a snapshot). None: it keeps nothing, and its memory does not
    /// grow with the samples (spectral).
    fed: Option<Vec<Fed>>,
}

/// One thing a GP was fed: a batch of samples, or another's statistics merged.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
enum Fed {
    Batch(Vec<Sample>),
    Merged(Box<Statistics>),
}

impl Gp {
    /// The most memory a spectral basis's matrices may take (Σ, and during a rebuild Λ and
    /// L⁻¹: three m × m): the same limit as an exact engine's.
    pub const MEMORY_LIMIT_BYTES: usize = Engine::MEMORY_LIMIT_BYTES;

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
                Engines::Exact(Box::new(Engine::new(
                    grid,
                    &cells,
                    cfg.kernel,
                    cfg.path_min_m(),
                    comps,
                    Par::rayon(0),
                )))
            }
            Mode::Spectral(resolution) => {
                // Bound the basis before building it: m ≈ (π/4)(A+1)(B+1).
                let l = cfg.kernel.length_scale_m;
                let omega = resolution.omega_l / l;
                let pad = resolution.pad_l * l;
                let side = |len: f64| omega * (len + 2.0 * pad) / std::f64::consts::PI + 1.0;
                let estimate = std::f64::consts::FRAC_PI_4 * side(grid.width_m()) * side(grid.height_m());
                let bytes = 3.0 * 8.0 * estimate * estimate;
                if bytes.is_nan() || bytes > Self::MEMORY_LIMIT_BYTES as f64 {
                    return Err(GpError::BasisTooLarge {
                        functions: estimate.min(usize::MAX as f64) as usize,
                        omega_l: resolution.omega_l,
                        bytes: bytes.min(usize::MAX as f64) as usize,
                        limit: Self::MEMORY_LIMIT_BYTES,
                    });
                }
                let basis = Arc::new(Basis::new(grid, l, resolution, cfg.path_min_m()));
                Engines::Spectral(Box::new(Spectral::new(basis, cfg.kernel, comps, Par::rayon(0))))
            }
        };
        Ok(Self {
            cfg,
            grid,
            water,
            engines,
            samples: 0,
            value_sum: [0.0; 3],
            fed: None,
        })
    }

    /// This GP, keeping every batch it is fed from now on so that it can be saved (serde):
    /// for an owner that checkpoints (the planner agent). Call it before the first batch.
    pub fn keeping_batches(mut self) -> Self {
        debug_assert_eq!(self.samples, 0, "batches kept from the first");
        self.fed = Some(Vec::new());
        self
    }

    pub fn config(&self) -> &GpConfig {
        &self.cfg
    }

    /// Samples assimilated so far.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The size of the system behind the posterior: observation rows in the factor (exact,
    /// after merging) or basis functions (spectral).
    pub fn rows(&self) -> usize {
        match &self.engines {
            Engines::Exact(e) => e.rows(),
            Engines::Spectral(s) => s.basis().len(),
        }
    }

    /// Bytes held by the factors and covariances (exact) or by Σ and the statistics
    /// (spectral).
    pub fn memory_bytes(&self) -> usize {
        match &self.engines {
            Engines::Exact(e) => e.memory_bytes(),
            Engines::Spectral(s) => s.memory_bytes(),
        }
    }

    /// K + D over the exact engine's observation rows (after merging), the matrix it
    /// factors: for diagnostics such as its condition number. None in spectral mode.
    pub fn observation_covariance(&self) -> Option<faer::Mat<f64>> {
        match &self.engines {
            Engines::Exact(e) => Some(e.observation_covariance()),
            Engines::Spectral(_) => None,
        }
    }

    /// The spectral mode's sufficient statistics of every sample so far (None in exact
    /// mode): what another vehicle needs to fuse this one's samples into its model.
    pub fn information(&self) -> Option<&Information> {
        match &self.engines {
            Engines::Exact(_) => None,
            Engines::Spectral(s) => Some(s.information()),
        }
    }

    /// The spectral basis (None in exact mode).
    pub fn basis(&self) -> Option<&Arc<Basis>> {
        match &self.engines {
            Engines::Exact(_) => None,
            Engines::Spectral(s) => Some(s.basis()),
        }
    }

    /// Adds another set's statistics to this GP's (spectral mode; the union of the two
    /// sets of samples, bit for bit in either order) and rebuilds the posterior. On an
    /// error nothing is added.
    pub fn merge(&mut self, other: &Information) -> Result<(), GpError> {
        let Engines::Spectral(s) = &mut self.engines else {
            return Err(GpError::BasisMismatch);
        };
        let mut info = s.information().clone();
        info.merge(other)?;
        s.set_information(info)?;
        self.samples += other.samples() as usize;
        if let Some(fed) = self.fed.as_mut() {
            fed.push(Fed::Merged(Box::new(other.statistics())));
        }
        Ok(())
    }

    /// [`Gp::merge`] of statistics sent as plain sums (another planner's), put on this
    /// GP's basis; refused with [`GpError::BasisMismatch`] when they are not of its size.
    pub fn merge_statistics(&mut self, other: &Statistics) -> Result<(), GpError> {
        let basis = self.basis().ok_or(GpError::BasisMismatch)?.clone();
        self.merge(&Information::from_statistics(basis, other)?)
    }

    /// The statistics of `batch` alone on this GP's basis (spectral mode; None in exact
    /// mode): what a planner sends in place of the samples when they are the fewer bytes.
    pub fn statistics_of(&self, batch: &[Sample]) -> Result<Option<Statistics>, GpError> {
        let (Some(basis), Some(info)) = (self.basis(), self.information()) else {
            return Ok(None);
        };
        let mut alone = Information::new(basis.clone(), info.components());
        alone.add(batch)?;
        Ok(Some(alone.statistics()))
    }

    /// Xᵀ Σ for X (m × r) given as Xᵀ (r × m), Σ the posterior covariance of the spectral
    /// weights (spectral mode): what a planner needs for the exact variance drop of a
    /// planned sample.
    pub fn weight_covariance_times(&self, x: MatRef<'_, f64>) -> Option<faer::Mat<f64>> {
        match &self.engines {
            Engines::Exact(_) => None,
            Engines::Spectral(s) => Some(s.sigma_times(x)),
        }
    }

    /// The posterior covariance between grid cell `x` and each of `cells` (grid indices;
    /// 0 at land): the exact engine's, or the spectral weights' φ(c)ᵀ Σ φ(x) (without the
    /// basis's remainder, below 1e-5 of σ² for the SE kernel at the default Ω l).
    pub fn covariance(&self, x: usize, cells: &[usize]) -> Vec<f64> {
        match &self.engines {
            Engines::Exact(e) => e.covariance(x, cells),
            Engines::Spectral(s) => s.covariance(x, cells),
        }
    }

    /// (updates since the last rebuild, rebuilds, the last update's rank) in spectral mode.
    pub fn spectral_counters(&self) -> Option<(usize, usize, usize)> {
        match &self.engines {
            Engines::Exact(_) => None,
            Engines::Spectral(s) => Some((s.updates, s.rebuilds, s.last_rank)),
        }
    }

    /// Adds a batch of samples (already validated: see [`crate::validate_samples`]). On an
    /// error nothing of the batch is kept.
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
            Engines::Spectral(s) => s.add(batch)?,
        }
        for s in batch {
            self.value_sum[0] += s.u_mps;
            self.value_sum[1] += s.v_mps;
            self.value_sum[2] += s.scalar.unwrap_or(0.0);
        }
        self.samples += batch.len();
        if let Some(fed) = self.fed.as_mut() {
            fed.push(Fed::Batch(batch.to_vec()));
        }
        Ok(())
    }

    /// The prior mean per component (the spectral mode's sample mean from its exact sums,
    /// so that it too does not depend on the order samples came in).
    fn prior_mean(&self) -> [f64; 3] {
        match (self.cfg.prior_mean, &self.engines) {
            (PriorMean::Zero, _) => [0.0; 3],
            (PriorMean::SampleMean, Engines::Spectral(s)) => s.information().sample_mean(),
            (PriorMean::SampleMean, Engines::Exact(_)) if self.samples > 0 => {
                let n = self.samples as f64;
                self.value_sum.map(|s| s / n)
            }
            (PriorMean::SampleMean, Engines::Exact(_)) => [0.0; 3],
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
        match &self.engines {
            Engines::Exact(e) => {
                for (k, [u, v, scalar, var]) in e.cell_indices().zip(e.values(mu)) {
                    out.mean_u[k] = u;
                    out.mean_v[k] = v;
                    out.variance[k] = var;
                    if let Some(s) = out.mean_scalar.as_mut() {
                        s[k] = scalar;
                    }
                }
            }
            Engines::Spectral(s) => {
                let (means, var) = s.grid_values(mu);
                for k in (0..len).filter(|&k| self.water[k]) {
                    out.mean_u[k] = means[0][k];
                    out.mean_v[k] = means[1][k];
                    out.variance[k] = var[k];
                    if let Some(sc) = out.mean_scalar.as_mut() {
                        sc[k] = means[2][k];
                    }
                }
            }
        }
        out
    }
}

/// A GP saved as what it was built from and fed, in order: loading builds it again and
/// adds the same batches and merges the same statistics, so the loaded GP is the saved one
/// bit for bit (each engine is a deterministic function of what it was fed), at the cost
/// of assimilating it again.
#[derive(serde::Serialize, serde::Deserialize)]
struct SavedGp {
    cfg: GpConfig,
    grid: Grid,
    water: Vec<bool>,
    fed: Vec<Fed>,
}

impl serde::Serialize for Gp {
    fn serialize<S: serde::Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        let Some(fed) = &self.fed else {
            return Err(serde::ser::Error::custom(
                "a GP that keeps no batches cannot be saved (build it with Gp::keeping_batches)",
            ));
        };
        // Borrowed, not cloned: the batches are the GP's largest part.
        #[derive(serde::Serialize)]
        struct Borrowed<'a> {
            cfg: &'a GpConfig,
            grid: &'a Grid,
            water: &'a [bool],
            fed: &'a [Fed],
        }
        Borrowed {
            cfg: &self.cfg,
            grid: &self.grid,
            water: &self.water,
            fed,
        }
        .serialize(ser)
    }
}

impl<'de> serde::Deserialize<'de> for Gp {
    fn deserialize<D: serde::Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        let saved = SavedGp::deserialize(de)?;
        let mut gp = Gp::new(saved.grid, saved.water, saved.cfg)
            .map_err(serde::de::Error::custom)?
            .keeping_batches();
        for f in &saved.fed {
            match f {
                Fed::Batch(b) => gp.add(b),
                Fed::Merged(s) => gp.merge_statistics(s),
            }
            .map_err(serde::de::Error::custom)?;
        }
        Ok(gp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Family, Kernel, Resolution, Sample};
    use driftfleet_ocean::Point;

    /// Every test sample's noise variance.
    const NOISE: f64 = 1e-4;

    /// σ² = 1, l = 4 cells of 5 m, zero prior, exact: simple numbers to check against.
    fn unit() -> GpConfig {
        GpConfig {
            kernel: Kernel::se(1.0, 20.0),
            prior_mean: PriorMean::Zero,
            mode: Mode::Exact,
            ..GpConfig::new(5.0)
        }
    }

    fn spectral(omega_l: f64) -> GpConfig {
        GpConfig {
            mode: Mode::Spectral(Resolution { omega_l, pad_l: 3.0 }),
            ..unit()
        }
    }

    fn small() -> (Grid, Vec<bool>) {
        let g = Grid::new(12, 8, 5.0, Point::default()).unwrap();
        let mut water = vec![true; g.len()];
        water[g.index(11, 7)] = false;
        (g, water)
    }

    /// Largest differences of the means and of the variances over water cells.
    fn distance(a: &Posterior, b: &Posterior) -> (f64, f64) {
        let (mut dm, mut dv) = (0.0f64, 0.0f64);
        for k in (0..a.grid.len()).filter(|&k| a.water[k]) {
            dm = dm
                .max((a.mean_u[k] - b.mean_u[k]).abs())
                .max((a.mean_v[k] - b.mean_v[k]).abs());
            dv = dv.max((a.variance[k] - b.variance[k]).abs());
        }
        (dm, dv)
    }

    /// The same bits everywhere (NaN on land included).
    fn same_bits(a: &Posterior, b: &Posterior) -> bool {
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        a.grid == b.grid
            && a.water == b.water
            && bits(&a.mean_u) == bits(&b.mean_u)
            && bits(&a.mean_v) == bits(&b.mean_v)
            && bits(&a.variance) == bits(&b.variance)
            && a.samples == b.samples
    }

    fn close(a: &Posterior, b: &Posterior, tol: f64) {
        let (dm, dv) = distance(a, b);
        assert!(dm < tol && dv < tol, "mean {dm:e}, variance {dv:e}");
        for k in (0..a.grid.len()).filter(|&k| !a.water[k]) {
            assert!(
                a.mean_u[k].is_nan() && a.variance[k].is_nan(),
                "land gets no prediction"
            );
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
    fn no_samples_is_the_prior_and_land_has_no_prediction() {
        let (g, water) = small();
        for cfg in [unit(), spectral(5.0)] {
            let gp = Gp::new(g, water.clone(), cfg).unwrap();
            let p = gp.posterior();
            close(
                &p,
                &Posterior {
                    mean_u: vec![0.0; g.len()],
                    mean_v: vec![0.0; g.len()],
                    variance: vec![1.0; g.len()],
                    ..p.clone()
                },
                1e-12,
            );
            assert!(p.mean_u[g.index(11, 7)].is_nan());
        }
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
                    NOISE * (1.0 + (k % 4) as f64),
                )
            })
            .collect();
        let cfg = unit();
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

    #[test]
    fn a_gp_saved_and_loaded_is_the_same_bits_and_goes_on_the_same() {
        let (g, water) = small();
        let s = spread(120);
        for cfg in [unit(), spectral(5.0)] {
            // Small batches (spectral updates) and one large (a rebuild).
            let mut gp = Gp::new(g, water.clone(), cfg).unwrap().keeping_batches();
            for chunk in s[..40].chunks(7) {
                gp.add(chunk).unwrap();
            }
            gp.add(&s[40..100]).unwrap();
            let json = serde_json::to_string(&gp).unwrap();
            let mut back: Gp = serde_json::from_str(&json).unwrap();
            assert!(same_bits(&back.posterior(), &gp.posterior()), "{:?}", cfg.mode);
            assert_eq!((back.samples(), back.rows()), (gp.samples(), gp.rows()));
            assert_eq!(back.spectral_counters(), gp.spectral_counters());
            gp.add(&s[100..]).unwrap();
            back.add(&s[100..]).unwrap();
            assert!(same_bits(&back.posterior(), &gp.posterior()), "{:?} after", cfg.mode);
        }
        // One that keeps no batches cannot be saved.
        let mut plain = Gp::new(g, water.clone(), spectral(5.0)).unwrap();
        plain.add(&s[..10]).unwrap();
        let e = serde_json::to_string(&plain).unwrap_err().to_string();
        assert!(e.contains("keeps no batches"), "{e}");
    }

    #[test]
    fn statistics_sent_in_place_of_samples_make_the_same_model_and_save_with_it() {
        // A planner on board is sent another's samples either as they are or as their
        // statistics: the same sums either way, and a saved GP keeps the merge.
        let (g, water) = small();
        let s = spread(120);
        let cfg = spectral(5.0);
        let mut by_samples = Gp::new(g, water.clone(), cfg).unwrap();
        by_samples.add(&s).unwrap();
        let sender = Gp::new(g, water.clone(), cfg).unwrap();
        let sent = sender.statistics_of(&s[40..]).unwrap().unwrap();
        assert_eq!(sent.samples, 80);
        // Over the wire and back (the statistics carry no basis, only its size).
        let sent: Statistics = serde_json::from_str(&serde_json::to_string(&sent).unwrap()).unwrap();
        let mut by_statistics = Gp::new(g, water.clone(), cfg).unwrap().keeping_batches();
        by_statistics.add(&s[..40]).unwrap();
        by_statistics.merge_statistics(&sent).unwrap();
        let (a, b) = (by_samples.information().unwrap(), by_statistics.information().unwrap());
        assert_eq!(a, b);
        let digest = b.digest();
        assert_eq!(a.digest(), digest);
        assert_eq!(by_statistics.samples(), 120);
        close(&by_statistics.posterior(), &by_samples.posterior(), 1e-9);
        let json = serde_json::to_string(&by_statistics).unwrap();
        let back: Gp = serde_json::from_str(&json).unwrap();
        assert!(same_bits(&back.posterior(), &by_statistics.posterior()));
        assert_eq!(back.information().unwrap().digest(), digest);

        // Statistics of another size, or that would overflow the exact sums, are refused
        // and leave the model as it was.
        let other = Gp::new(g, water.clone(), spectral(3.0)).unwrap();
        let wrong = other.statistics_of(&s[..5]).unwrap().unwrap();
        assert_eq!(by_statistics.merge_statistics(&wrong), Err(GpError::BasisMismatch));
        let mut huge = sent.clone();
        huge.table[0] = i128::MAX;
        let e = by_statistics.merge_statistics(&huge).unwrap_err();
        assert!(e.to_string().contains("overflow"), "{e}");
        assert_eq!(by_statistics.information().unwrap().digest(), digest);
        assert_eq!(by_statistics.samples(), 120);
        // Exact mode has no statistics to send.
        assert_eq!(Gp::new(g, water, unit()).unwrap().statistics_of(&s).unwrap(), None);
    }

    #[test]
    fn the_spectral_posterior_converges_to_the_exact_one_as_the_basis_grows() {
        let (g, water) = small();
        let s = spread(60);
        let mut exact = Gp::new(g, water.clone(), unit()).unwrap();
        exact.add(&s).unwrap();
        let e = exact.posterior();
        let mut last = f64::INFINITY;
        for omega_l in [4.0, 5.0, 6.0, 7.0] {
            let mut sp = Gp::new(g, water.clone(), spectral(omega_l)).unwrap();
            sp.add(&s).unwrap();
            let (dm, dv) = distance(&sp.posterior(), &e);
            assert!(dm.max(dv) < last, "Ω l = {omega_l}: {dm:e} / {dv:e} after {last:e}");
            last = dm.max(dv);
        }
        assert!(last < 1e-5, "Ω l = 7: {last:e}");
    }

    #[test]
    fn updates_agree_with_a_rebuild_and_statistics_add_in_any_order_bit_for_bit() {
        let (g, water) = small();
        let s = spread(120);
        let cfg = spectral(5.0);
        let mut all = Gp::new(g, water.clone(), cfg).unwrap();
        all.add(&s).unwrap();
        let m = all.rows();
        assert!(s.len() > m / 4, "one batch this size is a rebuild");
        assert_eq!(all.spectral_counters().unwrap().1, 1);
        let mut steps = Gp::new(g, water.clone(), cfg).unwrap();
        for chunk in s.chunks(7) {
            steps.add(chunk).unwrap();
        }
        assert_eq!(steps.spectral_counters().unwrap().1, 0, "small batches are updates");
        let (dm, dv) = distance(&steps.posterior(), &all.posterior());
        assert!(dm < 1e-12 && dv < 1e-12, "updates against a rebuild: {dm:e} / {dv:e}");
        // The statistics of the two are the same bits, and so are those of two halves,
        // one shuffled, merged in either order.
        assert_eq!(steps.information(), all.information());
        let (a, b) = s.split_at(50);
        let mut b: Vec<Sample> = b.to_vec();
        b.reverse();
        b.swap(3, 40);
        let half = |part: &[Sample]| {
            let mut gp = Gp::new(g, water.clone(), cfg).unwrap();
            gp.add(part).unwrap();
            gp
        };
        for (first, second) in [(a, &b[..]), (&b[..], a)] {
            let mut gp = half(first);
            gp.merge(half(second).information().unwrap()).unwrap();
            assert_eq!(gp.information(), all.information());
            assert!(
                same_bits(&gp.posterior(), &all.posterior()),
                "the same bits as all at once"
            );
        }
    }

    #[test]
    fn path_samples_are_the_mean_along_their_path_in_both_modes() {
        let (g, water) = small();
        // Displacements over 40 s at 0.3 m/s: 12 m paths, longer than l/4.
        let s: Vec<Sample> = (0..25)
            .map(|k| {
                let (x, y) = (8.0 + 1.7 * k as f64, 6.0 + 1.1 * (k % 9) as f64);
                Sample::displacement(x, y, 0.3 + 0.01 * k as f64, 0.05 * (k % 3) as f64, 4e-4, 40.0)
            })
            .collect();
        assert!(s.iter().all(|x| x.path_length_m() >= 5.0));
        let mut exact = Gp::new(g, water.clone(), unit()).unwrap();
        exact.add(&s).unwrap();
        let mut sp = Gp::new(g, water.clone(), spectral(7.0)).unwrap();
        sp.add(&s[..10]).unwrap();
        sp.add(&s[10..]).unwrap();
        let (dm, dv) = distance(&sp.posterior(), &exact.posterior());
        assert!(dm < 1e-5 && dv < 1e-5, "paths, spectral against exact: {dm:e} / {dv:e}");
        assert_eq!(sp.information().unwrap().paths(), 25);
        // A batch's path Gram is summed in a canonical order: the same set in another
        // order is the same bits; batched otherwise it differs by rounding only.
        let mut shuffled = s.clone();
        shuffled.reverse();
        shuffled.swap(2, 17);
        let (mut one, mut other) = (
            Gp::new(g, water.clone(), spectral(7.0)).unwrap(),
            Gp::new(g, water.clone(), spectral(7.0)).unwrap(),
        );
        one.add(&s).unwrap();
        other.add(&shuffled).unwrap();
        assert_eq!(one.information(), other.information());
        // (A batch this small is a Woodbury update, whose rounding follows the batch's
        // order: what is rebuilt from the statistics is the same bits.)
        let rebuilt = |info: &Information| {
            let mut gp = Gp::new(g, water.clone(), spectral(7.0)).unwrap();
            gp.merge(info).unwrap();
            gp.posterior()
        };
        let (a, b) = (one.information().unwrap(), other.information().unwrap());
        assert!(same_bits(&rebuilt(a), &rebuilt(b)));
        let (dm, dv) = distance(&one.posterior(), &other.posterior());
        assert!(dm < 1e-12 && dv < 1e-12, "one order against another: {dm:e} / {dv:e}");
        let (dm, dv) = distance(&one.posterior(), &sp.posterior());
        assert!(dm < 1e-12 && dv < 1e-12, "one batch against two: {dm:e} / {dv:e}");
        // The same samples taken as points at their midpoints are another posterior.
        let points = GpConfig {
            path_min_l: f64::INFINITY,
            ..unit()
        };
        let mut at_points = Gp::new(g, water, points).unwrap();
        at_points.add(&s).unwrap();
        let (dm, _) = distance(&at_points.posterior(), &exact.posterior());
        assert!(dm > 1e-3, "points differ from paths: {dm:e}");
    }

    #[test]
    fn matern_kernels_converge_too_and_need_more_of_the_spectrum() {
        let (g, water) = small();
        let s = spread(40);
        for family in [Family::Matern32, Family::Matern52] {
            let kernel = Kernel {
                family,
                ..unit().kernel
            };
            let mut exact = Gp::new(g, water.clone(), GpConfig { kernel, ..unit() }).unwrap();
            exact.add(&s).unwrap();
            let at = |omega_l| {
                let mut sp = Gp::new(
                    g,
                    water.clone(),
                    GpConfig {
                        kernel,
                        ..spectral(omega_l)
                    },
                )
                .unwrap();
                sp.add(&s).unwrap();
                let (dm, dv) = distance(&sp.posterior(), &exact.posterior());
                dm.max(dv)
            };
            let (coarse, fine) = (at(5.0), at(12.0));
            println!("{family:?}: Ω l 5 {coarse:e}, 12 {fine:e}");
            assert!(fine < coarse / 2.0, "{family:?}: Ω l 5 {coarse:e}, 12 {fine:e}");
        }
    }

    #[test]
    fn sample_mean_prior_shifts_far_cells_to_the_mean() {
        let g = Grid::new(40, 8, 5.0, Point::default()).unwrap();
        let water = vec![true; g.len()];
        for mode in [Mode::Exact, Mode::SPECTRAL] {
            let cfg = GpConfig {
                prior_mean: PriorMean::SampleMean,
                mode,
                ..unit()
            };
            let mut gp = Gp::new(g, water.clone(), cfg).unwrap();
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
    }

    #[test]
    fn a_scalar_is_assimilated_like_a_flow_component() {
        let (g, water) = small();
        for mode in [Mode::Exact, Mode::SPECTRAL] {
            let cfg = GpConfig {
                with_scalar: true,
                mode,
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
            let mut ref_gp = Gp::new(g, water.clone(), GpConfig { mode, ..unit() }).unwrap();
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
    fn a_sample_beyond_the_exact_sums_is_named_and_nothing_is_kept() {
        let (g, water) = small();
        let mut gp = Gp::new(g, water, spectral(5.0)).unwrap();
        gp.add(&[Sample::flow(30.0, 20.0, 0.1, 0.0, NOISE)]).unwrap();
        let before = gp.posterior();
        let batch = [
            Sample::flow(10.0, 20.0, 0.1, 0.0, NOISE),
            Sample::flow(11.0, 20.0, 0.1, 0.0, 1e-12),
        ];
        let e = gp.add(&batch).unwrap_err();
        assert!(matches!(e, GpError::OutOfRange { sample: 1, .. }), "{e}");
        assert!(
            e.to_string().contains("sample row 1") && e.to_string().contains("1e-12"),
            "{e}"
        );
        assert_eq!(gp.samples(), 1);
        assert!(same_bits(&gp.posterior(), &before), "nothing of the batch was kept");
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
        // A spectral basis too fine for memory is refused before it is built.
        let e = Gp::new(g, field.water().to_vec(), spectral(60.0)).err().unwrap();
        assert!(matches!(e, GpError::BasisTooLarge { .. }), "{e}");
        assert!(e.to_string().contains("omega_l 60"), "{e}");
    }

    #[test]
    fn bad_settings_are_named() {
        let (g, water) = small();
        let cfg = GpConfig {
            kernel: Kernel::se(0.0, 20.0),
            ..unit()
        };
        let e = Gp::new(g, water.clone(), cfg).err().unwrap();
        assert!(e.to_string().contains("kernel.variance"), "{e}");
        let e = Gp::new(g, vec![true; 3], unit()).err().unwrap();
        assert!(e.to_string().contains("3 cells"), "{e}");
        let e = Gp::new(g, water, spectral(-1.0)).err().unwrap();
        assert!(e.to_string().contains("omega_l"), "{e}");
    }
}
