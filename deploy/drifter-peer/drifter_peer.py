#!/usr/bin/env python3
"""A real drifter as a driftfleet peer: reads positions from a GPS (NMEA 0183 from a
serial port or a file) or a recorded track, and publishes them as fixes on
driftfleet/v1/{run}/drifter/{id}/fix (JSON, docs/real-drifters.md), holding the device's
liveliness token on driftfleet/v1/{run}/drifter/{id}/peer while it runs.

  # on the drifter's computer, a GPS on a serial port, the shore router over WiFi:
  python3 drifter_peer.py --connect tcp/192.168.1.10:7447 --run survey --id 7 --serial /dev/ttyUSB0
  # rehearse: replay a recorded track (CSV t,lat,lon[,accuracy_m]) or an NMEA log into a
  # realtime run, at the run's speed, stamped by the run's epoch:
  python3 drifter_peer.py --connect tcp/127.0.0.1:7447 --run rehearsal --id 7 --replay track.csv
  python3 drifter_peer.py --connect tcp/127.0.0.1:7447 --run rehearsal --id 7 --nmea gps.log

Needs eclipse-zenoh (the version of the zenoh crate driftfleet is built with: 1.10.2) and,
for --serial, pyserial.
"""

import argparse
import csv
import datetime as dt
import json
import math
import os
import sys
import time

import zenoh


def nmea_checksum_ok(line):
    """An NMEA sentence `$...*HH` whose checksum matches (sentences without one pass)."""
    if "*" not in line:
        return True
    body, _, given = line[1:].partition("*")
    x = 0
    for c in body:
        x ^= ord(c)
    try:
        return int(given[:2], 16) == x
    except ValueError:
        return False


def nmea_degrees(value, hemisphere):
    """ddmm.mmmm / dddmm.mmmm and N/S/E/W → signed degrees."""
    if not value:
        return None
    head, minutes = divmod(float(value), 100.0)
    deg = head + minutes / 60.0
    return -deg if hemisphere in ("S", "W") else deg


class NmeaReader:
    """Turns NMEA sentences into fixes: RMC gives the date, time and position; GGA the
    time, position and HDOP, turned into a horizontal accuracy of HDOP × UERE (m)."""

    def __init__(self, uere_m):
        self.uere_m = uere_m
        self.date = None
        self.hdop = None

    def feed(self, line):
        line = line.strip()
        if not line.startswith("$") or not nmea_checksum_ok(line):
            return None
        f = line.split("*")[0].split(",")
        kind = f[0][3:]
        if kind == "RMC" and len(f) >= 10:
            if f[2] != "A" or not f[9]:
                return None  # no fix
            self.date = dt.date(2000 + int(f[9][4:6]), int(f[9][2:4]), int(f[9][0:2]))
            return self.fix(f[1], nmea_degrees(f[3], f[4]), nmea_degrees(f[5], f[6]))
        if kind == "GGA" and len(f) >= 9:
            if f[6] in ("", "0"):
                return None  # no fix
            self.hdop = float(f[8]) if f[8] else None
            return self.fix(f[1], nmea_degrees(f[2], f[3]), nmea_degrees(f[4], f[5]))
        return None

    def fix(self, hhmmss, lat, lon):
        if self.date is None or lat is None or lon is None or len(hhmmss) < 6:
            return None
        t = dt.datetime.combine(
            self.date,
            dt.time(int(hhmmss[0:2]), int(hhmmss[2:4]), int(hhmmss[4:6])),
            tzinfo=dt.timezone.utc,
        ) + dt.timedelta(seconds=float(hhmmss[6:] or 0.0) if "." in hhmmss else 0.0)
        out = {"time": t.timestamp(), "lat": lat, "lon": lon}
        if self.hdop is not None:
            out["accuracy_m"] = self.hdop * self.uere_m
        return out


def read_track(path):
    """A track CSV (t,lat,lon[,accuracy_m]): t in seconds or RFC 3339."""
    fixes = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            t = row["t"].strip()
            try:
                t = float(t)
            except ValueError:
                t = dt.datetime.fromisoformat(t.replace("Z", "+00:00")).timestamp()
            fix = {"time": t, "lat": float(row["lat"]), "lon": float(row["lon"])}
            if row.get("accuracy_m"):
                fix["accuracy_m"] = float(row["accuracy_m"])
            fixes.append(fix)
    return fixes


def read_nmea_file(path, uere_m):
    reader = NmeaReader(uere_m)
    fixes = []
    with open(path, errors="replace") as f:
        for line in f:
            fix = reader.feed(line)
            # RMC and GGA of one epoch report the same instant: keep the first.
            if fix and (not fixes or fix["time"] > fixes[-1]["time"]):
                fixes.append(fix)
    return fixes


def open_session(endpoint, certs=None, identity=None):
    """A client of the router at `endpoint`; with `certs` (a fleet's folder, as
    deploy/certs/make-certs.sh writes it), over mutual TLS as `identity`."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    if certs:
        for name in ("ca.pem", f"{identity}.pem", f"{identity}.key"):
            if not os.path.isfile(os.path.join(certs, name)):
                sys.exit(f"--certs {certs}: no {name} (deploy/certs/make-certs.sh {certs} {identity} makes it)")
        if endpoint.startswith("tcp/"):
            endpoint = "tls/" + endpoint[len("tcp/"):]
        tls = {
            "root_ca_certificate": os.path.join(certs, "ca.pem"),
            "connect_certificate": os.path.join(certs, f"{identity}.pem"),
            "connect_private_key": os.path.join(certs, f"{identity}.key"),
            "enable_mtls": True,
        }
        for k, v in tls.items():
            conf.insert_json5(f"transport/link/tls/{k}", json.dumps(v))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    # Wait for the router (the run may not be listening yet; on the water, the WiFi may not
    # be up yet) instead of failing at once.
    conf.insert_json5("connect/timeout_ms", "-1")
    return zenoh.open(conf)


def fetch_epoch(session, run, timeout_s):
    """The realtime run's epoch: mission time t = (UTC − epoch_unix_s) × speed."""
    key = f"driftfleet/v1/{run}/clock/epoch"
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        for reply in session.get(key, timeout=2.0):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
        time.sleep(0.2)
    sys.exit(f"drifter_peer: no realtime run answered on {key} within {timeout_s} s")


def replay(session, fix_key, fixes, run, timeout_s):
    """Publishes `fixes` at the run's pace, the first on a whole mission second just ahead,
    each stamped so that it lands at that second + its offset in the track (as
    `driftfleet agent replay-drifter` does)."""
    epoch = fetch_epoch(session, run, timeout_s)
    e0, speed = epoch["epoch_unix_s"], epoch["speed"]
    m0 = math.ceil((time.time() - e0) * speed) + max(speed, 1.0)
    first = fixes[0]["time"]
    print(f"drifter_peer: replaying {len(fixes)} fixes at {speed}x, first at t = {m0} s", flush=True)
    for fix in fixes:
        stamp = e0 + (m0 + (fix["time"] - first)) / speed
        wait = stamp - time.time()
        if wait > 0:
            time.sleep(wait)
        session.put(fix_key, json.dumps(dict(fix, time=stamp)), encoding=zenoh.Encoding.APPLICATION_JSON)
    print(f"drifter_peer: {len(fixes)} fixes sent", flush=True)


def live(session, fix_key, port, baud, uere_m):
    """A GPS on a serial port: every fix as it comes, stamped with the GPS's own UTC."""
    import serial  # pyserial

    reader = NmeaReader(uere_m)
    last = None
    with serial.Serial(port, baud, timeout=5) as gps:
        while True:
            line = gps.readline().decode("ascii", errors="replace")
            fix = reader.feed(line)
            if fix and fix["time"] != last:
                last = fix["time"]
                session.put(fix_key, json.dumps(fix), encoding=zenoh.Encoding.APPLICATION_JSON)


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the router (default %(default)s)")
    p.add_argument("--run", default="default", help="the run's name (default %(default)s)")
    p.add_argument("--id", type=int, required=True, help="this drifter's id in the run")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--serial", help="GPS serial port, e.g. /dev/ttyUSB0")
    src.add_argument("--nmea", help="replay an NMEA log file")
    src.add_argument("--replay", help="replay a track CSV t,lat,lon[,accuracy_m]")
    p.add_argument("--baud", type=int, default=9600)
    p.add_argument("--uere-m", type=float, default=5.0, help="GPS range error per unit HDOP (m, default %(default)s)")
    p.add_argument("--epoch-timeout-s", type=float, default=60.0)
    p.add_argument(
        "--certs",
        help="mutual TLS: the fleet's certificate folder (ca.pem, NAME.pem, NAME.key; docs/security.md)",
    )
    p.add_argument("--identity", help="the certificate's name (default drifter-ID)")
    a = p.parse_args()

    zenoh.try_init_log_from_env()  # RUST_LOG=zenoh=debug shows the session's links and routes
    session = open_session(a.connect, a.certs, a.identity or f"drifter-{a.id}")
    prefix = f"driftfleet/v1/{a.run}/drifter/{a.id}"
    token = session.liveliness().declare_token(f"{prefix}/peer")
    try:
        if a.serial:
            live(session, f"{prefix}/fix", a.serial, a.baud, a.uere_m)
        else:
            fixes = read_track(a.replay) if a.replay else read_nmea_file(a.nmea, a.uere_m)
            if not fixes:
                sys.exit(f"drifter_peer: no fixes in {a.replay or a.nmea}")
            replay(session, f"{prefix}/fix", fixes, a.run, a.epoch_timeout_s)
            time.sleep(0.3)  # let the last put leave
    finally:
        token.undeclare()
        session.close()


if __name__ == "__main__":
    main()
