"""Leave-one-record-out NRMSE of the damper classes: refits from the global search
against refits warm-started from the fits to all records.

``vscreen identify --target damper`` scores each class by predicting every record
with the class fitted to the others (``leave_one_out``). Each such refit can start
from scratch (differential evolution for Eq. 11, the class's standard starts for
the others) or from the optimum of the class fitted to all the records
(``warm=``): that is cheaper, and this benchmark measures whether it changes the
scores. Per campaign, class and level: both NRMSEs per held-out record, the
largest difference, and the time of each.

Usage: python benchmarks/leave_one_out.py [--campaign DIR ...]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from vscreen.identification.bw_fit import fit_damper
from vscreen.model.dampers import MODEL_CLASSES
from vscreen.pipeline.identify import leave_one_out, read_damper_records
from vscreen.pipeline.ingest import run_ingest

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--campaign",
        nargs="*",
        type=Path,
        default=[ROOT / "sample_data" / "mts_utfsm", ROOT / "sample_data" / "twin"],
    )
    args = ap.parse_args()
    for raw in args.campaign:
        with tempfile.TemporaryDirectory() as tmp:
            store = Path(tmp) / "c.h5"
            run_ingest(raw, store)
            groups = read_damper_records(store)
        print(f"\n{raw.name}: held-out NRMSE [%], global search / warm start")
        worst, t_cold, t_warm = 0.0, 0.0, 0.0
        for kind in MODEL_CLASSES:
            for level, recs in groups.items():
                if len(recs) < 2:
                    continue
                base = fit_damper(recs, level, "eq11", offset=True)
                full = base
                if kind != "eq11":
                    full = fit_damper(recs, level, kind, start=base, offset=True)
                t0 = time.perf_counter()
                cold = leave_one_out(recs, level, kind, offset=True)
                t1 = time.perf_counter()
                warm = leave_one_out(recs, level, kind, warm=full, base=base, offset=True)
                t2 = time.perf_counter()
                t_cold, t_warm = t_cold + t1 - t0, t_warm + t2 - t1
                d = max(abs(cold[k] - warm[k]) for k in cold)
                worst = max(worst, d)
                cells = ", ".join(
                    f"{k} {100 * cold[k]:.2f}/{100 * warm[k]:.2f}" for k in sorted(cold)
                )
                print(
                    f"  {kind:9s} {level:g}: {cells}  (max diff {100 * d:.2f}; "
                    f"{t1 - t0:.1f} s / {t2 - t1:.1f} s)"
                )
        print(
            f"  largest difference {100 * worst:.2f} percentage points; "
            f"time {t_cold:.1f} s from the global search, {t_warm:.1f} s warm"
        )


if __name__ == "__main__":
    main()
