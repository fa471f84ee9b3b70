"""An estimate written as CF netCDF, read by OpenDrift's generic reader: a particle that
OpenDrift drifts through it follows the project's own trajectory on the same field.
Runs in an environment of its own (OpenDrift installed), with a driftfleet command line
built with netCDF (DRIFTFLEET_BIN)."""

import datetime as dt
import os
import subprocess

import numpy as np
import pandas as pd
import pyproj
import xarray as xr

import driftfleet


def test_opendrift_drifts_through_the_estimate_as_driftfleet_does(tmp_path):
    exe = os.environ["DRIFTFLEET_BIN"]
    run = driftfleet.run_mission(driftfleet.Scenario(asv_time="20min", drifter_life="30min"))
    run.samples.to_csv(tmp_path / "samples.csv", index=False, float_format="%.17g")
    subprocess.run(
        [exe, "assimilate", "--samples", tmp_path / "samples.csv", "--grid", "norkyst:0", "--out", tmp_path / "est.nc"],
        check=True,
        capture_output=True,
    )
    # xarray opens it as it is, with CF time decoded.
    ds = xr.open_dataset(tmp_path / "est.nc")
    assert ds.attrs["Conventions"] == "CF-1.8"
    assert ds["x_sea_water_velocity"].attrs["standard_name"] == "x_sea_water_velocity"
    assert ds["x_sea_water_velocity"].dims == ("time", "y", "x")

    from opendrift.models.oceandrift import OceanDrift
    from opendrift.readers import reader_netCDF_CF_generic

    reader = reader_netCDF_CF_generic.Reader(str(tmp_path / "est.nc"))
    # One time: the estimate holds for the whole drift.
    reader.always_valid = True
    o = OceanDrift(loglevel=50)
    o.add_reader(reader)
    o.set_config("drift:advection_scheme", "runge-kutta4")
    o.set_config("general:use_auto_landmask", False)
    o.set_config("environment:fallback:land_binary_mask", 0)
    proj = pyproj.Proj(reader.proj4)
    seeds = np.array([[300.0, 250.0], [500.0, 200.0], [200.0, 300.0]])
    lon, lat = proj(seeds[:, 0], seeds[:, 1], inverse=True)
    o.seed_elements(lon=lon, lat=lat, time=dt.datetime(1970, 1, 1))
    o.run(duration=dt.timedelta(minutes=30), time_step=5, time_step_output=5)
    x_od, y_od = proj(o.result.lon.values, o.result.lat.values)
    # OpenDrift keeps positions in float32 lon/lat: start ours where it stored them.
    starts = np.column_stack([x_od[:, 0], y_od[:, 0]])

    # The project's own trajectory, on the field the file holds.
    u = ds["x_sea_water_velocity"].values[0]
    v = ds["y_sea_water_velocity"].values[0]
    field = driftfleet.Field.from_arrays(u, v, ~np.isnan(u), 5.0)
    ours = driftfleet.advect(field, starts, scheme="opendrift-rk4", dt=5, duration="30min")
    n = ours.x.shape[1]
    gap = np.hypot(ours.x - x_od[:, :n], ours.y - y_od[:, :n])
    print(f"largest gap to OpenDrift over 30 min: {np.nanmax(gap):.2e} m")
    assert np.nanmax(gap) < 1e-3
