"""Simulator speed and accuracy with each damper model class, identified on real records.

The 0 A and 1 A models of every class (Eq. 11, Eq. 11 + tanh, Spencer, Eq. 11 +
tanh + play) are fitted to the shipped UTFSM campaign (``sample_data/mts_utfsm``), put in the
screen as Eq. (13)'s bounds, and the screen is simulated with them: the paper's
28-s scenario with constant 1 A dampers and the 6-s semi-active one at
Delta alpha = -3/4 pi. Reported per class: the median wall time of repeated
warm runs, the median over rounds of its ratio to Eq. (11)'s (the baseline,
issue goal: richest class within 2x; each round runs every class once, so a
shared machine's drifting speed cancels in the ratio), and the relative RMS
displacement error against the same class at four times the integrator's
substeps.

Usage: python benchmarks/damper_classes.py [--repeat N] [--json FILE]
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from vscreen.identification.bw_fit import fit_damper
from vscreen.model.dampers import MODEL_CLASSES
from vscreen.model.params import ModelParams
from vscreen.model.simulator import Scenario, simulate
from vscreen.pipeline.identify import read_damper_records
from vscreen.pipeline.ingest import run_ingest

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "passive 1 A, 28 s": Scenario(control="1A"),
    "semi-active -3/4 pi, 6 s": Scenario(kind="nominal", control="semi", dalpha=-0.75 * math.pi),
}


def identified_bounds() -> dict[str, tuple]:
    """Per class: its 0 A and 1 A models fitted to the shipped UTFSM records."""
    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp) / "mts.h5"
        run_ingest(ROOT / "sample_data" / "mts_utfsm", store)
        groups = read_damper_records(store)
    out = {}
    for kind in MODEL_CLASSES:
        lo, hi = (fit_damper(groups[c], c, kind, offset=True).model for c in (0.0, 1.0))
        out[kind] = (lo, hi)
    return out


def _error(r, ref) -> float:
    n = min(r.X.shape[0], ref.X.shape[0])  # a run-down ends when the riddle settles
    a, b = r.X[:n], ref.X[:n]
    d = np.hypot(a[:, 0] - b[:, 0], a[:, 1] - b[:, 1])
    s = np.hypot(b[:, 0] - b[0, 0], b[:, 1] - b[0, 1])
    return float(np.sqrt(np.mean(d**2)) / np.sqrt(np.mean(s**2)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    bounds = identified_bounds()
    rows = []
    for case, sc in CASES.items():
        params = {}
        for kind, (lo, hi) in bounds.items():
            p = ModelParams()
            params[kind] = dc.replace(p, damper=dc.replace(p.damper, lb=lo, ub=hi))
            simulate(params[kind], dc.replace(sc, t_nominal=0.2, t_preroll=0.2))  # compile
        # round-robin: a shared machine's speed drifts; each round times every class once
        times: dict[str, list[float]] = {k: [] for k in params}
        for _ in range(args.repeat):
            for kind, p in params.items():
                t0 = time.perf_counter()
                simulate(p, sc)
                times[kind].append(time.perf_counter() - t0)
        base = np.array(times["eq11"])
        for kind, p in params.items():
            fine = dc.replace(p, numerics=dc.replace(p.numerics, substeps=4 * p.numerics.substeps))
            ms = 1e3 * float(np.median(times[kind]))
            ratio = float(np.median(np.array(times[kind]) / base))
            rows.append(
                {
                    "case": case,
                    "class": kind,
                    "median_ms": ms,
                    "ratio_to_eq11": ratio,
                    "error_vs_4x_substeps": _error(simulate(p, sc), simulate(fine, sc)),
                }
            )
            print(
                f"{case:<26} {kind:<9} {ms:8.1f} ms  x{ratio:5.2f}  "
                f"error {rows[-1]['error_vs_4x_substeps']:.1e}",
                flush=True,
            )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
