"""Ingest speed and memory on a long log: 1 hour, 8 channels, 1 kHz (3.6 M rows).

Writes a synthetic logger CSV export of four ADXL325 sensors on a screen
vibrating at 19.3 Hz (with a rest window at the start), then runs
``vscreen ingest`` on it in a child process and reports the wall time and the
child's peak resident memory. Goal: under 1 min and under 1 GB.

Usage: python benchmarks/ingest.py [--hours H] [--keep DIR]
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

MANIFEST = """[campaign]
name = "long-log"

[logger]
sample_rate_hz = 1000

{sensors}
[[screen_run]]
name = "long"
file = "long.csv"
format = "logger_csv"
rest_s = [0.0, 5.0]
motor_on_s = 5.0
motor_off_s = {t_off}
"""
SENSOR = """[[accelerometer]]
id = "S{k}"
model = "ADXL325"
position_m = [{l}, {h}]
mount_angle_deg = 18
channel_x = "CHANNEL{cx}"
channel_y = "CHANNEL{cy}"
"""
POS = ((-0.501, 0.304), (-0.191, 0.185), (0.339, 0.015), (0.559, -0.035))


def write_log(folder: Path, hours: float) -> Path:
    fs, n = 1000.0, int(hours * 3600 * 1000)
    rng = np.random.default_rng(1)
    mu, s = np.radians(18.0), 0.174
    path = folder / "long.csv"
    with open(path, "w") as fh:
        fh.write(
            f"Header Size:  7\nVersion:  2\nSampling Interval:  0.001\nSampling Rate:  1000\n"
            f"Sample Count:  {n}\nDevice Serial Number:  0\nSample Number, Date/Time, "
            + ", ".join(f"CHANNEL{k}" for k in range(8))
            + ", Events\n"
        )
        chunk = 200_000
        for a in range(0, n, chunk):
            idx = np.arange(a, min(a + chunk, n))
            t = idx / fs
            on = t >= 5.0
            w = 2 * np.pi * 19.3 * t
            ax = on * 25.0 * np.cos(w)
            az = on * 25.0 * np.sin(w)
            cols = []
            for _ in POS:
                fx, fz = ax, az + 9.81
                gx = (fx * np.cos(mu) + fz * np.sin(mu)) / 9.80665
                gy = (-fx * np.sin(mu) + fz * np.cos(mu)) / 9.80665
                cols += [
                    1.5 + s * gx + rng.normal(0, 2e-3, idx.size),
                    1.5 + s * gy + rng.normal(0, 2e-3, idx.size),
                ]
            data = np.column_stack([idx + 1] + cols)
            lines = [
                f"{int(r[0]):>10},   01/12/2026 10:00:00.000 AM, "
                + ", ".join(f"{v:.4f}" for v in r[1:])
                for r in data
            ]
            if a == 0:
                lines[0] += ", DAQ Start"
            fh.write("\n".join(lines) + "\n")
    sensors = "\n".join(
        SENSOR.format(k=k + 1, l=l, h=h, cx=2 * k, cy=2 * k + 1) for k, (l, h) in enumerate(POS)
    )
    (folder / "campaign.toml").write_text(MANIFEST.format(sensors=sensors, t_off=n / fs))
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--keep", type=Path, help="write the log here and keep it")
    args = ap.parse_args()
    folder = args.keep or Path(tempfile.mkdtemp(prefix="vscreen-bench-"))
    folder.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    log = write_log(folder, args.hours)
    print(f"wrote {log} ({log.stat().st_size / 1e6:.0f} MB) in {time.perf_counter() - t0:.0f} s")
    t0 = time.perf_counter()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "vscreen.cli.main",
            "ingest",
            str(folder),
            "--store",
            str(folder / "store.h5"),
            "--json",
        ],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # KiB -> MiB on Linux
    print(f"ingest of {args.hours:g} h x 8 channels at 1 kHz: {wall:.1f} s, peak RSS {rss:.0f} MiB")


if __name__ == "__main__":
    main()
