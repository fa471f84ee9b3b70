//! The variance-drop stand-in and the exact drop against a real GP update, and the
//! planner's paths against the grid and land.

use driftfleet_estimate::{Gp, GpConfig, Mode, NoiseModel, Sample};
use driftfleet_mission::{LookAhead, MissionConfig, Strategy, run_mission};
use driftfleet_ocean::{Grid, Point, embedded};
use driftfleet_plan::{ExactDrop, PosteriorCovariance, ValueIteration, VarianceDrop, ViParams, VisitModel};

struct Covariance<'a>(&'a Gp);

impl PosteriorCovariance for Covariance<'_> {
    fn covariance(&self, x: usize, cells: &[usize]) -> Vec<f64> {
        self.0.covariance(x, cells)
    }
}

fn exact_gp(grid: Grid, water: Vec<bool>) -> Gp {
    Gp::new(
        grid,
        water,
        GpConfig {
            mode: Mode::Exact,
            ..GpConfig::new(grid.cell_size_m)
        },
    )
    .unwrap()
}

/// max |U_standin − U_gp| / σ² after one more ASV sample at `x`, for the variance drop
/// and for the paper's negate-on-visit (which lowers only x, to −U(x)).
fn standin_error(gp: &mut Gp, x: (usize, usize)) -> (f64, f64) {
    let before = gp.posterior();
    let g = before.grid;
    let cfg = *gp.config();
    let noise = NoiseModel::default().asv_var();
    let mut drop = VarianceDrop::new(
        g,
        &before.variance,
        cfg.kernel.variance,
        cfg.kernel.length_scale_m,
        noise,
        3.0,
    );
    drop.sample_at(x, |_| 0.0);
    let c = g.cell_centre(x.0, x.1);
    gp.add(&[Sample::flow(c.x_m, c.y_m, 0.1, 0.0, noise)]).unwrap();
    let after = gp.posterior();
    let xk = g.index(x.0, x.1);
    let worst = |predicted: &dyn Fn(usize) -> f64| {
        (0..g.len())
            .filter(|&k| before.water[k])
            .map(|k| (predicted(k) - after.variance[k]).abs() / cfg.kernel.variance)
            .fold(0.0, f64::max)
    };
    let negate = |k: usize| {
        if k == xk {
            -before.variance[k]
        } else {
            before.variance[k]
        }
    };
    (worst(&|k| drop.variance()[k]), worst(&negate))
}

#[test]
fn the_variance_drop_equals_a_real_gp_update_in_unexplored_water() {
    // Nothing sampled within reach: the posterior covariance is the prior kernel, and the
    // stand-in is exact to the disc's cut-off (ρ² = e^−9 = 1.2e-4 at 3 l).
    let field = embedded::norkyst(0).unwrap();
    let mut gp = exact_gp(*field.grid(), field.water().to_vec());
    gp.add(&[Sample::flow(700.0, 450.0, 0.2, 0.1, 1e-4)]).unwrap();
    let (e, paper) = standin_error(&mut gp, (40, 30));
    println!("unexplored: max |ΔU|/σ² = {e:.2e} (negate-on-visit: {paper:.2e})");
    assert!(e < 1.3e-4, "{e}");
    assert!(paper > 0.9, "negating one cell misses the drop around it: {paper}");
}

#[test]
fn the_variance_drop_stays_close_to_a_real_gp_update_next_to_samples() {
    // Next to an ASV lane and a drifter track the stand-in's Σ(c, x) ≈ ρ √(U(c) U(x)) is an
    // approximation (it ignores the screening by the samples between c and x): stated
    // bound 0.2 σ² (measured 0.06–0.14).
    let field = embedded::norkyst(0).unwrap();
    let g = *field.grid();
    let mut gp = exact_gp(g, field.water().to_vec());
    let lane: Vec<Sample> = (10..60)
        .map(|i| {
            let c = g.cell_centre(i, 40);
            Sample::flow(c.x_m, c.y_m, 0.1, 0.0, 1e-4)
        })
        .collect();
    let track: Vec<Sample> = (0..120)
        .map(|k| Sample::flow(80.0 + 1.3 * k as f64, 150.0 + 0.4 * k as f64, 0.2, 0.1, 4.1e-3))
        .collect();
    gp.add(&lane).unwrap();
    gp.add(&track).unwrap();
    let (mut worst, mut sum, mut sum_paper) = (0.0f64, 0.0, 0.0);
    for x in [(35, 43), (35, 38), (30, 33), (50, 36), (20, 40)] {
        let mut copy = exact_gp(g, field.water().to_vec());
        copy.add(&lane).unwrap();
        copy.add(&track).unwrap();
        let (e, paper) = standin_error(&mut copy, x);
        println!("next to samples at {x:?}: max |ΔU|/σ² = {e:.2e} (negate-on-visit: {paper:.2e})");
        worst = worst.max(e);
        sum += e;
        sum_paper += paper;
    }
    drop(gp);
    assert!(worst < 0.2, "{worst}");
    // Closer than negate-on-visit on the whole; negating wins only when the cell entered
    // was sampled already (there the stand-in still lowers its neighbours).
    assert!(sum < 0.5 * sum_paper, "{sum} against {sum_paper}");
}

#[test]
fn the_exact_drop_of_planned_samples_is_the_gp_update_in_both_modes() {
    // Two planned samples next to an ASV lane and a drifter track: the exact drop, the
    // second corrected by the first, against adding both samples to the GP. Over a disc of
    // 5 l it is exact to 4e-5 of σ² (exact mode; 7e-8 at 6 l) and to 1e-4 (spectral, what
    // the basis leaves out). Next to near-noiseless ASV samples the posterior covariance
    // reaches further than the prior's: a 3 l disc misses drops of 3.7e-2 σ² here, 4 l of
    // 3e-3.
    let field = embedded::norkyst(0).unwrap();
    let g = *field.grid();
    let lane: Vec<Sample> = (10..60)
        .map(|i| {
            let c = g.cell_centre(i, 40);
            Sample::flow(c.x_m, c.y_m, 0.1, 0.0, 1e-4)
        })
        .collect();
    let track: Vec<Sample> = (0..120)
        .map(|k| Sample::flow(80.0 + 1.3 * k as f64, 150.0 + 0.4 * k as f64, 0.2, 0.1, 4.1e-3))
        .collect();
    for mode in [Mode::Exact, Mode::SPECTRAL] {
        let cfg = GpConfig {
            mode,
            ..GpConfig::new(g.cell_size_m)
        };
        let mut gp = Gp::new(g, field.water().to_vec(), cfg).unwrap();
        gp.add(&lane).unwrap();
        gp.add(&track).unwrap();
        let before = gp.posterior();
        let noise = NoiseModel::default().asv_var();
        let planned = [(35, 43), (36, 44)];
        let source = Covariance(&gp);
        let mut drop = ExactDrop::new(
            g,
            &before.variance,
            &source,
            cfg.kernel.variance,
            cfg.kernel.length_scale_m,
            noise,
            5.0,
        );
        for &x in &planned {
            drop.sample_at(x, |_| 0.0);
        }
        let predicted = drop.variance().to_vec();
        let mut after = gp.clone();
        for &(i, j) in &planned {
            let c = g.cell_centre(i, j);
            after.add(&[Sample::flow(c.x_m, c.y_m, 0.1, 0.0, noise)]).unwrap();
        }
        let after = after.posterior();
        let worst = (0..g.len())
            .filter(|&k| before.water[k])
            .map(|k| (predicted[k] - after.variance[k]).abs() / cfg.kernel.variance)
            .fold(0.0, f64::max);
        println!("{mode:?}: exact drop of two planned samples, max |ΔU|/σ² = {worst:.2e}");
        assert!(worst < 2e-4, "{mode:?}: {worst}");
    }
}

#[test]
fn both_planners_keep_their_paths_on_the_grid_and_off_land() {
    // A field with an island and a wall of land; every path move is to an adjacent water
    // cell inside the grid.
    let base = embedded::norkyst(3).unwrap();
    let g = *base.grid();
    let land: Vec<bool> = (0..g.len())
        .map(|k| {
            let (i, j) = g.cell(k);
            (60..70).contains(&i) && (20..60).contains(&j) || (100..110).contains(&i) && (50..56).contains(&j)
        })
        .collect();
    let truth = base.with_land(&land).unwrap();
    for planner in LookAhead::ALL {
        let mut cfg = MissionConfig::paper(Strategy::Adaptive, g.cell_size_m);
        cfg.planner = planner;
        cfg.vi.gamma = planner.default_gamma();
        cfg.asv_time_s = 1800.0;
        let r = run_mission(&truth, &cfg, Box::new(|| 0.0), &mut |_| {}).unwrap();
        let mut prev: Option<(usize, usize)> = None;
        for p in &r.asv_paths[0] {
            let (i, j) = g.cell_of(*p).expect("on the grid");
            assert!(truth.is_water(i, j), "{planner:?} entered land at ({i}, {j})");
            if let Some((a, b)) = prev {
                assert!(
                    a.abs_diff(i) <= 1 && b.abs_diff(j) <= 1,
                    "{planner:?} jumped ({a}, {b}) → ({i}, {j})"
                );
            }
            prev = Some((i, j));
        }
        assert!(
            r.asv_paths[0].len() > 200,
            "{planner:?} sailed {} cells",
            r.asv_paths[0].len()
        );
    }
    // The planner's own paths, long ones included, on the variance-drop model.
    let reward: Vec<f64> = (0..g.len()).map(|k| if land[k] { 0.0 } else { 1.0 }).collect();
    let water = truth.water().to_vec();
    let params = ViParams {
        gamma: 0.99,
        discount_by_time: true,
        ..ViParams::default()
    };
    let mut vi = ValueIteration::new(g, &water, &reward, params);
    let variance: Vec<f64> = water.iter().map(|&w| if w { 0.025 } else { f64::NAN }).collect();
    let mut visit = VisitModel::VarianceDrop(VarianceDrop::new(g, &variance, 0.025, 20.0, 1e-4, 3.0));
    let (path, _) = vi.plan_path((59, 40), 400, &mut visit);
    assert_eq!(path.len(), 400);
    let mut at = (59usize, 40usize);
    for &c in &path {
        assert!(c.0 < g.cols && c.1 < g.rows && water[g.index(c.0, c.1)], "{c:?}");
        assert!(at.0.abs_diff(c.0) <= 1 && at.1.abs_diff(c.1) <= 1 && at != c);
        at = c;
    }
    let _ = Point::default();
}
