#!/usr/bin/env python3
"""Writes the sample logs of the tutorial "Your own logs" from simulator recordings.

The survey boat of the first tutorial was simulated with what its spec leaves out
(quadratic drag, a 0.2 s thruster lag, and a port propeller that delivers 70 % of
its command) in calm water, through two identification campaigns:

    asv excite --kind campaign --scenario calm.toml --spec myboat.toml --duration 180 \
        --seed 1 --bound 6 --out rec1.csv      # and --seed 2 --out rec2.csv

(`calm.toml`, in this folder, is the first tutorial's truth.toml with that
efficiency and no waves, wind or current.) This script turns each recording into what a logger on the boat would
write: ISO-8601 stamps with +-20 ms of jitter, latitude and longitude, a compass
heading in degrees, speed through water in knots, the gyro's yaw rate in deg/s, the
stern motors' rpm (thrust = k n |n|) and the bow thruster's command in percent.
Sway speed is not logged (the import derives it).

    python3 make_logs.py rec1.csv survey-1.csv && python3 make_logs.py rec2.csv survey-2.csv
"""

import csv
import datetime
import math
import random
import sys

LAT0, LON0 = 63.4389, 10.3987          # the harbour the runs start from
R_EARTH = 6_378_137.0                  # m, WGS-84 equatorial radius
K_FORWARD, K_REVERSE = 2.0e-4, 1.2e-4  # N / rpm^2 of the stern propellers
BOW_RANGE = 6.0                        # N at 100 %


def rpm(thrust):
    k = K_FORWARD if thrust >= 0 else K_REVERSE
    return math.copysign(math.sqrt(abs(thrust) / k), thrust)


def main(src, dst):
    rng = random.Random(src)
    start = datetime.datetime(2026, 6, 1, 9, 30, 0, tzinfo=datetime.timezone.utc)
    with open(src) as f, open(dst, "w", newline="") as g:
        out = csv.writer(g)
        out.writerow(["stamp", "lat", "lon", "hdg", "stw", "gyro_z", "rpm_port", "rpm_stbd", "bow_pct"])
        for row in csv.DictReader(f):
            t = float(row["t"]) + (rng.uniform(-0.02, 0.02) if float(row["t"]) > 0 else 0.0)
            north, east = float(row["x"]), float(row["y"])
            # Small offsets on a sphere of the local radii: within millimetres of
            # the exact inverse over these few tens of metres.
            e2 = 6.69437999014e-3
            s = math.sin(math.radians(LAT0))
            rn = R_EARTH * (1 - e2) / (1 - e2 * s * s) ** 1.5
            re = R_EARTH / math.sqrt(1 - e2 * s * s)
            lat = LAT0 + math.degrees(north / rn)
            lon = LON0 + math.degrees(east / (re * math.cos(math.radians(LAT0))))
            hdg = math.degrees(float(row["psi"])) % 360.0
            stamp = (start + datetime.timedelta(seconds=t)).isoformat(timespec="milliseconds")
            out.writerow([
                stamp.replace("+00:00", "Z"),
                f"{lat:.9f}", f"{lon:.9f}", f"{hdg:.4f}",
                f"{float(row['u']) / 0.514444:.5f}",
                f"{math.degrees(float(row['r'])):.5f}",
                f"{rpm(float(row['f1'])):.2f}", f"{rpm(float(row['f2'])):.2f}",
                f"{100.0 * float(row['f3']) / BOW_RANGE:.3f}",
            ])


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
