"""Simulator speed and accuracy, side by side in one run.

For each case it runs
  * vscreen's compiled simulator (warm: median of repeated calls in-process),
  * the baseline: scipy ``solve_ivp(RK45)`` on the same model with a plain-Python
    right-hand side (the same kernels with ``NUMBA_DISABLE_JIT=1``, in a
    subprocess, timed once), at rtol 1e-6, 1e-7, ... until it too meets the
    accuracy goal, so that the speed-up compares equally accurate results,
  * the reference: ``solve_ivp(DOP853, rtol=1e-10)`` on the compiled
    right-hand side,
and reports times, their ratio, and the relative RMS displacement error of
both against the reference:  sqrt(mean(|r - r_ref|^2)) / sqrt(mean(|r_ref - r_0|^2)),
r = (x_s, z_s), over the whole run.

Usage: python benchmarks/simulate.py [--quick] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CASES = {
    # name: (control, dalpha, t_nominal [s])
    "paper 28-s, no dampers": ("none", 0.0, 20.0),
    "semi-active -3/4 pi, 2-s nominal": ("semi", -0.75 * math.pi, 2.0),
}
BASELINE_RTOLS = (1e-6, 1e-7, 1e-8, 1e-9)
ACCURACY_GOAL = 1e-4


def _scenario(control, dalpha, t_nominal):
    from vscreen.model.simulator import Scenario

    return Scenario(control=control, dalpha=dalpha, t_nominal=t_nominal)


def worker(case: str, t_end: float, rtol: float, out: str) -> None:
    """Baseline run, executed with NUMBA_DISABLE_JIT=1 (plain Python)."""
    from vscreen.model.params import ModelParams
    from vscreen.model.reference import solve_reference

    sc = _scenario(*CASES[case])
    t0 = time.perf_counter()
    _, y, nfev = solve_reference(
        ModelParams(), sc, t_end, method="RK45", rtol=rtol, atol=rtol * 1e-4
    )
    seconds = time.perf_counter() - t0
    np.save(out, y[:, :2])
    print(json.dumps({"seconds": seconds, "nfev": nfev}))


def rel_rms(xz, ref):
    n = min(len(xz), len(ref))
    d = xz[:n] - ref[:n]
    scale = ref[:n] - ref[0]
    return float(np.sqrt(np.mean(np.sum(d**2, axis=1)) / np.mean(np.sum(scale**2, axis=1))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="first case only, no baseline")
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        case, t_end, rtol, out = args.worker
        worker(case, float(t_end), float(rtol), out)
        return

    from vscreen.model.params import ModelParams
    from vscreen.model.reference import solve_reference
    from vscreen.model.simulator import simulate

    params = ModelParams()
    rows = []
    cases = list(CASES)[:1] if args.quick else list(CASES)
    for case in cases:
        sc = _scenario(*CASES[case])
        simulate(params, sc)  # compile / load the cache
        times = []
        for _ in range(7):
            t0 = time.perf_counter()
            res = simulate(params, sc)
            times.append(time.perf_counter() - t0)
        t_end = float(res.t[-1])
        t0 = time.perf_counter()
        _, ref, ref_nfev = solve_reference(params, sc, t_end)
        ref_seconds = time.perf_counter() - t0
        row = {
            "case": case,
            "simulated_s": t_end,
            "compiled_median_s": float(np.median(times)),
            "compiled_min_s": float(np.min(times)),
            "compiled_rel_rms_error": rel_rms(res.X[:, :2], ref[:, :2]),
            "reference_dop853_s": ref_seconds,
            "reference_nfev": ref_nfev,
        }
        if not args.quick:
            row["baseline"] = []
            for rtol in BASELINE_RTOLS:
                with tempfile.TemporaryDirectory() as tmp:
                    out = os.path.join(tmp, "baseline.npy")
                    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
                    proc = subprocess.run(
                        [sys.executable, __file__, "--worker", case, repr(t_end), repr(rtol), out],
                        capture_output=True,
                        text=True,
                        env=env,
                        check=True,
                    )
                    base = json.loads(proc.stdout.strip().splitlines()[-1])
                    base.update(rtol=rtol, rel_rms_error=rel_rms(np.load(out), ref[:, :2]))
                row["baseline"].append(base)
                if base["rel_rms_error"] <= ACCURACY_GOAL:
                    break
            row["speedup"] = row["baseline"][-1]["seconds"] / row["compiled_median_s"]
        rows.append(row)
        print(f"\n{case}  ({t_end:.1f} s simulated)")
        print(
            f"  compiled RK4 + exact Bouc-Wen : median {row['compiled_median_s']:.3f} s, "
            f"rel. RMS error {row['compiled_rel_rms_error']:.2e}"
        )
        print(f"  reference DOP853 rtol 1e-10  : {ref_seconds:.1f} s, {ref_nfev} evaluations")
        for base in row.get("baseline", []):
            print(
                f"  baseline RK45 rtol {base['rtol']:.0e}, plain Python: {base['seconds']:.1f} s, "
                f"{base['nfev']} evaluations, rel. RMS error {base['rel_rms_error']:.2e}"
            )
        if "speedup" in row:
            print(
                f"  speed-up, compiled vs the first baseline within {ACCURACY_GOAL:g}: "
                f"{row['speedup']:.0f}x"
            )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
