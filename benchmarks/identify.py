"""Identification time and accuracy on the shipped twin (``sample_data/twin``).

Damper: Bouc-Wen per current level. Screen: suspension and motor friction from
all three runs, all seven parameters started 30 % below and 30 % above Table 1
(the twin's truth).

Usage: python benchmarks/identify.py
"""

from __future__ import annotations

import dataclasses as dc
import tempfile
import time
from pathlib import Path

from vscreen.model.boucwen import invariants
from vscreen.model.params import ModelParams
from vscreen.pipeline.identify import identify_damper, identify_screen
from vscreen.pipeline.ingest import run_ingest

FREE = ("k_sx", "k_sz", "c_xs", "c_zs", "c_phi", "f_phi")
TWIN = Path(__file__).resolve().parents[1] / "sample_data" / "twin"


def main() -> None:
    truth = ModelParams()
    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp) / "twin.h5"
        run_ingest(TWIN, store)
        t0 = time.perf_counter()
        dam = identify_damper(store)
        print(
            f"damper: {time.perf_counter() - t0:.1f} s for {len(dam.fits)} current levels "
            "(with leave-one-out refits)"
        )
        for f, bw in zip(dam.fits, (truth.damper.lb, truth.damper.ub), strict=True):
            inv = invariants(bw)
            errs = {
                k: f.parameters[k].value / inv[v] - 1
                for k, v in (
                    ("hysteretic_force", "hysteretic_force_n"),
                    ("viscous", "viscous_ns_per_m"),
                    ("yield_displacement", "yield_displacement_m"),
                    ("shape", "shape"),
                )
            }
            print(
                f"  {f.current_a:g} A: "
                + ", ".join(
                    f"{k} {100 * e:+.2f} %{'' if f.parameters[k].determined else ' (undetermined)'}"
                    for k, e in errs.items()
                )
            )
        for factor in (0.7, 1.3):
            s = truth.screen
            start = dc.replace(
                truth,
                screen=dc.replace(s, **{k: factor * getattr(s, k) for k in FREE}),
                motor=dc.replace(truth.motor, f_alpha_m=factor * truth.motor.f_alpha_m),
            )
            t0 = time.perf_counter()
            scr = identify_screen(store, start)
            true = {
                **{k: getattr(s, k) for k in FREE},
                "f_alpha_m": truth.motor.f_alpha_m,
            }
            print(
                f"screen from {factor:.1f} x Table 1: {time.perf_counter() - t0:.1f} s; "
                + ", ".join(
                    f"{k} {100 * (p.value / true[k] - 1):+.2f} %" for k, p in scr.parameters.items()
                )
            )


if __name__ == "__main__":
    main()
