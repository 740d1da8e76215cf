"""Screens unlike Table 1: recovery of the suspension, motor friction and switch times.

Each screen of ``benchmarks/screens`` (``a.toml``, ``b.toml``, ``e.toml``,
``f.toml``, ``g.toml``: the machine and its true suspension; ``*_sensors.toml``: its own
sensor layout, mounted at angles) is
written as a twin campaign (``write_twin``, as ``vscreen twin --params --sensors``
does), ingested, and identified from three starts: Table 1's suspension, and all
seven fitted parameters at 0.7 and 1.3 times the truth. Prints each parameter's
error beside issue 12's tolerance and its stated standard error, the switch
times' worst error (run3's are not declared) and the pitch passage's amplitude.

Usage: python benchmarks/unlike_screens.py [--seed N] [--screen a|b|e|f|g ...]
       [--start table1|0.7|1.3 ...]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from vscreen.identification.screen_fit import FITTED, fitted_value, with_fitted
from vscreen.pipeline.h5store import store_machine
from vscreen.pipeline.identify import identify_screen
from vscreen.pipeline.ingest import run_ingest
from vscreen.pipeline.paramfile import load_params
from vscreen.pipeline.twin import load_layout, write_twin

SCREENS = Path(__file__).resolve().parent / "screens"
TOL = {"k_sx": 1, "k_sz": 1, "c_xs": 5, "c_zs": 5, "c_phi": 10, "f_phi": 15, "f_alpha_m": 2}
"""Issue 12's acceptance tolerances [%]; switch times within 5 ms."""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=31)
    ap.add_argument("--screen", nargs="*", default=["a", "b", "e", "f", "g"])
    ap.add_argument("--start", nargs="*", default=["table1", "0.7", "1.3"])
    args = ap.parse_args()
    for name in args.screen:
        truth = load_params(SCREENS / f"{name}.toml")
        with tempfile.TemporaryDirectory() as tmp:
            raw, store = Path(tmp) / "raw", Path(tmp) / "c.h5"
            write_twin(raw, args.seed, truth, layout=load_layout(SCREENS / f"{name}_sensors.toml"))
            run_ingest(raw, store)
            with h5py.File(raw / "truth" / "truth.h5", "r") as h5:
                runs = h5["screen_runs"]
                times = {n: (g.attrs["t_on_s"], g.attrs["t_off_s"]) for n, g in runs.items()}
                g = runs["run1"]
                phi = g["phi_s"][...][g["t"][...] > g.attrs["t_off_s"]]
                pitch = math.degrees(float(np.max(np.abs(phi - g["phi_s"][0]))))
            print(f"\nscreen {name} (seed {args.seed}), pitch passage {pitch:.2f} deg")
            print(f"{'start':8s}" + "".join(f"{k:>11s}" for k in FITTED) + "  switch [ms]   time")
            print(f"{'tol %':8s}" + "".join(f"{TOL[k]:>11g}" for k in FITTED) + "      5")
            machine = store_machine(store)[0]
            starts = {"table1": ("Table 1", None), "0.7": ("0.7", 0.7), "1.3": ("1.3", 1.3)}
            for label, factor in (starts[s] for s in args.start):
                start = machine
                if factor is not None:
                    start = with_fitted(
                        machine, {k: factor * fitted_value(truth, k) for k in FITTED}
                    )
                t0 = time.perf_counter()
                res = identify_screen(store, start)
                dt = time.perf_counter() - t0
                got = {k: p.value for k, p in res.parameters.items()}
                errs = [100 * (got[k] / fitted_value(truth, k) - 1) for k in FITTED]
                worst = max(
                    1e3 * max(abs(f.t_on - times[n][0]), abs(f.t_off - times[n][1]))
                    for n, f in res.runs.items()
                )
                flags = ["*" if abs(e) > TOL[k] else " " for e, k in zip(errs, FITTED, strict=True)]
                cells = "".join(f"{e:+10.2f}{f}" for e, f in zip(errs, flags, strict=True))
                print(f"{label:8s}{cells}{worst:12.2f}{dt:7.0f} s")
                se = "".join(f"{100 * res.parameters[k].stderr / got[k]:10.2f} " for k in FITTED)
                print(f"{'  se %':8s}{se}")
    print("\n* outside the tolerance")


if __name__ == "__main__":
    main()
