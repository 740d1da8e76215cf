"""Speed of a damper whose level switches: the level-dependent response and its fit.

1. Response: each class of the family along 20 s of a white-noise stroke at 3 kHz with
   the voltage switched at random every 20-200 ms (:mod:`vscreen.model.levels`, the
   models at 0 and 2.25 V, a 5 ms lag), against the baseline, the same class's own
   constant-level response (:func:`vscreen.model.dampers.damper_response`) along the
   same stroke. Median wall time of repeated warm runs and the median over rounds of the
   ratio (each round runs both, so a shared machine's drifting speed cancels).
2. Fit (``--fit``): ``vscreen identify --target damper --model auto`` on three synthetic
   NEES-style exports of Spencer et al.'s 1997 damper (12 s each at 3004.8 Hz, as
   docs/identification.md measures), one run, with the class chosen and the lag found.

Usage: python benchmarks/level_history.py [--repeat N] [--fit] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from vscreen.model.dampers import damper_response
from vscreen.model.levels import LevelDependentModel, level_dependent_response
from vscreen.model.params import BoucWenParams, BoucWenPlayParams, BoucWenTanhParams

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_level_history import (  # noqa: E402  (the tests' truth and NEES writer)
    TRUTH,
    _nees_campaign,
    _white_noise_test,
    spencer_1997,
)


def _classes() -> dict[str, tuple]:
    """Per class: its models at 0 and 2.25 V (forces and dampings 1 : 8)."""
    bw = {"alpha": 2e4, "beta": 1.5e4, "A": 3.5e4}
    lo, hi = BoucWenParams(**bw, gamma=100.0, c=800.0), BoucWenParams(**bw, gamma=800.0, c=3000.0)
    tanh = (BoucWenTanhParams(bw=lo, f_v=20.0), BoucWenTanhParams(bw=hi, f_v=300.0))
    play = tuple(BoucWenPlayParams(base=t, share=0.3, gap=3e-4) for t in tanh)
    return {
        "eq11": (lo, hi),
        "eq11tanh": tanh,
        "eq11play": play,
        "spencer": (spencer_1997(0.0), spencer_1997(2.25)),
    }


def responses(repeat: int) -> dict[str, dict[str, float]]:
    fs = 3000.0
    _, x, volts = _white_noise_test(1, 20.0, 20.0, 0.008, fs)
    v = np.gradient(x, 1 / fs)
    out = {}
    for kind, (lo, hi) in _classes().items():
        model = LevelDependentModel((0.0, 2.25), (lo, hi), lag_s=0.005)
        level_dependent_response(model, volts, x, v, 1 / fs)  # compiled, cached
        damper_response(hi, x, v, 1 / fs)
        times, ratios = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            level_dependent_response(model, volts, x, v, 1 / fs)
            t1 = time.perf_counter()
            damper_response(hi, x, v, 1 / fs)
            t2 = time.perf_counter()
            times.append(t1 - t0)
            ratios.append((t1 - t0) / (t2 - t1))
        out[kind] = {
            "switching_ms": 1e3 * statistics.median(times),
            "ratio_to_constant_level": statistics.median(ratios),
        }
    return out


def fit() -> dict:
    from typer.testing import CliRunner

    from vscreen.cli.main import app

    specs = [
        ("ranran_20", 1, 12.0, 20.0, 1.0),
        ("ranran_50", 2, 12.0, 50.0, 0.4),
        ("ransim", 3, 12.0, 20.0, 0.6),
    ]
    runner = CliRunner()
    with tempfile.TemporaryDirectory() as tmp:
        root = _nees_campaign(Path(tmp) / "nees", specs)
        store = Path(tmp) / "nees.h5"
        runner.invoke(app, ["ingest", str(root), "--store", str(store)])
        t0 = time.perf_counter()
        res = runner.invoke(app, ["identify", "--target", "damper", "--store", str(store),
                                  "--model", "auto", "--json"])  # fmt: skip
        seconds = time.perf_counter() - t0
    got = json.loads(res.stdout)
    return {
        "seconds": seconds,
        "chosen": got["model_class"],
        "scores": got["scores"],
        "level_lag_s": got["level_lag_s"],
        "level_lag_down_s": got["level_lag_down_s"],
        "true_lag_s": TRUTH.lag_s,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--fit", action="store_true", help="also time identify --model auto")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    result = {"responses": responses(args.repeat)}
    for kind, r in result["responses"].items():
        print(
            f"{kind:9s} switching level {r['switching_ms']:7.1f} ms  "
            f"x{r['ratio_to_constant_level']:.2f} its constant-level response"
        )
    if args.fit:
        result["fit"] = f = fit()
        print(
            f"identify auto: {f['seconds']:.0f} s, chose {f['chosen']}, lag "
            f"{1e3 * f['level_lag_s']:.2f} ms rising, {1e3 * f['level_lag_down_s']:.2f} ms "
            f"decaying (truth {1e3 * f['true_lag_s']:.2f} ms both ways)"
        )
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
