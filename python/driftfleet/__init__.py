"""driftfleet from Python: flow fields, advection, the spectral GP and missions of an ASV
and its drifters, through the same library code as the ``driftfleet`` command line.

Units are SI and named: metres (``x_m``, ``cell_m``), seconds (``dt_s``), m/s (``u_mps``).
Arrays on a grid have shape (rows, cols): row j runs along y, column i along x, cell
(i, j)'s centre at ``origin + ((i + 0.5) cell_m, (j + 0.5) cell_m)``; land is NaN.

Long calls release the GIL and take ``progress=``: a callable ``progress(done, total)``,
``True`` for a tqdm bar (when tqdm is installed), or None.
"""

from __future__ import annotations

import json
import numbers
import os
from dataclasses import dataclass
from typing import Any, Callable, Optional, Union

import numpy as np
import pandas as pd

from . import _native
from ._keys import KEYWORDS, TABLES

__all__ = [
    "Field",
    "Estimate",
    "Trajectories",
    "Scenario",
    "MissionRun",
    "Study",
    "field",
    "advect",
    "assimilate",
    "run_mission",
    "read_run",
    "read_study",
    "NETCDF",
    "KEYWORDS",
]

#: Whether this build writes netCDF (`Estimate.to_netcdf`); the default wheel does not.
NETCDF: bool = _native.NETCDF

Progress = Union[None, bool, Callable[[float, float], Any]]

# Scenario keys that hold a duration ("2h"): a number there is seconds, as in advect.
_DURATION_KEYS = {
    "fleet.asv_time",
    "fleet.drifter_life",
    "fleet.deploy_time",
    "fleet.fix_period",
    "estimate.sample_window",
    "comms.silence",
    "clock.run",
    "clock.lost_after",
}


def _plain(value):
    """numpy scalars and arrays as the Python numbers and lists they hold."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _number(value, keyword: str, what: str) -> float:
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return float(value)
    raise TypeError(f"{keyword}={value!r}: expected {what}")


def _as_field(grid, keyword: str):
    """A Field, or a field named by its spec or its CSV's path."""
    if isinstance(grid, Field):
        return grid
    if isinstance(grid, (str, os.PathLike)):
        return field(grid)
    raise TypeError(f"{keyword}: a {type(grid).__name__}; expected a driftfleet.Field, a field spec or a field CSV's path")


def _read_only(a):
    # Each access returns a new array: a write into it would change nothing, so refuse it.
    a.flags.writeable = False
    return a


def _progress(progress: Progress, what: str):
    """A (callback, close) pair for the native calls."""
    if progress is None or progress is False:
        return None, lambda: None
    if progress is True:
        try:
            from tqdm.auto import tqdm
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("progress=True needs tqdm (pip install tqdm); or pass a callable progress(done, total)") from e
        bar = tqdm(desc=what, total=1.0)

        def tick(done, total):
            bar.total = total
            bar.n = done
            bar.refresh()

        return tick, bar.close
    if not callable(progress):
        raise TypeError(f"progress={progress!r}: expected None, True (tqdm) or a callable progress(done, total)")
    return progress, lambda: None


def _grid_dataset(grid, variables: dict, attrs: dict):
    """An xarray Dataset of (rows, cols) arrays on ``grid``'s cell centres (m)."""
    import xarray as xr

    return xr.Dataset(
        {name: (("y", "x"), values, meta) for name, (values, meta) in variables.items()},
        coords={"x": ("x", grid.x, {"units": "m"}), "y": ("y", grid.y, {"units": "m"})},
        attrs=attrs,
    )


class Field:
    """A flow field on a regular grid: ``u``, ``v`` (m/s along x and y) and ``mask`` (True
    where water) of shape (rows, cols), cell centres ``x`` and ``y`` (m), ``cell_m`` (m)."""

    def __init__(self, native):
        self._native = native

    @staticmethod
    def from_arrays(u, v, mask, cell_m, origin=(0.0, 0.0), name=None) -> "Field":
        """A field from arrays of shape (rows, cols): ``u``, ``v`` (m/s along x and y;
        land values are ignored), ``mask`` (True where water), the cell size ``cell_m``
        (m) and the lower-left corner of cell (0, 0) (m). ValueError names the argument
        that is wrong."""
        # A masked array's masked cells are missing values (netCDF fill values): NaN, so
        # that a masked cell the mask calls water is refused by name, not read as 1e20.
        u = np.ascontiguousarray(np.ma.filled(np.ma.asarray(u, dtype=np.float64), np.nan) if np.ma.isMaskedArray(u) else u, dtype=np.float64)
        v = np.ascontiguousarray(np.ma.filled(np.ma.asarray(v, dtype=np.float64), np.nan) if np.ma.isMaskedArray(v) else v, dtype=np.float64)
        mask = np.asarray(mask)
        for arg, a in (("u", u), ("v", v), ("mask", mask)):
            if a.ndim != 2:
                raise ValueError(f"{arg}: {a.ndim}-dimensional; expected a 2-D array of shape (rows, cols)")
        if mask.dtype != np.bool_:
            raise ValueError(f"mask: dtype {mask.dtype}; expected booleans (True where water)")
        cell_m = _number(cell_m, "cell_m", "a number of metres")
        origin = tuple(_number(o, "origin", "(x_m, y_m) in metres") for o in origin)
        return Field(_native.Field.from_arrays(u, v, np.ascontiguousarray(mask), cell_m, origin, name))

    u = property(lambda self: _read_only(self._native.u), doc="u (m/s, along x), shape (rows, cols), NaN on land (a read-only copy)")
    v = property(lambda self: _read_only(self._native.v), doc="v (m/s, along y), shape (rows, cols), NaN on land (a read-only copy)")
    mask = property(lambda self: _read_only(self._native.mask), doc="True where water, shape (rows, cols) (a read-only copy)")
    x = property(lambda self: np.asarray(self._native.x), doc="cell centres along x (m), one per column")
    y = property(lambda self: np.asarray(self._native.y), doc="cell centres along y (m), one per row")
    cell_m = property(lambda self: self._native.cell_m, doc="cell size (m)")
    origin = property(lambda self: self._native.origin, doc="(x_m, y_m) of the lower-left corner of cell (0, 0)")
    shape = property(lambda self: self._native.shape, doc="(rows, cols)")
    name = property(lambda self: self._native.name, doc="the spec or file it came from")

    def speed_range(self):
        """(slowest, fastest) speed over water (m/s)."""
        return self._native.speed_range()

    def to_xarray(self):
        """The field as an xarray Dataset on (y, x)."""
        return _grid_dataset(
            self,
            {
                "u_mps": (self.u, {"units": "m s-1", "long_name": "velocity along x"}),
                "v_mps": (self.v, {"units": "m s-1", "long_name": "velocity along y"}),
                "water": (self.mask, {}),
            },
            {"name": self.name, "cell_m": self.cell_m},
        )

    def __repr__(self):
        return repr(self._native)


def field(spec) -> Field:
    """A field by its spec (``"norkyst:3"``, ``"double-gyre"``; ``driftfleet field list``)
    or the path of a field CSV (``i,j,x_m,y_m,u_mps,v_mps``)."""
    return Field(_native.field(os.fspath(spec)))


class Estimate:
    """A GP posterior on a grid: ``u_mean``, ``v_mean`` (m/s) and ``variance`` ((m/s)², of
    each component) of shape (rows, cols), NaN on land; ``t_s`` the mission time of the
    update (s), ``samples`` how many samples it holds."""

    def __init__(self, native):
        self._native = native

    u_mean = property(lambda self: _read_only(self._native.u_mean), doc="posterior mean of u (m/s), (rows, cols)")
    v_mean = property(lambda self: _read_only(self._native.v_mean), doc="posterior mean of v (m/s), (rows, cols)")
    variance = property(lambda self: _read_only(self._native.variance), doc="posterior variance ((m/s)²), (rows, cols)")
    mask = property(lambda self: _read_only(self._native.mask), doc="True where water")
    x = property(lambda self: np.asarray(self._native.x), doc="cell centres along x (m)")
    y = property(lambda self: np.asarray(self._native.y), doc="cell centres along y (m)")
    cell_m = property(lambda self: self._native.cell_m, doc="cell size (m)")
    t_s = property(lambda self: self._native.t_s, doc="mission time of the update (s)")
    samples = property(lambda self: self._native.samples, doc="samples behind it")

    def to_field(self) -> Field:
        """The posterior mean as a Field (to advect through)."""
        return Field(self._native.to_field())

    def to_netcdf(self, path) -> None:
        """Writes the estimate as CF-1.8 netCDF (needs a build with netCDF: ``NETCDF``)."""
        self._native.to_netcdf(os.fspath(path))

    def to_xarray(self):
        """The posterior as an xarray Dataset: mean u, v and their standard deviation on (y, x)."""
        return _grid_dataset(
            self,
            {
                "u_mean_mps": (self.u_mean, {"units": "m s-1", "long_name": "posterior mean of u (along x)"}),
                "v_mean_mps": (self.v_mean, {"units": "m s-1", "long_name": "posterior mean of v (along y)"}),
                "sd_mps": (np.sqrt(self.variance), {"units": "m s-1", "long_name": "posterior standard deviation of each component"}),
            },
            {"t_s": self.t_s, "samples": self.samples, "cell_m": self.cell_m},
        )

    def __repr__(self):
        return f"Estimate({self.samples} samples at t = {self.t_s} s, {self.u_mean.shape[0]} × {self.u_mean.shape[1]} cells)"


@dataclass
class Trajectories:
    """Particle tracks: ``x``, ``y`` (m) and ``inside`` of shape (particles, steps + 1),
    NaN (False) after a track ended; ``t_s`` the time of each step (s); ``end`` how each
    track ended (``duration``, ``left-domain``, ``stranded``)."""

    t_s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    inside: np.ndarray
    end: list

    def to_xarray(self):
        """The tracks as an xarray Dataset on (trajectory, time)."""
        import xarray as xr

        return xr.Dataset(
            {
                "x": (("trajectory", "time"), self.x, {"units": "m"}),
                "y": (("trajectory", "time"), self.y, {"units": "m"}),
                "inside": (("trajectory", "time"), self.inside),
                "end": (("trajectory",), np.array(self.end)),
            },
            coords={"time": ("time", self.t_s, {"units": "s"})},
        )

    def to_dataframe(self) -> pd.DataFrame:
        """The CLI's trajectory table: ``id,t_seconds,x_m,y_m,inside``, one row per point."""
        kept = ~np.isnan(self.x)
        ids, steps = np.nonzero(kept)
        return pd.DataFrame(
            {"id": ids, "t_seconds": self.t_s[steps], "x_m": self.x[kept], "y_m": self.y[kept], "inside": self.inside[kept]}
        )


def _seconds(value, keyword: str) -> float:
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return float(value)
    if isinstance(value, str):
        units = {"s": 1, "sec": 1, "min": 60, "m": 60, "h": 3600, "hr": 3600, "d": 86400}
        text = value.strip()
        for unit in sorted(units, key=len, reverse=True):
            if text.endswith(unit):
                try:
                    return float(text[: -len(unit)]) * units[unit]
                except ValueError:
                    break
        raise ValueError(f"{keyword}={value!r}: expected seconds, or a duration such as '4h', '90min', '3600s'")
    raise TypeError(f"{keyword}={value!r}: expected seconds (a number) or a duration string such as '4h'")


def advect(
    field: Field,
    seeds,
    scheme: str = "rk4",
    dt: float = 5.0,
    duration: Union[float, str] = "4h",
    diffusivity: float = 0.0,
    slip_factor: float = 0.0,
    seed: int = 0,
    progress: Progress = None,
) -> Trajectories:
    """Advects particles through ``field`` from ``seeds`` (an (n, 2) array of x_m, y_m, or
    a DataFrame with columns x_m, y_m), as ``driftfleet advect`` does.

    ``field``: a Field, or a field spec or CSV path. ``scheme``: euler, midpoint,
    opendrift-rk4 (OpenDrift's variant) or rk4 (classic). ``dt`` (s, or '5s'),
    ``duration`` (s, or '4h'; whole steps of dt, the last may pass it), ``diffusivity``
    (m²/s, a random walk seeded by ``seed``), ``slip_factor`` (drifter velocity = (1 +
    slip) × water velocity). The domain is the hull of the cell centres (OpenDrift's): a
    track that leaves it ends there ("left-domain"), one that reaches land "stranded"."""
    field = _as_field(field, "field")
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral) or not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed={seed!r}: expected a whole number from 0 to 2^64 − 1")
    if isinstance(seeds, pd.DataFrame):
        missing = [c for c in ("x_m", "y_m") if c not in seeds.columns]
        if missing:
            raise ValueError(f"seeds: no column {missing[0]!r}; expected columns x_m, y_m")
        seeds = seeds[["x_m", "y_m"]].to_numpy()
    seeds = np.ascontiguousarray(np.atleast_2d(np.asarray(seeds, dtype=np.float64)))
    callback, close = _progress(progress, "advecting")
    try:
        t, x, y, inside, end = _native.advect(
            field._native,
            seeds,
            scheme,
            _seconds(dt, "dt"),
            _seconds(duration, "duration"),
            _number(diffusivity, "diffusivity", "a diffusivity in m²/s"),
            _number(slip_factor, "slip_factor", "a number"),
            int(seed),
            callback,
        )
    finally:
        close()
    return Trajectories(np.asarray(t), x, y, inside, list(end))


def assimilate(
    samples: pd.DataFrame,
    grid: Union[Field, str],
    kernel: str = "se",
    length_scale_cells: float = 4.0,
    kernel_variance: float = 0.025,
    noise_var: Optional[float] = None,
    prior_mean: str = "sample-mean",
    exact: bool = False,
    omega_l: Optional[float] = None,
    pad_l: Optional[float] = None,
    skip_bad: bool = False,
    progress: Progress = None,
) -> Estimate:
    """The GP posterior from ``samples`` (columns x_m, y_m, u_mps, v_mps, and optional
    noise_var ((m/s)²) and dt_s (s, a drifter sample's time between fixes); a mission's
    samples.csv is one) on the grid and water of ``grid`` (a Field or a field spec), as
    ``driftfleet assimilate`` does. ``noise_var`` is the noise of rows without their own
    (default: a drifter sample from fixes 5 s apart). Spectral unless ``exact``."""
    if not isinstance(samples, pd.DataFrame):
        samples = pd.DataFrame(samples)
    for c in ("x_m", "y_m", "u_mps", "v_mps"):
        if c not in samples.columns:
            raise ValueError(f"samples: no column {c!r}; expected x_m, y_m, u_mps, v_mps[, noise_var][, dt_s]")
    grid = _as_field(grid, "grid")

    def column(name):
        if name in samples.columns:
            return np.ascontiguousarray(samples[name].to_numpy(dtype=np.float64, na_value=np.nan))
        return np.full(len(samples), np.nan)

    default_omega, default_pad = _native.default_resolution()
    callback, close = _progress(progress, "assimilating")
    try:
        estimate, _skipped = _native.assimilate(
            grid._native,
            column("x_m"),
            column("y_m"),
            column("u_mps"),
            column("v_mps"),
            column("noise_var"),
            column("dt_s"),
            kernel,
            _number(length_scale_cells, "length_scale_cells", "a length scale in cells"),
            _number(kernel_variance, "kernel_variance", "a variance in (m/s)²"),
            _native.default_noise_var() if noise_var is None else _number(noise_var, "noise_var", "a variance in (m/s)²"),
            prior_mean,
            bool(exact),
            default_omega if omega_l is None else _number(omega_l, "omega_l", "a number"),
            default_pad if pad_l is None else _number(pad_l, "pad_l", "a number of length scales"),
            bool(skip_bad),
            callback,
        )
    finally:
        close()
    return Estimate(estimate)


def _duration_text(path: str, value):
    """A number of seconds where the scenario holds a duration, as the duration text."""
    if path in _DURATION_KEYS and isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"{value}s"
    return value


class Scenario:
    """A mission's every setting: ``Scenario()`` is the paper's default, ``Scenario(f_n=5,
    field="norkyst:3")`` sets keys by keyword (``driftfleet.KEYWORDS`` lists them; a
    table as a dict: ``fleet={"drifters": 3}``), ``Scenario.from_toml(path)`` reads a
    scenario file. Errors name the keyword (or the file's line and key)."""

    def __init__(self, **keys):
        tables = []
        leaves = []
        for word, value in keys.items():
            is_table = word in TABLES and not (word == "strategy" and isinstance(value, str))
            if not is_table and word not in KEYWORDS:
                raise TypeError(
                    f"Scenario(): no keyword {word!r}; expected one of {', '.join(sorted(KEYWORDS))}, or a table as a dict ({', '.join(TABLES)})"
                )
            if value is None:
                continue  # the default
            value = _plain(value)
            if is_table:
                if not isinstance(value, dict):
                    raise TypeError(f"{word}={value!r}: a table takes a dict of its keys, e.g. {word}={{...}}")
                for key, inner in value.items():
                    path = f"{word}.{key}"
                    tables.append((path, _duration_text(path, inner), f"{word}['{key}']"))
            else:
                path = KEYWORDS[word]
                leaves.append((path, _duration_text(path, value), word))
        # A keyword says more than its table's dict: it is applied last, whatever the order.
        pairs = tables + leaves
        self._native = _native.Scenario.from_keys([(p, v) for p, v, _ in pairs], [(p, w) for p, _, w in pairs])

    @classmethod
    def from_toml(cls, path) -> "Scenario":
        """A scenario file (``driftfleet scenario show`` prints every key)."""
        self = cls.__new__(cls)
        self._native = _native.Scenario.from_toml(os.fspath(path))
        return self

    def to_toml(self) -> str:
        """Every key, resolved, as TOML (what ``driftfleet scenario show`` prints)."""
        return self._native.to_toml()

    @property
    def field(self) -> str:
        return self._native.field

    @property
    def seed(self) -> int:
        return self._native.seed

    @property
    def strategy(self) -> str:
        return self._native.strategy

    def __repr__(self) -> str:
        return repr(self._native)


@dataclass
class MissionRun:
    """A finished mission: its tables as DataFrames, with the CLI's columns (metrics.csv,
    samples.csv, drifters.csv, links.csv, and planners.csv for a fleet of planners),
    summary.json as a dict, and (a mission run from Python) the final estimate."""

    metrics: pd.DataFrame
    samples: pd.DataFrame
    drifters: pd.DataFrame
    links: pd.DataFrame
    summary: dict
    planners: Optional[pd.DataFrame] = None
    estimate: Optional[Estimate] = None


def _frame(columns: dict, floats=()) -> pd.DataFrame:
    frame = pd.DataFrame(columns)
    for c in floats:
        # None where a stage did not run, or a drifter was never released: NaN, as read_csv gives.
        frame[c] = pd.to_numeric(frame[c]).astype(float)
    return frame


def _run(native) -> MissionRun:
    planners = native.planners()
    return MissionRun(
        metrics=_frame(native.metrics(), floats=("reward_s", "proposals_s", "decision_s")),
        samples=pd.DataFrame(native.samples()),
        drifters=_frame(native.drifters(), floats=("released_s",)),
        links=pd.DataFrame(native.links()),
        summary=json.loads(native.summary_json()),
        planners=None if planners is None else pd.DataFrame(planners),
        estimate=None if native.estimate is None else Estimate(native.estimate),
    )


def run_mission(scenario: Optional[Scenario] = None, driver: str = "memory", progress: Progress = None) -> MissionRun:
    """Runs ``scenario`` (default: ``Scenario()``) as ``driftfleet mission`` does, and writes
    no file (``out_dir`` is the CLI's). Only the in-memory driver runs inside Python
    (``driver="memory"``); the bus drivers are the CLI's ``run`` and ``launch``, whose
    folders ``read_run`` reads."""
    if driver != "memory":
        raise ValueError(
            f"driver={driver!r}: expected 'memory'; run the bus drivers with the CLI (`driftfleet run`, `driftfleet launch`) and read their folder with read_run"
        )
    scenario = Scenario() if scenario is None else scenario
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario: a {type(scenario).__name__}; expected a driftfleet.Scenario")
    callback, close = _progress(progress, "mission (s of ASV time)")
    try:
        return _run(_native.run_mission(scenario._native, callback))
    finally:
        close()


def read_run(folder) -> MissionRun:
    """A run folder the CLI wrote (``mission``, ``run``, ``launch``, a study's runs/ID)."""
    folder = os.fspath(folder)
    if os.path.isdir(os.path.join(folder, "runs")) and not os.path.isfile(os.path.join(folder, "summary.json")):
        raise ValueError(f"{folder}: a study folder (it holds runs/); read it with read_study, or one run with read_run('{folder}/runs/ID')")
    return _run(_native.read_run(folder))


@dataclass
class Study:
    """A study folder: its tables (``metrics``: one row per run per update; ``summary``:
    one row per run), the finished runs' ids, and ``run(id)`` for one run's folder."""

    folder: str
    runs: list
    metrics: pd.DataFrame
    summary: pd.DataFrame

    def run(self, run_id: str) -> MissionRun:
        if run_id not in self.runs:
            raise KeyError(f"{run_id!r}: not a finished run of {self.folder}")
        return read_run(os.path.join(self.folder, "runs", run_id))


def read_study(folder) -> Study:
    """A study folder ``driftfleet study …`` wrote (its tables are written as it runs;
    ``driftfleet report FOLDER`` writes them again from the runs)."""
    folder = os.fspath(folder)
    ids = _native.study_run_ids(folder)
    tables = {}
    for name in ("metrics", "summary"):
        path = os.path.join(folder, f"{name}.csv")
        if not os.path.isfile(path):
            raise FileNotFoundError(f"{path}: no such table; run `driftfleet report {folder}` to write the study's tables")
        tables[name] = pd.read_csv(path)
    return Study(folder=folder, runs=list(ids), metrics=tables["metrics"], summary=tables["summary"])
