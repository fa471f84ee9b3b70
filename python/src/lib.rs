//! `driftfleet._native`: the library crates behind Python. Thin on purpose: each function
//! converts numpy arrays and keyword arguments to the library's types, calls the one
//! library function that does the work (the same the CLI calls), and converts back. The
//! Python layer (`driftfleet/__init__.py`) turns the columns into pandas and xarray.
//!
//! Long calls (advection, assimilation, missions) release the GIL and take it back only
//! to report progress.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use driftfleet_estimate::{
    Family, Gp, GpConfig, GpError, Kernel, Mode, NoiseModel, Posterior, PriorMean, RejectPolicy, Resolution, Sample,
    validate_samples,
};
use driftfleet_formats::run;
use driftfleet_mission::MissionConfig;
use driftfleet_ocean::advect::advect_batch_into;
use driftfleet_ocean::{
    Advection, Collect, DrifterPhysics, FlowField, GeoFrame, Grid, OceanError, Point, Scheme, TrackEnd, TrackPoint,
    TrackSink,
};
use driftfleet_scenario::{Scenario as Spec, ScenarioError};
use driftfleet_session::{RunTables, RunTag, SessionError};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyKeyError, PyOSError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

/// The most trajectory points one `advect` keeps (≈ 3 GB as float64 x, y and t), as the CLI.
const MAX_POINTS: f64 = driftfleet_ocean::advect::MAX_KEPT_POINTS;

/// A library error as the Python exception a user expects: a file that cannot be read as
/// `OSError`, anything else (a value that means nothing, a file's bad content) as
/// `ValueError`. The message is the CLI's. (A build without netCDF raises `RuntimeError`,
/// in `write_nc`.)
fn py_err(e: impl std::error::Error + 'static) -> PyErr {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        let more = s.to_string();
        if !text.contains(&more) {
            text = format!("{text}: {more}");
        }
        source = s.source();
    }
    let any: &(dyn std::error::Error + 'static) = &e;
    if let Some(driftfleet_formats::FormatError::Io { .. }) = any.downcast_ref::<driftfleet_formats::FormatError>() {
        return PyOSError::new_err(text);
    }
    if let Some(SessionError::Format(driftfleet_formats::FormatError::Io { .. })) = any.downcast_ref::<SessionError>() {
        return PyOSError::new_err(text);
    }
    PyValueError::new_err(text)
}

/// A progress callback from Python, called with (done, total); its first error is kept and
/// raised once the call is done.
struct Progress {
    callback: Option<Py<PyAny>>,
    error: std::sync::Mutex<Option<PyErr>>,
}

impl Progress {
    fn new(callback: Option<Py<PyAny>>) -> Self {
        Self {
            callback,
            error: std::sync::Mutex::new(None),
        }
    }

    fn report(&self, done: f64, total: f64) {
        let Some(cb) = &self.callback else { return };
        Python::attach(|py| {
            if let Err(e) = cb.call1(py, (done, total)) {
                let mut slot = self.error.lock().unwrap_or_else(|p| p.into_inner());
                slot.get_or_insert(e);
            }
        });
    }

    /// The first error the callback raised, raised again once the call is done.
    fn finish(self) -> PyResult<()> {
        match self.error.into_inner().unwrap_or_else(|p| p.into_inner()) {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// A flow field on a regular grid (rows along y, columns along x), land masked.
#[pyclass(frozen, module = "driftfleet._native")]
struct Field {
    inner: Arc<FlowField>,
    name: String,
}

fn grid_array<'py, T: Copy + numpy::Element>(py: Python<'py>, g: &Grid, values: Vec<T>) -> Bound<'py, PyArray2<T>> {
    Array2::from_shape_vec((g.rows, g.cols), values)
        .expect("grid-sized values")
        .into_pyarray(py)
}

#[pymethods]
impl Field {
    /// A field from numpy arrays of shape (rows, cols): u and v (m/s, along x and y),
    /// mask (True where water), the cell size (m) and the lower-left corner of cell (0, 0).
    #[staticmethod]
    #[pyo3(signature = (u, v, mask, cell_m, origin = (0.0, 0.0), name = None))]
    fn from_arrays(
        u: PyReadonlyArray2<'_, f64>,
        v: PyReadonlyArray2<'_, f64>,
        mask: PyReadonlyArray2<'_, bool>,
        cell_m: f64,
        origin: (f64, f64),
        name: Option<String>,
    ) -> PyResult<Field> {
        let shape = |a: &[usize]| (a[0], a[1]);
        let (rows, cols) = shape(u.shape());
        for (arg, s) in [("v", shape(v.shape())), ("mask", shape(mask.shape()))] {
            if s != (rows, cols) {
                return Err(PyValueError::new_err(format!(
                    "{arg}: shape {s:?}, but u has shape {:?}; u, v and mask must have one shape (rows, cols)",
                    (rows, cols)
                )));
            }
        }
        if !(cell_m.is_finite() && cell_m > 0.0) {
            return Err(PyValueError::new_err(format!(
                "cell_m={cell_m}: expected a positive cell size in metres"
            )));
        }
        if !(origin.0.is_finite() && origin.1.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "origin={origin:?}: expected finite (x_m, y_m) of the lower-left corner of cell (0, 0)"
            )));
        }
        let grid = Grid::new(cols, rows, cell_m, Point::new(origin.0, origin.1)).map_err(py_err)?;
        // Row-major, as the grid indexes cells (an ndarray iterates in logical order
        // whatever the memory layout). The field refuses a non-finite value in water and
        // ignores land's: its error, told by the array, row and column.
        let row_major = |a: numpy::ndarray::ArrayView2<'_, f64>| a.iter().copied().collect::<Vec<f64>>();
        let water: Vec<bool> = mask.as_array().iter().copied().collect();
        let inner = FlowField::new(grid, row_major(u.as_array()), row_major(v.as_array()), water).map_err(|e| match e {
            OceanError::NonFinite { name, i, j, value } => PyValueError::new_err(format!(
                "{}: {value} at row {j}, column {i}, a water cell (mask True); expected a finite velocity in m/s (or mask the cell as land)",
                name.trim_end_matches("_mps")
            )),
            e => py_err(e),
        })?;
        Ok(Field {
            inner: Arc::new(inner),
            name: name.unwrap_or_else(|| "from_arrays".into()),
        })
    }

    /// u (m/s, along x), shape (rows, cols), NaN on land.
    #[getter]
    fn u<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let f = &self.inner;
        grid_array(py, f.grid(), FlowField::nan_on_land(f.u_mps(), f.water()))
    }

    /// v (m/s, along y), shape (rows, cols), NaN on land.
    #[getter]
    fn v<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let f = &self.inner;
        grid_array(py, f.grid(), FlowField::nan_on_land(f.v_mps(), f.water()))
    }

    /// True where water, shape (rows, cols).
    #[getter]
    fn mask<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<bool>> {
        grid_array(py, self.inner.grid(), self.inner.water().to_vec())
    }

    #[getter]
    fn cell_m(&self) -> f64 {
        self.inner.grid().cell_size_m
    }

    /// (x_m, y_m) of the lower-left corner of cell (0, 0).
    #[getter]
    fn origin(&self) -> (f64, f64) {
        let o = self.inner.grid().origin;
        (o.x_m, o.y_m)
    }

    /// (rows, cols).
    #[getter]
    fn shape(&self) -> (usize, usize) {
        let g = self.inner.grid();
        (g.rows, g.cols)
    }

    /// Cell centres along x (m), one per column.
    #[getter]
    fn x(&self) -> Vec<f64> {
        self.inner.grid().centres_x_m()
    }

    /// Cell centres along y (m), one per row.
    #[getter]
    fn y(&self) -> Vec<f64> {
        self.inner.grid().centres_y_m()
    }

    #[getter]
    fn name(&self) -> String {
        self.name.clone()
    }

    /// (slowest, fastest) speed over water (m/s).
    fn speed_range(&self) -> (f64, f64) {
        self.inner.speed_range_mps()
    }

    fn __repr__(&self) -> String {
        let g = self.inner.grid();
        format!(
            "Field({:?}: {} rows × {} cols of {} m cells, {} water cells)",
            self.name,
            g.rows,
            g.cols,
            g.cell_size_m,
            self.inner.water().iter().filter(|w| **w).count()
        )
    }
}

/// A field by its spec (`norkyst:3`, `double-gyre`, …; `driftfleet field list`) or a field CSV.
#[pyfunction]
fn field(spec: &str) -> PyResult<Field> {
    let inner = driftfleet_session::load_field(spec).map_err(py_err)?;
    Ok(Field {
        inner: Arc::new(inner),
        name: spec.to_string(),
    })
}

/// One track's row of the output arrays, filled as the track is computed (no copy of
/// the points, which would cost as much as the advection), counted when it ends.
struct IntoRow<'a> {
    x: &'a mut [f64],
    y: &'a mut [f64],
    inside: &'a mut [bool],
    n: usize,
    done: &'a AtomicUsize,
}

impl TrackSink for IntoRow<'_> {
    type Output = TrackEnd;

    fn point(&mut self, p: TrackPoint) {
        if self.n < self.x.len() {
            self.x[self.n] = p.p.x_m;
            self.y[self.n] = p.p.y_m;
            self.inside[self.n] = p.inside;
        }
        self.n += 1;
    }

    fn finish(self, end: TrackEnd) -> TrackEnd {
        // The rows start as zeros (calloc: pages the kernel maps lazily, no writes): after a
        // track ends its row says NaN.
        let n = self.n.min(self.x.len());
        self.x[n..].fill(f64::NAN);
        self.y[n..].fill(f64::NAN);
        self.done.fetch_add(1, Ordering::Relaxed);
        end
    }
}

/// `len` zeros whose memory the kernel may back with 2 MiB pages: `advect`'s output is
/// new memory on every call, and touching it page by page (4 KiB) costs as much as an
/// eighth of the advection (as `driftfleet-estimate`'s `Square` explains for its
/// matrices). A memory hint: the contents are the same either way.
fn fresh_zeros<T: Clone + Default>(len: usize) -> Vec<T> {
    let v = vec![T::default(); len];
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let start = v.as_ptr() as usize;
        let end = start + len * std::mem::size_of::<T>();
        let (from, to) = (start.next_multiple_of(HUGE), end / HUGE * HUGE);
        if to > from {
            // SAFETY: [from, to) lies inside `v`'s allocation; the advice changes how its
            // pages are backed, not their contents.
            unsafe {
                libc::madvise(from as *mut libc::c_void, to - from, libc::MADV_HUGEPAGE);
            }
        }
    }
    v
}

/// Seeds as points: an (n, 2) array of x_m, y_m, every value finite.
fn seeds_of(seeds: &PyReadonlyArray2<'_, f64>) -> PyResult<Vec<Point>> {
    if seeds.shape()[1] != 2 {
        return Err(PyValueError::new_err(format!(
            "seeds: shape ({}, {}); expected (n, 2): one (x_m, y_m) per particle",
            seeds.shape()[0],
            seeds.shape()[1]
        )));
    }
    let starts: Vec<Point> = seeds
        .as_array()
        .rows()
        .into_iter()
        .map(|r| Point::new(r[0], r[1]))
        .collect();
    if let Some(k) = starts.iter().position(|p| !(p.x_m.is_finite() && p.y_m.is_finite())) {
        return Err(PyValueError::new_err(format!(
            "seeds: row {k} is ({}, {}); expected finite x_m, y_m",
            starts[k].x_m, starts[k].y_m
        )));
    }
    Ok(starts)
}

type Row<'a> = (&'a mut [f64], &'a mut [f64], &'a mut [bool]);

type AdvectOut<'py> = (
    Vec<f64>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<bool>>,
    Vec<&'static str>,
);

/// Advects particles from `seeds` (an (n, 2) array of x_m, y_m); returns the times (s),
/// x and y (n, steps + 1; NaN after a track ended), inside, and each track's end.
#[pyfunction]
#[pyo3(signature = (field, seeds, scheme, dt_s, duration_s, diffusivity_m2ps, slip_factor, seed, progress = None))]
#[allow(clippy::too_many_arguments)]
fn advect<'py>(
    py: Python<'py>,
    field: &Field,
    seeds: PyReadonlyArray2<'py, f64>,
    scheme: &str,
    dt_s: f64,
    duration_s: f64,
    diffusivity_m2ps: f64,
    slip_factor: f64,
    seed: u64,
    progress: Option<Py<PyAny>>,
) -> PyResult<AdvectOut<'py>> {
    let scheme = Scheme::parse(scheme).map_err(|_| {
        let names: Vec<&str> = Scheme::ALL.iter().map(|s| s.name()).collect();
        PyValueError::new_err(format!("scheme={scheme:?}: expected one of {}", names.join(", ")))
    })?;
    let cfg = Advection::new(scheme, dt_s, duration_s).map_err(|e| by_keyword(&e, py_err(e.clone())))?;
    let starts = seeds_of(&seeds)?;
    let points = starts.len() as f64 * (cfg.steps() as f64 + 1.0);
    if points > MAX_POINTS {
        return Err(PyValueError::new_err(format!(
            "duration={duration_s} at dt={dt_s} for {} seeds is {points:.3e} trajectory points; at most {MAX_POINTS:e} are kept (shorten the duration, lengthen dt or use fewer seeds)",
            starts.len()
        )));
    }
    let physics = DrifterPhysics {
        slip_factor,
        slip_velocity_mps: [0.0, 0.0],
        diffusivity_m2ps,
    };
    physics.validate().map_err(|e| by_keyword(&e, py_err(e.clone())))?;
    let f = field.inner.clone();
    let report = Progress::new(progress);
    let n = starts.len();
    let done = AtomicUsize::new(0);
    let steps = cfg.steps() as usize + 1;
    let mut x = fresh_zeros::<f64>(n * steps);
    let mut y = fresh_zeros::<f64>(n * steps);
    let mut inside = fresh_zeros::<bool>(n * steps);
    let ends: Vec<TrackEnd> = py.detach(|| {
        // Each seed's sink is made once (`advect_batch_into`): it takes its row.
        let rows: Vec<std::sync::Mutex<Option<Row<'_>>>> = x
            .chunks_mut(steps)
            .zip(y.chunks_mut(steps))
            .zip(inside.chunks_mut(steps))
            .map(|((x, y), i)| std::sync::Mutex::new(Some((x, y, i))))
            .collect();
        let sink = |k: usize| {
            let (x, y, inside) = rows[k]
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .take()
                .expect("one track per seed");
            IntoRow {
                x,
                y,
                inside,
                n: 0,
                done: &done,
            }
        };
        std::thread::scope(|scope| {
            let worker = scope.spawn(|| {
                if physics == DrifterPhysics::NONE {
                    advect_batch_into(&f, &starts, cfg, &sink)
                } else {
                    // A drifter's track is lazy: its points go to the same rows as they come.
                    physics.drift_batch_with(&f, &starts, cfg, seed, |k, mut track| {
                        let mut row = sink(k);
                        for point in track.by_ref() {
                            row.point(point);
                        }
                        row.finish(track.end().unwrap_or(TrackEnd::Duration))
                    })
                }
            });
            if report.callback.is_some() {
                while !worker.is_finished() {
                    report.report(done.load(Ordering::Relaxed) as f64, n as f64);
                    std::thread::sleep(std::time::Duration::from_millis(100));
                }
                report.report(n as f64, n as f64);
            }
            worker.join().expect("advection does not panic")
        })
    });
    report.finish()?;
    let times: Vec<f64> = (0..steps).map(|s| s as f64 * cfg.dt_s).collect();
    let arr = |v: Vec<f64>| Array2::from_shape_vec((n, steps), v).expect("sized").into_pyarray(py);
    let inside = Array2::from_shape_vec((n, steps), inside)
        .expect("sized")
        .into_pyarray(py);
    let ends = ends.iter().map(|e| e.name()).collect();
    Ok((times, arr(x), arr(y), inside, ends))
}

/// An error about a library setting, told by the Python keyword that sets it.
fn by_keyword(e: &(dyn std::error::Error + 'static), fallback: PyErr) -> PyErr {
    let keyword = |name: &str| -> Option<&'static str> {
        Some(match name {
            "dt_s" => "dt",
            "duration_s" => "duration",
            "diffusivity_m2ps" => "diffusivity",
            "slip_factor" => "slip_factor",
            _ => return None,
        })
    };
    match driftfleet_session::setting_of(e) {
        Some((name, value, expected)) => match keyword(&name) {
            Some(k) => PyValueError::new_err(format!("{k}={value}: expected {expected}")),
            None => fallback,
        },
        None => fallback,
    }
}

/// A posterior: mean and variance per cell, on its grid.
#[pyclass(frozen, module = "driftfleet._native")]
struct Estimate {
    post: Posterior,
    t_s: f64,
    frame: Option<GeoFrame>,
}

#[pymethods]
impl Estimate {
    /// Posterior mean of u (m/s), shape (rows, cols), NaN on land.
    #[getter]
    fn u_mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        grid_array(
            py,
            &self.post.grid,
            FlowField::nan_on_land(&self.post.mean_u, &self.post.water),
        )
    }

    /// Posterior mean of v (m/s), shape (rows, cols), NaN on land.
    #[getter]
    fn v_mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        grid_array(
            py,
            &self.post.grid,
            FlowField::nan_on_land(&self.post.mean_v, &self.post.water),
        )
    }

    /// Posterior variance of each component ((m/s)²), shape (rows, cols), NaN on land.
    #[getter]
    fn variance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        grid_array(
            py,
            &self.post.grid,
            FlowField::nan_on_land(&self.post.variance, &self.post.water),
        )
    }

    #[getter]
    fn mask<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<bool>> {
        grid_array(py, &self.post.grid, self.post.water.clone())
    }

    #[getter]
    fn x(&self) -> Vec<f64> {
        self.post.grid.centres_x_m()
    }

    #[getter]
    fn y(&self) -> Vec<f64> {
        self.post.grid.centres_y_m()
    }

    #[getter]
    fn cell_m(&self) -> f64 {
        self.post.grid.cell_size_m
    }

    /// Mission time of the update (s).
    #[getter]
    fn t_s(&self) -> f64 {
        self.t_s
    }

    /// Samples behind it.
    #[getter]
    fn samples(&self) -> usize {
        self.post.samples
    }

    /// The mean as a field (to advect through).
    fn to_field(&self) -> Field {
        Field {
            inner: Arc::new(self.post.mean_field()),
            name: "estimate".into(),
        }
    }

    /// Writes the estimate as CF-1.8 netCDF (`driftfleet_formats::estimate_nc`).
    fn to_netcdf(&self, path: PathBuf) -> PyResult<()> {
        write_nc(&path, &self.post, self.t_s, self.frame.as_ref())
    }
}

#[cfg(feature = "netcdf")]
fn write_nc(path: &Path, post: &Posterior, t_s: f64, frame: Option<&GeoFrame>) -> PyResult<()> {
    driftfleet_formats::estimate_nc::write(path, post, t_s, frame).map_err(py_err)
}

#[cfg(not(feature = "netcdf"))]
fn write_nc(path: &Path, _post: &Posterior, _t_s: f64, _frame: Option<&GeoFrame>) -> PyResult<()> {
    Err(PyRuntimeError::new_err(format!(
        "{}: this driftfleet wheel was built without netCDF support; build it with libnetcdf installed and `maturin build --release --features netcdf` (docs/python.md), or write the estimate with the CLI: `driftfleet assimilate … --out FILE.nc`",
        path.display()
    )))
}

/// Assimilates samples (columns as arrays; noise_var and dt_s may be NaN for "none given")
/// on the grid and water of `grid`.
#[pyfunction]
#[pyo3(signature = (grid, x_m, y_m, u_mps, v_mps, noise_var, dt_s, kernel, length_scale_cells, kernel_variance, default_noise_var, prior_mean, exact, omega_l, pad_l, skip_bad, progress = None))]
#[allow(clippy::too_many_arguments)]
fn assimilate(
    py: Python<'_>,
    grid: &Field,
    x_m: PyReadonlyArray1<'_, f64>,
    y_m: PyReadonlyArray1<'_, f64>,
    u_mps: PyReadonlyArray1<'_, f64>,
    v_mps: PyReadonlyArray1<'_, f64>,
    noise_var: PyReadonlyArray1<'_, f64>,
    dt_s: PyReadonlyArray1<'_, f64>,
    kernel: &str,
    length_scale_cells: f64,
    kernel_variance: f64,
    default_noise_var: f64,
    prior_mean: &str,
    exact: bool,
    omega_l: f64,
    pad_l: f64,
    skip_bad: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<(Estimate, usize)> {
    let family = Family::parse(kernel)
        .ok_or_else(|| PyValueError::new_err(format!("kernel={kernel:?}: expected se, matern32 or matern52")))?;
    let prior = PriorMean::parse(prior_mean)
        .ok_or_else(|| PyValueError::new_err(format!("prior_mean={prior_mean:?}: expected sample-mean or zero")))?;
    if !(default_noise_var.is_finite() && default_noise_var > 0.0) {
        return Err(PyValueError::new_err(format!(
            "noise_var={default_noise_var}: expected a positive variance in (m/s)²"
        )));
    }
    let g = *grid.inner.grid();
    let cols = [
        x_m.as_array(),
        y_m.as_array(),
        u_mps.as_array(),
        v_mps.as_array(),
        noise_var.as_array(),
        dt_s.as_array(),
    ];
    let n = cols[0].len();
    let samples: Vec<Sample> = (0..n)
        .map(|k| {
            let given = |c: usize, none: f64| if cols[c][k].is_nan() { none } else { cols[c][k] };
            Sample::displacement(
                cols[0][k],
                cols[1][k],
                cols[2][k],
                cols[3][k],
                given(4, default_noise_var),
                given(5, 0.0),
            )
        })
        .collect();
    let policy = if skip_bad {
        RejectPolicy::Skip
    } else {
        RejectPolicy::Error
    };
    let (samples, report) = validate_samples(&samples, &g, grid.inner.water(), false, policy).map_err(|e| {
        // The error names the sample's row (the DataFrame's position) itself.
        PyValueError::new_err(format!("samples: {e} (skip_bad=True leaves such samples out)"))
    })?;
    let cfg = GpConfig {
        kernel: Kernel {
            family,
            variance: kernel_variance,
            length_scale_m: length_scale_cells * g.cell_size_m,
        },
        prior_mean: prior,
        mode: if exact {
            Mode::Exact
        } else {
            Mode::Spectral(Resolution { omega_l, pad_l })
        },
        with_scalar: false,
        path_min_l: GpConfig::new(5.0).path_min_l,
    };
    let water = grid.inner.water().to_vec();
    let report_progress = Progress::new(progress);
    report_progress.report(0.0, 1.0);
    let post = py
        .detach(|| -> Result<Posterior, GpError> {
            let mut gp = Gp::new(g, water, cfg)?;
            gp.add(&samples)?;
            Ok(gp.posterior())
        })
        .map_err(|e| match e {
            GpError::Config { name, value, expected } => {
                // The keyword and the value as given (the library holds l in metres).
                let (k, given) = match name {
                    "kernel.variance" => ("kernel_variance", kernel_variance.to_string()),
                    "kernel.length_scale_m" => ("length_scale_cells", length_scale_cells.to_string()),
                    "omega_l" => ("omega_l", omega_l.to_string()),
                    "pad_l" => ("pad_l", pad_l.to_string()),
                    other => (other, value.to_string()),
                };
                PyValueError::new_err(format!("{k}={given}: expected {expected}"))
            }
            GpError::OutOfRange { sample, noise_var } => PyValueError::new_err(format!(
                "samples row {}: noise_var {noise_var:e} is below what the spectral statistics' exact sums hold (1e-9 (m/s)², and |value|/noise_var under 2^30); raise its noise_var or use exact=True",
                report.kept_rows[sample]
            )),
            e => py_err(e),
        })?;
    report_progress.report(1.0, 1.0);
    report_progress.finish()?;
    let skipped = n - report.accepted;
    Ok((
        Estimate {
            post,
            t_s: 0.0,
            frame: None,
        },
        skipped,
    ))
}

/// The default noise variance of a sample without its own ((m/s)²): a drifter sample from
/// fixes 5 s apart under the default noise model, as the CLI's `assimilate`.
#[pyfunction]
fn default_noise_var() -> f64 {
    NoiseModel::default().drifter_var(5.0, 0.0, 0.0)
}

/// The spectral GP's default resolution: (omega_l, pad_l).
#[pyfunction]
fn default_resolution() -> (f64, f64) {
    (Resolution::DEFAULT.omega_l, Resolution::DEFAULT.pad_l)
}

/// A scenario key set by a Python keyword: what errors about it say.
#[derive(Clone, Debug)]
struct Keyword {
    /// The scenario key (`strategy.f_n`).
    path: String,
    /// The keyword (`f_n`, or `fleet['drifters']` for a table's dict).
    word: String,
    /// The value as the user wrote it (`repr`).
    given: String,
}

/// A scenario: every key of `driftfleet scenario show`.
#[pyclass(module = "driftfleet._native")]
#[derive(Clone)]
struct Scenario {
    spec: Spec,
    /// The keys set by keyword (for errors).
    keywords: Vec<Keyword>,
}

/// `word=given`, the way a Python user wrote the setting.
fn keyword_of<'a>(keywords: &'a [Keyword], key: &str) -> Option<&'a Keyword> {
    keywords.iter().rev().find(|k| k.path == key)
}

/// The same setting in the user's words: a keyword they set; else, for a key nobody set that
/// follows one they did (the planner's assumed noise is the true noise unless set), that
/// one; else the file's line; else the key.
/// `shown` is how the value reads after the key when no keyword set it (` = 0`, or the
/// library's name and value in its own units, ` (kernel.length_scale_m = -5)`).
fn setting_words(spec: &Spec, keywords: &[Keyword], key: &str, shown: &str) -> String {
    const FOLLOWS: [(&str, &str); 3] = [
        ("estimate.assumed_diffusivity_m2ps", "fleet.diffusivity_m2ps"),
        ("estimate.assumed_gps_noise_m", "fleet.gps_noise_m"),
        ("estimate.assumed_asv_noise_mps", "fleet.asv_noise_mps"),
    ];
    if let Some(k) = keyword_of(keywords, key) {
        return format!("{}={}", k.word, k.given);
    }
    if let Some((_, leader)) = FOLLOWS.iter().find(|(follower, _)| *follower == key)
        && let Some(k) = keyword_of(keywords, leader)
    {
        return format!("{}={} (and {key}, which follows it)", k.word, k.given);
    }
    let origin = spec.origin(key);
    format!("{origin}scenario key `{key}`{shown}")
}

fn scenario_error(e: ScenarioError, spec: &Spec, keywords: &[Keyword]) -> PyErr {
    match &e {
        ScenarioError::Value {
            origin,
            key,
            value,
            expected,
        } if origin.is_empty() => PyValueError::new_err(format!(
            "{}: expected {expected}",
            setting_words(spec, keywords, key, &format!(" = {value}"))
        )),
        ScenarioError::Invalid {
            origin,
            key,
            value,
            why,
        } if origin.is_empty() => PyValueError::new_err(format!(
            "{}: {why}",
            setting_words(spec, keywords, key, &format!(" = {value}"))
        )),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// A Python value as TOML, for a scenario key.
fn toml_of(key: &str, keyword: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    use pyo3::types::{PyBool, PyFloat, PyInt, PyString, PyTuple};
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return v.extract::<i64>().map(toml::Value::Integer).map_err(|_| {
            PyValueError::new_err(format!(
                "{keyword}={}: too large for a scenario value (at most 2^63 − 1)",
                v.repr().map_or_else(|_| "?".into(), |r| r.to_string())
            ))
        });
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.try_iter()?.collect::<PyResult<_>>()?;
        return Ok(toml::Value::Array(
            items
                .iter()
                .map(|x| toml_of(key, keyword, x))
                .collect::<PyResult<_>>()?,
        ));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k.extract()?;
            t.insert(k.clone(), toml_of(&format!("{key}.{k}"), keyword, &x)?);
        }
        return Ok(toml::Value::Table(t));
    }
    Err(PyTypeError::new_err(format!(
        "{keyword}=: a {} cannot be a scenario value (scenario key `{key}`); expected a bool, int, float, str, list or dict",
        v.get_type().name()?
    )))
}

/// The default scenario as TOML, with `values` (key path → value) set.
fn scenario_doc(values: &[(String, toml::Value, String)]) -> PyResult<toml::Value> {
    let mut doc = toml::Value::try_from(Spec::default()).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    for (path, value, word) in values {
        let mut slot = &mut doc;
        let parts: Vec<&str> = path.split('.').collect();
        for (n, part) in parts.iter().enumerate() {
            let table = slot
                .as_table_mut()
                .ok_or_else(|| PyKeyError::new_err(format!("{word}=: scenario key `{path}` is not a table")))?;
            if n + 1 == parts.len() {
                table.insert(part.to_string(), value.clone());
                break;
            }
            slot = table
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        }
    }
    Ok(doc)
}

#[pymethods]
impl Scenario {
    /// The paper's defaults with `keys` (scenario key path → value) set in order:
    /// `keywords` names each key by the Python keyword that set it.
    #[staticmethod]
    fn from_keys(keys: Vec<(String, Bound<'_, PyAny>)>, keywords: Vec<(String, String)>) -> PyResult<Scenario> {
        let mut set = Vec::with_capacity(keys.len());
        let mut said = Vec::with_capacity(keys.len());
        for (n, (path, value)) in keys.iter().enumerate() {
            let word = keywords.get(n).map_or(path.clone(), |(_, w)| w.clone());
            let given = value.repr().map_or_else(|_| "?".into(), |r| r.to_string());
            set.push((path.clone(), toml_of(path, &word, value)?, word.clone()));
            said.push(Keyword {
                path: path.clone(),
                word,
                given,
            });
        }
        let spec: Spec = match scenario_doc(&set)?.try_into() {
            Ok(spec) => spec,
            Err(e) => {
                let e: toml::de::Error = e;
                // Which keyword the type is wrong for: the first that fails on its own.
                for ((path, value, _), k) in set.iter().zip(&said) {
                    let one = scenario_doc(&[(path.clone(), value.clone(), k.word.clone())])?;
                    if let Err(e) = one.try_into::<Spec>() {
                        return Err(PyValueError::new_err(format!(
                            "{}={}: {}",
                            k.word,
                            k.given,
                            e.message().trim()
                        )));
                    }
                }
                return Err(PyValueError::new_err(format!(
                    "scenario keywords: {}",
                    e.message().trim()
                )));
            }
        };
        spec.check().map_err(|e| scenario_error(e, &spec, &said))?;
        Ok(Scenario { spec, keywords: said })
    }

    /// A scenario file (TOML), errors naming its line and key as the CLI's.
    #[staticmethod]
    fn from_toml(path: PathBuf) -> PyResult<Scenario> {
        let text = std::fs::read_to_string(&path)
            .map_err(|e| PyOSError::new_err(format!("reading scenario {}: {e}", path.display())))?;
        let spec = Spec::parse(&path.display().to_string(), &text).map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Scenario {
            spec,
            keywords: Vec::new(),
        })
    }

    /// Every key, resolved, as TOML (what `driftfleet scenario show` prints).
    fn to_toml(&self) -> String {
        self.spec.to_toml()
    }

    #[getter]
    fn field(&self) -> String {
        self.spec.field_name()
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.spec.seed
    }

    #[getter]
    fn strategy(&self) -> String {
        self.spec.strategy.name.clone()
    }

    fn __repr__(&self) -> String {
        format!(
            "Scenario(field={:?}, strategy={:?}, f_n={}, b_n={}, seed={})",
            self.spec.field_name(),
            self.spec.strategy.name,
            self.spec.strategy.f_n,
            self.spec.strategy.b_n,
            self.spec.seed
        )
    }
}

/// A finished run: its tables as columns (the Python layer makes DataFrames of them).
#[pyclass(frozen, module = "driftfleet._native")]
struct Run {
    tables: RunTables,
    estimate: Option<Py<Estimate>>,
}

/// Columns of `rows` as a dict of lists, one `name => |row| value` per column.
macro_rules! table {
    ($py:expr, $rows:expr, $ty:ty, { $($name:literal => |$r:ident| $e:expr),* $(,)? }) => {{
        let d = PyDict::new($py);
        $( d.set_item($name, PyList::new($py, $rows.iter().map(|$r: &$ty| $e))?)?; )*
        Ok::<_, PyErr>(d)
    }};
}

#[pymethods]
impl Run {
    /// metrics.csv's columns.
    fn metrics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let rows: &[run::MetricsRow] = &self.tables.metrics;
        table!(py, rows, run::MetricsRow, {
            "t_s" => |r| r.t_s,
            "rmse_mps" => |r| r.rmse_mps,
            "rmse_u_mps" => |r| r.rmse_u_mps,
            "rmse_v_mps" => |r| r.rmse_v_mps,
            "rmse_speed_mps" => |r| r.rmse_speed_mps,
            "samples" => |r| r.samples,
            "gp_rows" => |r| r.gp_rows,
            "drifters_deployed" => |r| r.drifters_deployed,
            "drifters_active" => |r| r.drifters_active,
            "asv_distance_m" => |r| r.asv_distance_m,
            "decision" => |r| r.decision.clone(),
            "assimilate_s" => |r| r.assimilate_s,
            "reward_s" => |r| r.reward_s,
            "proposals_s" => |r| r.proposals_s,
            "decision_s" => |r| r.decision_s,
        })
    }

    /// samples.csv's columns.
    fn samples<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let rows: &[run::DeliveredRow] = &self.tables.samples;
        table!(py, rows, run::DeliveredRow, {
            "t_s" => |r| r.t_s,
            "source" => |r| r.source.to_string(),
            "x_m" => |r| r.x_m,
            "y_m" => |r| r.y_m,
            "u_mps" => |r| r.u_mps,
            "v_mps" => |r| r.v_mps,
            "noise_var" => |r| r.noise_var,
            "dt_s" => |r| r.dt_s,
        })
    }

    /// drifters.csv's columns (`fixes_rejected` as a dict of class → count).
    fn drifters<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let rows: &[run::DrifterRow] = &self.tables.drifters;
        table!(py, rows, run::DrifterRow, {
            "drifter" => |r| r.drifter,
            "released_s" => |r| r.released_s,
            "made" => |r| r.made,
            "received" => |r| r.received,
            "unsent" => |r| r.unsent,
            "overflowed" => |r| r.overflowed,
            "lost" => |r| r.lost,
            "fixes_rejected" => |r| r
                .fixes_rejected
                .iter()
                .cloned()
                .collect::<std::collections::BTreeMap<String, u64>>(),
        })
    }

    /// links.csv's columns, the delay histogram one column per bin as in the file.
    fn links<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let t = &self.tables.links;
        let rows: &[run::LinkRow] = &t.rows;
        let d = table!(py, rows, run::LinkRow, {
            "from" => |r| r.from.clone(),
            "to" => |r| r.to.clone(),
            "sent" => |r| r.sent,
            "delivered" => |r| r.delivered,
            "dropped_loss" => |r| r.dropped_loss,
            "dropped_burst" => |r| r.dropped_burst,
            "dropped_range" => |r| r.dropped_range,
        })?;
        for (b, name) in run::delay_columns(&t.delay_bins_s).iter().enumerate() {
            d.set_item(
                name,
                PyList::new(py, rows.iter().map(|r| r.delay_histogram.get(b).copied().unwrap_or(0)))?,
            )?;
        }
        d.set_item(
            "longest_silence_s",
            PyList::new(py, rows.iter().map(|r| r.longest_silence_s))?,
        )?;
        Ok(d)
    }

    /// planners.csv's columns, for a fleet of planners (None otherwise).
    fn planners<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let Some(rows) = &self.tables.planners else {
            return Ok(None);
        };
        let rows: &[run::PlannerRow] = rows;
        table!(py, rows, run::PlannerRow, {
            "t_s" => |r| r.t_s,
            "model" => |r| r.model.clone(),
            "rmse_mps" => |r| r.rmse_mps,
            "samples" => |r| r.samples,
        })
        .map(Some)
    }

    /// summary.json, as JSON text.
    fn summary_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.tables.summary).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// The final estimate (a mission run from Python; None for a folder read back).
    #[getter]
    fn estimate(&self, py: Python<'_>) -> Option<Py<Estimate>> {
        self.estimate.as_ref().map(|e| e.clone_ref(py))
    }
}

/// A scenario's truth and mission, its errors in the user's words.
fn mission_of(scenario: &Scenario) -> PyResult<(Arc<FlowField>, MissionConfig)> {
    let spec = &scenario.spec;
    if let Some(i) = &spec.import {
        return Err(PyValueError::new_err(format!(
            "scenario [import] of {}: the Python package reads no netCDF; import it once with `driftfleet field import` and name the CSV in field=",
            i.file
        )));
    }
    let truth = Arc::new(driftfleet_session::load_field(&spec.field).map_err(py_err)?);
    let cfg = driftfleet_session::mission_config(spec, &truth).map_err(|e| match e {
        SessionError::Scenario(e) => scenario_error(e, spec, &scenario.keywords),
        e => mission_setting_error(&e, scenario).unwrap_or_else(|| py_err(e)),
    })?;
    Ok((truth, cfg))
}

/// The run folder's rows of a mission run in memory (`driftfleet mission`'s).
fn tables_of(
    truth: &FlowField,
    cfg: &MissionConfig,
    spec: &Spec,
    done: &driftfleet_session::Finished,
) -> Result<RunTables, SessionError> {
    let tag = RunTag::single(cfg);
    driftfleet_session::tables(
        truth,
        cfg,
        &spec.field_name(),
        &done.result,
        done.wall_s,
        "in-memory",
        &tag,
    )
}

/// Runs `scenario` with the in-memory driver, as `driftfleet mission` does.
#[pyfunction]
#[pyo3(signature = (scenario, progress = None))]
fn run_mission(py: Python<'_>, scenario: &Scenario, progress: Option<Py<PyAny>>) -> PyResult<Run> {
    let (truth, cfg) = mission_of(scenario)?;
    let report = Progress::new(progress);
    let total_s = cfg.asv_time_s;
    let mut last_minute = -1.0;
    let finished = py
        .detach(|| {
            let mut tick = |t_s: f64| {
                let minute = (t_s / 60.0).floor();
                if minute > last_minute {
                    last_minute = minute;
                    report.report(t_s.min(total_s), total_s);
                }
            };
            let done = driftfleet_session::run_in_memory(&truth, &cfg, Vec::new(), &mut tick);
            // The mission can end short of the ASV's time (a pattern done): a bar ends full.
            report.report(total_s, total_s);
            done
        })
        .map_err(py_err)?;
    report.finish()?;
    let tables = tables_of(&truth, &cfg, &scenario.spec, &finished).map_err(py_err)?;
    let t_s = finished.result.final_posterior_s();
    let estimate = Py::new(
        py,
        Estimate {
            post: finished.result.final_posterior,
            t_s,
            frame: cfg.frame,
        },
    )?;
    Ok(Run {
        tables,
        estimate: Some(estimate),
    })
}

/// A mission setting's error in the user's words (`setting_words`).
fn mission_setting_error(e: &SessionError, scenario: &Scenario) -> Option<PyErr> {
    let (name, value, expected) = driftfleet_session::setting_of(e)?;
    let key = driftfleet_session::scenario_key(&name)?;
    Some(PyValueError::new_err(format!(
        "{}: expected {expected}",
        setting_words(&scenario.spec, &scenario.keywords, key, &format!(" ({name} = {value})"))
    )))
}

/// A run folder the CLI wrote (`mission`, `run`, `launch`, a study's `runs/ID`).
#[pyfunction]
fn read_run(folder: PathBuf) -> PyResult<Run> {
    if !folder.is_dir() {
        return Err(PyOSError::new_err(format!(
            "{}: no such run folder (expected the folder a mission wrote: summary.json, metrics.csv, …)",
            folder.display()
        )));
    }
    if !folder.join(run::SUMMARY).is_file() {
        return Err(PyOSError::new_err(format!(
            "{}: no {}; expected the folder a mission wrote (summary.json, metrics.csv, samples.csv, …)",
            folder.display(),
            run::SUMMARY
        )));
    }
    let planners = folder.join(run::PLANNERS);
    let tables = RunTables {
        metrics: run::read_metrics(&folder.join(run::METRICS)).map_err(py_err)?,
        samples: run::read_samples(&folder.join(run::SAMPLES)).map_err(py_err)?,
        links: run::read_links(&folder.join(run::LINKS)).map_err(py_err)?,
        drifters: run::read_drifters(&folder.join(run::DRIFTERS)).map_err(py_err)?,
        planners: if planners.is_file() {
            Some(run::read_planners(&planners).map_err(py_err)?)
        } else {
            None
        },
        summary: run::read_summary(&folder.join(run::SUMMARY)).map_err(py_err)?,
    };
    Ok(Run { tables, estimate: None })
}

/// The finished runs' ids of a study folder, in id order (each checked readable).
#[pyfunction]
fn study_run_ids(folder: PathBuf) -> PyResult<Vec<String>> {
    let runs = driftfleet_study::read_runs(&folder).map_err(|e| match e {
        driftfleet_study::StudyError::File { path, reason } => {
            PyOSError::new_err(format!("{path}: {reason} (expected a study folder with runs/)"))
        }
        e => py_err(e),
    })?;
    Ok(runs.into_iter().map(|r| r.id).collect())
}

type XyArrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

/// The library's own trajectories for `seeds` (pure advection), collected as the CLI's
/// `advect` collects them (`Collect`), as (n, steps + 1) arrays: what the tests hold
/// `advect`'s arrays to, bit for bit.
#[pyfunction]
fn advect_collected<'py>(
    py: Python<'py>,
    field: &Field,
    seeds: PyReadonlyArray2<'py, f64>,
    scheme: &str,
    dt_s: f64,
    duration_s: f64,
) -> PyResult<XyArrays<'py>> {
    let starts = seeds_of(&seeds)?;
    let scheme = Scheme::parse(scheme).map_err(py_err)?;
    let cfg = Advection::new(scheme, dt_s, duration_s).map_err(py_err)?;
    let tracks = advect_batch_into(&field.inner, &starts, cfg, |_| Collect::default());
    let steps = cfg.steps() as usize + 1;
    let (mut x, mut y) = (
        vec![f64::NAN; starts.len() * steps],
        vec![f64::NAN; starts.len() * steps],
    );
    for (k, t) in tracks.iter().enumerate() {
        for (s, p) in t.points.iter().enumerate().take(steps) {
            (x[k * steps + s], y[k * steps + s]) = (p.p.x_m, p.p.y_m);
        }
    }
    let arr = |v: Vec<f64>| {
        Array2::from_shape_vec((starts.len(), steps), v)
            .expect("sized")
            .into_pyarray(py)
    };
    Ok((arr(x), arr(y)))
}

/// The bench's Rust side: the library call `advect` makes, timed in Rust without the
/// bindings (seconds of the fastest of `repeats`).
#[pyfunction]
fn bench_advect_rust(
    py: Python<'_>,
    field: &Field,
    seeds: PyReadonlyArray2<'_, f64>,
    dt_s: f64,
    duration_s: f64,
    repeats: usize,
) -> PyResult<f64> {
    let starts = seeds_of(&seeds)?;
    let cfg = Advection::new(Scheme::Rk4, dt_s, duration_s).map_err(py_err)?;
    let f = field.inner.clone();
    Ok(py.detach(|| {
        (0..repeats.max(1))
            .map(|_| {
                let t = std::time::Instant::now();
                let tracks = advect_batch_into(&f, &starts, cfg, |_| Collect::default());
                std::hint::black_box(tracks);
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    }))
}

/// The bench's Rust side: the mission `run_mission` runs and its tables, timed in Rust
/// (seconds of the fastest of `repeats`).
#[pyfunction]
fn bench_mission_rust(py: Python<'_>, scenario: &Scenario, repeats: usize) -> PyResult<f64> {
    let (truth, cfg) = mission_of(scenario)?;
    let spec = &scenario.spec;
    py.detach(|| {
        let mut best = f64::INFINITY;
        for _ in 0..repeats.max(1) {
            let t = std::time::Instant::now();
            let done = driftfleet_session::run_in_memory(&truth, &cfg, Vec::new(), &mut |_| {})?;
            std::hint::black_box(tables_of(&truth, &cfg, spec, &done)?);
            best = best.min(t.elapsed().as_secs_f64());
        }
        Ok::<f64, SessionError>(best)
    })
    .map_err(py_err)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Field>()?;
    m.add_class::<Estimate>()?;
    m.add_class::<Scenario>()?;
    m.add_class::<Run>()?;
    m.add_function(wrap_pyfunction!(field, m)?)?;
    m.add_function(wrap_pyfunction!(advect, m)?)?;
    m.add_function(wrap_pyfunction!(assimilate, m)?)?;
    m.add_function(wrap_pyfunction!(default_noise_var, m)?)?;
    m.add_function(wrap_pyfunction!(default_resolution, m)?)?;
    m.add_function(wrap_pyfunction!(run_mission, m)?)?;
    m.add_function(wrap_pyfunction!(read_run, m)?)?;
    m.add_function(wrap_pyfunction!(study_run_ids, m)?)?;
    m.add_function(wrap_pyfunction!(advect_collected, m)?)?;
    m.add_function(wrap_pyfunction!(bench_advect_rust, m)?)?;
    m.add_function(wrap_pyfunction!(bench_mission_rust, m)?)?;
    m.add("NETCDF", cfg!(feature = "netcdf"))?;
    Ok(())
}
