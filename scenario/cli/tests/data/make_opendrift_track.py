"""Writes opendrift-track.nc, a CF trajectory file laid out as OpenDrift's
export/io_netcdf.py writes it (netCDF4; trajectory and unlimited time dimensions; float32
lon/lat masked before seeding and after deactivation; time in seconds since a date), and
opendrift-track.csv, element 1 of it as a driftfleet track CSV with the same float32
values. The CLI test feeds both to `driftfleet mission --track` and expects the same
samples. Run once with netCDF4 and numpy installed: python3 make_opendrift_track.py
"""
import math

import netCDF4
import numpy as np

ORIGIN = (60.4, 5.3)  # the test scenario's [frame] origin, rotation 0
STEPS, STEP_S = 40, 30.0
START = "2015-11-16 00:00:00"
START_UNIX_S = 1447632000.0

def position(element, k):
    """A slow meander 200-600 m from the origin, in degrees."""
    x = 220.0 + 80.0 * element + 6.0 * k + 10.0 * math.sin(k / 6.0)
    y = 160.0 + 3.0 * k + 40.0 * element
    lat = ORIGIN[0] + y / 111_412.0
    lon = ORIGIN[1] + x / (111_412.0 * math.cos(math.radians(ORIGIN[0])))
    return lon, lat

with netCDF4.Dataset("opendrift-track.nc", "w") as f:
    f.createDimension("trajectory", 2)
    f.createDimension("time", None)
    traj = f.createVariable("trajectory", "i4", ("trajectory",))
    traj[:] = [1, 2]
    traj.cf_role = "trajectory_id"
    time = f.createVariable("time", "f8", ("time",))
    time.units = "seconds since " + START
    time.standard_name = "time"
    f.Conventions = "CF-1.6"
    f.featureType = "trajectory"
    f.source = "driftfleet test data in OpenDrift's output layout"
    lon = f.createVariable("lon", "f4", ("trajectory", "time"))
    lat = f.createVariable("lat", "f4", ("trajectory", "time"))
    lon.units, lat.units = "degrees_east", "degrees_north"
    lon.standard_name, lat.standard_name = "longitude", "latitude"
    time[:] = np.arange(STEPS) * STEP_S
    for e in range(2):
        pos = [position(e, k) for k in range(STEPS)]
        lo = np.ma.masked_array([p[0] for p in pos], dtype="f4")
        la = np.ma.masked_array([p[1] for p in pos], dtype="f4")
        if e == 1:  # seeded at the third output, deactivated after the 36th
            for k in [0, 1, 37, 38, 39]:
                lo[k] = np.ma.masked
                la[k] = np.ma.masked
        lon[e, :] = lo
        lat[e, :] = la

with netCDF4.Dataset("opendrift-track.nc") as f, open("opendrift-track.csv", "w") as out:
    out.write("t,lat,lon\n")
    lon, lat, t = f["lon"][1, :], f["lat"][1, :], f["time"][:]
    for k in range(STEPS):
        if lon.mask[k]:
            continue
        out.write(f"{START_UNIX_S + float(t[k])!r},{float(lat[k])!r},{float(lon[k])!r}\n")
