"""The package against the command line it wraps: the same library calls must give the
same numbers, and bad input must raise the exception a Python user expects."""

import csv
import math

import numpy as np
import pandas as pd
import pytest

import driftfleet

SHORT = {"asv_time": "20min", "drifter_life": "30min"}

# metrics.csv's columns with their formats (the wall-time columns differ between runs).
METRICS_FORMATS = [
    ("t_s", "{:.1f}"),
    ("rmse_mps", "{:.6f}"),
    ("rmse_u_mps", "{:.6f}"),
    ("rmse_v_mps", "{:.6f}"),
    ("rmse_speed_mps", "{:.6f}"),
    ("samples", "{}"),
    ("gp_rows", "{}"),
    ("drifters_deployed", "{}"),
    ("drifters_active", "{}"),
    ("asv_distance_m", "{:.1f}"),
    ("decision", "{}"),
]


def read_csv_text(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def assert_metrics_equal_to_file(frame, path):
    rows = read_csv_text(path)
    assert len(rows) == len(frame), f"{path}: {len(rows)} rows, Python {len(frame)}"
    for k, row in enumerate(rows):
        for col, fmt in METRICS_FORMATS:
            got = fmt.format(frame[col].iloc[k])
            assert got == row[col], f"row {k}, {col}: Python {got}, CLI {row[col]}"


def test_the_default_mission_from_python_equals_the_cli(cli, tmp_path):
    result = driftfleet.run_mission(driftfleet.Scenario())
    cli("mission", "--out", tmp_path / "cli")
    assert_metrics_equal_to_file(result.metrics, tmp_path / "cli" / "metrics.csv")
    assert list(result.metrics.columns) == list(pd.read_csv(tmp_path / "cli" / "metrics.csv").columns)
    assert result.summary["strategy"] == "adaptive-drifters"
    assert result.summary["final_rmse_mps"] == result.metrics["rmse_mps"].iloc[-1]
    assert result.summary["drifters_deployed"] == result.metrics["drifters_deployed"].iloc[-1]
    # What was delivered, and to whom, row for row.
    samples = pd.read_csv(tmp_path / "cli" / "samples.csv")
    assert list(samples["source"]) == list(result.samples["source"])
    np.testing.assert_array_equal(samples["x_m"].to_numpy(), result.samples["x_m"].to_numpy())
    assert len(result.drifters) == 5 and len(result.links) == len(pd.read_csv(tmp_path / "cli" / "links.csv"))


def test_a_run_folder_reads_back_as_the_run(cli, tmp_path):
    cli("mission", "--asv-time", "20min", "--drifter-life", "30min", "--out", tmp_path / "run")
    back = driftfleet.read_run(tmp_path / "run")
    ran = driftfleet.run_mission(driftfleet.Scenario(**SHORT))
    assert_metrics_equal_to_file(ran.metrics, tmp_path / "run" / "metrics.csv")
    assert_metrics_equal_to_file(back.metrics, tmp_path / "run" / "metrics.csv")
    assert back.summary["samples"] == ran.summary["samples"]
    assert list(back.drifters["drifter"]) == list(ran.drifters["drifter"])
    assert list(back.links.columns) == list(ran.links.columns)
    assert back.estimate is None and ran.estimate is not None
    assert ran.estimate.samples == ran.summary["samples"]


def test_a_study_folder_reads_its_tables_and_runs(cli, tmp_path):
    base = tmp_path / "base.toml"
    base.write_text('[fleet]\nasv_time = "10min"\ndrifter_life = "20min"\n')
    cli("study", "paper", "--fields", "0", "--strategies", "lawnmower,adaptive", "--fn", "15", "--scenario", base, "--out", tmp_path / "study")
    study = driftfleet.read_study(tmp_path / "study")
    assert len(study.runs) == 2
    assert set(study.summary["strategy"]) == {"lawnmower", "adaptive"}
    assert list(study.summary["run"]) == study.runs
    one = study.run(study.runs[0])
    assert len(one.metrics) == len(study.metrics[study.metrics["run"] == study.runs[0]])
    with pytest.raises(KeyError, match="not a finished run"):
        study.run("no-such-run")
    with pytest.raises(OSError, match="runs"):
        driftfleet.read_study(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="a study folder .* read it with read_study"):
        driftfleet.read_run(tmp_path / "study")
    (tmp_path / "empty").mkdir()
    with pytest.raises(OSError, match="no summary.json; expected the folder a mission wrote"):
        driftfleet.read_run(tmp_path / "empty")


def test_advect_gives_the_cli_trajectories(cli, tmp_path):
    seeds = pd.DataFrame({"id": [0, 1, 2], "x_m": [300.0, 500.0, 100.0], "y_m": [250.0, 200.0, 50.0]})
    seeds.to_csv(tmp_path / "seeds.csv", index=False)
    cli("advect", "--field", "norkyst:0", "--seeds", tmp_path / "seeds.csv", "--duration", "30min", "--scheme", "opendrift-rk4", "--out", tmp_path / "traj.csv")
    tracks = driftfleet.advect(driftfleet.field("norkyst:0"), seeds, scheme="opendrift-rk4", duration="30min")
    rows = read_csv_text(tmp_path / "traj.csv")
    table = tracks.to_dataframe()
    assert len(rows) == len(table)
    for k, row in enumerate(rows):
        for col, fmt in (("t_seconds", "{:.3f}"), ("x_m", "{:.6f}"), ("y_m", "{:.6f}")):
            assert fmt.format(table[col].iloc[k]) == row[col], f"row {k} {col}"
    assert tracks.end == ["duration"] * 3
    # To the bit: the arrays are the library's trajectories as the CLI collects them.
    x, y = driftfleet._native.advect_collected(driftfleet.field("norkyst:0")._native, seeds[["x_m", "y_m"]].to_numpy(), "opendrift-rk4", 5.0, 1800.0)
    np.testing.assert_array_equal(tracks.x, x)
    np.testing.assert_array_equal(tracks.y, y)
    # A track that leaves the domain ends there: NaN after, as in the library's.
    out = driftfleet.advect(driftfleet.field("uniform:u=0.5"), [[700.0, 250.0]], duration=600)
    assert out.end == ["left-domain"] and np.isnan(out.x[0, -1])
    xo, _ = driftfleet._native.advect_collected(driftfleet.field("uniform:u=0.5")._native, np.array([[700.0, 250.0]]), "rk4", 5.0, 600.0)
    np.testing.assert_array_equal(out.x, xo)
    # The same call twice gives the same bits; a random walk is seeded.
    again = driftfleet.advect(driftfleet.field("norkyst:0"), seeds, scheme="opendrift-rk4", duration="30min")
    np.testing.assert_array_equal(tracks.x, again.x)
    walk = [driftfleet.advect(driftfleet.field("norkyst:0"), seeds, duration=600, diffusivity=0.01, seed=s).x for s in (1, 1, 2)]
    np.testing.assert_array_equal(walk[0], walk[1])
    assert not np.array_equal(walk[0], walk[2])


def test_long_calls_release_the_gil():
    import threading

    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(1)
            stop.wait(0.001)

    t = threading.Thread(target=count)
    f = driftfleet.field("norkyst:0")
    seeds = np.column_stack([np.linspace(50, 700, 5000), np.full(5000, 250.0)])
    t.start()
    before = len(ticks)
    driftfleet.advect(f, seeds, duration=3600)
    during = len(ticks) - before
    stop.set()
    t.join()
    # With the GIL held for the whole call the other thread could not have run at all.
    assert during > 10, during


def test_advect_reports_progress_and_refuses_bad_settings():
    f = driftfleet.field("norkyst:0")
    seen = []
    driftfleet.advect(f, np.full((50, 2), 300.0), duration="10min", progress=lambda done, total: seen.append((done, total)))
    assert seen and seen[-1] == (50, 50)
    with pytest.raises(ValueError, match="dt=-1"):
        driftfleet.advect(f, [[300, 250]], dt=-1)
    with pytest.raises(ValueError, match="scheme="):
        driftfleet.advect(f, [[300, 250]], scheme="rk5")
    with pytest.raises(ValueError, match=r"seeds: shape \(1, 3\)"):
        driftfleet.advect(f, [[300, 250, 1]])
    with pytest.raises(ValueError, match="duration="):
        driftfleet.advect(f, [[300, 250]], duration="forever")
    with pytest.raises(ValueError, match="duration=-60"):
        driftfleet.advect(f, [[300, 250]], duration=-60)
    with pytest.raises(ValueError, match="diffusivity=-0.1"):
        driftfleet.advect(f, [[300, 250]], diffusivity=-0.1)
    with pytest.raises(ValueError, match=r'scheme="RK4": expected one of euler, midpoint, opendrift-rk4, rk4'):
        driftfleet.advect(f, [[300, 250]], scheme="RK4")
    with pytest.raises(ValueError, match="seed=-1"):
        driftfleet.advect(f, [[300, 250]], seed=-1)
    # A spec names the field, a string of seconds the step, numpy numbers are numbers.
    by_spec = driftfleet.advect("norkyst:0", [[300, 250]], dt="5s", duration=np.int64(60))
    np.testing.assert_array_equal(by_spec.x, driftfleet.advect(f, [[300, 250]], duration=60).x)


def test_a_numpy_field_round_trips_and_bad_arrays_are_named():
    f = driftfleet.field("norkyst:4")
    back = driftfleet.Field.from_arrays(f.u, f.v, f.mask, f.cell_m, origin=f.origin)
    np.testing.assert_array_equal(back.u, f.u)
    np.testing.assert_array_equal(back.v, f.v)
    np.testing.assert_array_equal(back.mask, f.mask)
    assert back.shape == f.shape == (100, 155)
    seeds = [[300.0, 250.0]]
    np.testing.assert_array_equal(driftfleet.advect(back, seeds, duration=900).x, driftfleet.advect(f, seeds, duration=900).x)

    u = np.zeros((4, 5))
    mask = np.ones((4, 5), dtype=bool)
    with pytest.raises(ValueError, match=r"v: shape \(5, 4\)"):
        driftfleet.Field.from_arrays(u, np.zeros((5, 4)), mask, 5.0)
    bad = u.copy()
    bad[2, 3] = np.nan
    with pytest.raises(ValueError, match="u: NaN at row 2, column 3, a water cell"):
        driftfleet.Field.from_arrays(bad, u, mask, 5.0)
    # NaN on land is what a masked array holds: accepted.
    land = mask.copy()
    land[2, 3] = False
    assert math.isnan(driftfleet.Field.from_arrays(bad, u, land, 5.0).u[2, 3])
    with pytest.raises(ValueError, match="cell_m=-5"):
        driftfleet.Field.from_arrays(u, u, mask, -5.0)
    # numpy's own scalars are numbers; a masked array's masked cells are missing values.
    assert driftfleet.Field.from_arrays(u, u, mask, np.float32(5)).cell_m == 5.0
    masked = np.ma.masked_array(np.full((4, 5), 0.1), mask=~land)
    with pytest.raises(ValueError, match="u: NaN at row 2, column 3, a water cell"):
        driftfleet.Field.from_arrays(masked, u, mask, 5.0)
    assert driftfleet.Field.from_arrays(masked, u, land, 5.0).speed_range() == (0.1, 0.1)
    # Each access is a copy: writing into it would be lost, so it is refused.
    with pytest.raises(ValueError, match="read-only"):
        back.u[0, 0] = 99.0
    with pytest.raises(ValueError, match="mask: dtype"):
        driftfleet.Field.from_arrays(u, u, np.ones((4, 5)), 5.0)
    with pytest.raises(ValueError, match="u: 1-dimensional"):
        driftfleet.Field.from_arrays(np.zeros(5), u, mask, 5.0)


def test_assimilate_gives_the_cli_posterior_to_the_bit(cli, tmp_path):
    run = driftfleet.run_mission(driftfleet.Scenario(**SHORT))
    samples = run.samples
    samples.to_csv(tmp_path / "samples.csv", index=False, float_format="%.17g")
    cli("assimilate", "--samples", tmp_path / "samples.csv", "--grid", "norkyst:0", "--out", tmp_path / "post.csv")
    est = driftfleet.assimilate(samples, "norkyst:0")
    post = pd.read_csv(tmp_path / "post.csv", float_precision="round_trip")
    i, j = post["i"].to_numpy(), post["j"].to_numpy()
    np.testing.assert_array_equal(est.u_mean[j, i], post["u_mean"].to_numpy())
    np.testing.assert_array_equal(est.v_mean[j, i], post["v_mean"].to_numpy())
    np.testing.assert_array_equal(est.variance[j, i], post["variance"].to_numpy())
    assert est.samples == len(samples)
    ds = est.to_xarray() if _has("xarray") else None
    if ds is not None:
        assert ds["u_mean_mps"].shape == (100, 155)


def test_assimilate_names_the_bad_sample_and_setting():
    grid = driftfleet.field("norkyst:0")
    bad = pd.DataFrame({"x_m": [10.0, 1e6], "y_m": [10.0, 10.0], "u_mps": [0.1, 0.1], "v_mps": [0.0, 0.0]})
    with pytest.raises(ValueError, match=r"^samples: sample row 1"):
        driftfleet.assimilate(bad, grid)
    est = driftfleet.assimilate(bad, grid, skip_bad=True)
    assert est.samples == 1
    with pytest.raises(ValueError, match="kernel="):
        driftfleet.assimilate(bad, grid, kernel="rbf")
    with pytest.raises(ValueError, match="length_scale_cells=-1: expected"):
        driftfleet.assimilate(bad, grid, length_scale_cells=-1, skip_bad=True)
    with pytest.raises(ValueError, match="no column 'u_mps'"):
        driftfleet.assimilate(pd.DataFrame({"x_m": [1.0], "y_m": [1.0]}), grid)


def test_scenario_keywords_and_files_and_their_errors(tmp_path):
    s = driftfleet.Scenario(f_n=5, field="norkyst:3", strategy="lawnmower", fleet={"drifters": 2})
    text = s.to_toml()
    assert "f_n = 5" in text and 'field = "norkyst:3"' in text and "drifters = 2" in text
    # A value only the field's grid can judge is refused when the mission is built.
    with pytest.raises(ValueError, match=r"^f_n=0: expected"):
        driftfleet.run_mission(driftfleet.Scenario(f_n=0))
    with pytest.raises(ValueError, match=r"^strategy='zigzag': expected one of lawnmower"):
        driftfleet.Scenario(strategy="zigzag")
    with pytest.raises(TypeError, match="no keyword 'fn'"):
        driftfleet.Scenario(fn=5)
    with pytest.raises(ValueError, match="asv_time="):
        driftfleet.Scenario(asv_time="soon")
    # A wrong type is told by its keyword and the value as given.
    with pytest.raises(ValueError, match=r"^f_n='five': invalid type"):
        driftfleet.Scenario(f_n="five", seed=2)
    with pytest.raises(ValueError, match=r"^fleet\['drifters'\]='three': invalid type"):
        driftfleet.Scenario(fleet={"drifters": "three"})
    with pytest.raises(ValueError, match=r"^drifters=100000000000000000000: too large"):
        driftfleet.Scenario(drifters=10**20)
    with pytest.raises(TypeError, match="fleet=\\[1, 2\\]: a table takes a dict"):
        driftfleet.Scenario(fleet=[1, 2])
    # None is the default, for a table too; seconds are a duration; numpy numbers are numbers.
    assert driftfleet.Scenario(fleet=None, f_n=None).to_toml() == driftfleet.Scenario().to_toml()
    assert 'asv_time = "600s"' in driftfleet.Scenario(asv_time=600).to_toml()
    assert "f_n = 5" in driftfleet.Scenario(f_n=np.int64(5)).to_toml()
    # A keyword wins over its table's dict, whatever the order.
    for s in (driftfleet.Scenario(fleet={"drifters": 3}, drifters=4), driftfleet.Scenario(drifters=4, fleet={"drifters": 3})):
        assert "drifters = 4" in s.to_toml()
    with pytest.raises(ValueError, match=r"^length_scale_cells=-1: expected"):
        driftfleet.run_mission(driftfleet.Scenario(length_scale_cells=-1, **SHORT))
    with pytest.raises(ValueError, match=r"^diffusivity_m2ps=-1.0 \(and estimate.assumed_diffusivity_m2ps, which follows it\)"):
        driftfleet.run_mission(driftfleet.Scenario(diffusivity_m2ps=-1.0, **SHORT))
    path = tmp_path / "s.toml"
    path.write_text('seed = 3\n[strategy]\nf_n = "five"\n')
    with pytest.raises(ValueError, match=r"s\.toml:3: `f_n`"):
        driftfleet.Scenario.from_toml(path)
    # A value only the field can judge, set in a file: told by the file's line.
    path.write_text('seed = 3\n[strategy]\nf_n = 0\n')
    with pytest.raises(ValueError, match=r"s\.toml:3: scenario key `strategy.f_n` \(f_n = 0\): expected"):
        driftfleet.run_mission(driftfleet.Scenario.from_toml(path))
    with pytest.raises(OSError, match="reading scenario"):
        driftfleet.Scenario.from_toml(tmp_path / "none.toml")
    with pytest.raises(ValueError, match="driver="):
        driftfleet.run_mission(driftfleet.Scenario(), driver="zenoh")
    with pytest.raises(OSError):
        driftfleet.field(tmp_path / "missing.csv")


def test_missions_are_deterministic_and_report_progress():
    seen = []
    a = driftfleet.run_mission(driftfleet.Scenario(**SHORT, seed=4), progress=lambda t, total: seen.append((t, total)))
    b = driftfleet.run_mission(driftfleet.Scenario(**SHORT, seed=4))
    deterministic = [c for c, _ in METRICS_FORMATS]
    pd.testing.assert_frame_equal(a.metrics[deterministic], b.metrics[deterministic])
    assert seen and seen[-1] == (1200.0, 1200.0), "a bar ends full"
    # Optional times are floats (NaN where a stage did not run), as read_csv gives them.
    assert a.metrics["reward_s"].dtype == float and a.drifters["released_s"].dtype == float


def test_netcdf_output_says_which_build_has_it(tmp_path):
    est = driftfleet.assimilate(pd.DataFrame({"x_m": [100.0], "y_m": [100.0], "u_mps": [0.1], "v_mps": [0.0]}), "norkyst:0")
    if driftfleet.NETCDF:
        est.to_netcdf(tmp_path / "est.nc")
        assert (tmp_path / "est.nc").stat().st_size > 0
    else:
        with pytest.raises(RuntimeError, match="built without netCDF"):
            est.to_netcdf(tmp_path / "est.nc")


def _has(module):
    try:
        __import__(module)
        return True
    except ImportError:
        return False
