"""The ``identify`` stage: fit models to a campaign store and store the result.

``--target damper``: the Bouc-Wen model (Eq. 11) per current level, jointly
over all records at that level, with standard errors, correlations, per-record
NRMSE, a leave-one-record-out check, and, with three or more levels, a
current-dependent model. Results go to ``identification/damper`` in the store
(rewritten atomically: the store is copied, updated and renamed).
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vscreen.identification.bw_fit import (
    BWFit,
    DamperRecordData,
    current_model,
    dissipative_domain,
    fit_bouc_wen,
)
from vscreen.identification.params import ModelParams
from vscreen.identification.screen_fit import ScreenFit, fit_screen
from vscreen.identification.simulator import Scenario, simulate
from vscreen.pipeline.h5store import (
    StoreError,
    h5_key,
    h5_name,
    open_campaign,
    rewrite_group,
    write_dataset,
)

__all__ = [
    "DamperIdentification",
    "ScreenIdentification",
    "identify_damper",
    "identify_screen",
    "read_damper_records",
]


@dataclass(frozen=True)
class DamperIdentification:
    """What ``vscreen identify --target damper`` did."""

    store: Path
    fits: tuple[BWFit, ...]
    holdout: dict[float, dict[str, float]]
    current_model: dict[str, list[float]] | None
    warnings: tuple[str, ...]
    seconds: float

    def to_json(self) -> dict:
        levels = []
        for f in self.fits:
            m = f.model
            levels.append(
                {
                    "current_a": f.current_a,
                    "parameters": {
                        k: {
                            "value": p.value,
                            "stderr": p.stderr,
                            "unit": p.unit,
                            "lower": p.lower,
                            "upper": p.upper,
                            "at_bound": p.at_bound,
                            "determined": p.determined,
                        }
                        for k, p in f.parameters.items()
                    },
                    "nrmse": f.nrmse,
                    "holdout_nrmse": self.holdout.get(f.current_a, {}),
                    "bouc_wen": {
                        "alpha": m.alpha,
                        "beta": m.beta,
                        "A": m.A,
                        "gamma": m.gamma,
                        "c": m.c,
                        "n": m.n,
                        "scale": "p saturates at 1 (A = alpha + beta)",
                    },
                    "force_offset_n": f.force_offset_n,
                    "correlation": f.correlation.tolist(),
                    "converged": f.success,
                }
            )
        return {
            "target": "damper",
            "store": str(self.store),
            "levels": levels,
            "current_model": self.current_model,
            "warnings": list(self.warnings),
            "seconds": self.seconds,
        }


def read_damper_records(store: Path) -> dict[float, list[DamperRecordData]]:
    """Damper segments of a campaign store, grouped by current [A]."""
    with open_campaign(store) as h5:
        if "damper_tests" not in h5 or not len(h5["damper_tests"]):
            raise StoreError(f"{store}: the store holds no damper tests to identify")
        out: dict[float, list[DamperRecordData]] = {}
        for name, g in h5["damper_tests"].items():
            fs = float(g.attrs["sample_rate_hz"])
            for seg in g["segments"].values():
                cur = round(float(seg.attrs["current_a"]), 6)
                out.setdefault(cur, []).append(
                    DamperRecordData(
                        name=h5_name(name),
                        x=seg["displacement"][...],
                        v=seg["velocity"][...],
                        force=seg["force"][...],
                        dt=1.0 / fs,
                        period=int(round(fs / float(seg.attrs["frequency_hz"]))),
                    )
                )
    return dict(sorted(out.items()))


def _write(
    store: Path,
    result: DamperIdentification,
    command: str,
    recs: dict[float, list[DamperRecordData]],
) -> None:
    with rewrite_group(store, "identification/damper", result, command) as g:
        for f in result.fits:
            lg = g.create_group(f"{f.current_a:g}A")
            lg.attrs["current_a"] = f.current_a
            for k, p in f.parameters.items():
                lg.attrs[f"{k}"] = p.value
                lg.attrs[f"{k}_stderr"] = p.stderr
                lg.attrs[f"{k}_unit"] = p.unit
            for rec in recs[f.current_a]:
                write_dataset(
                    lg,
                    f"{h5_key(rec.name)}_model_force",
                    f.predict(rec),
                    "N",
                    "fitted Bouc-Wen force along the record's motion",
                )
        if len(result.fits) >= 2:  # Fig. 21: the lowest and highest current bound it
            dd = g.create_group("dissipative_domain")
            dd.attrs.update(
                frequency_hz=18.85,
                amplitude_m=1.8e-3,
                lower_current_a=result.fits[0].current_a,
                upper_current_a=result.fits[-1].current_a,
            )
            dom = dissipative_domain(result.fits[0].model, result.fits[-1].model)
            units = {
                "time": "s",
                "displacement": "m",
                "velocity": "m/s",
                "force_lb": "N",
                "force_ub": "N",
            }
            for key, arr in dom.items():
                write_dataset(dd, key, arr, units[key], f"{key}, one steady cycle")


def identify_damper(
    store: str | Path = "campaign.h5",
    free_n: bool = False,
    offset: bool = True,
    command: str = "",
    progress=None,
) -> DamperIdentification:
    """Fit Eq. (11) per current level of a campaign store; write and return the result."""
    store = Path(store)
    t0 = time.perf_counter()
    groups = read_damper_records(store)
    fits, holdout, warnings = [], {}, []
    for k, (cur, recs) in enumerate(groups.items()):
        fit = fit_bouc_wen(recs, cur, free_n=free_n, offset=offset)
        fits.append(fit)
        warnings += fit.warnings
        if len(recs) >= 2:  # leave one record out: fit the others, predict it
            holdout[cur] = {}
            for j, rec in enumerate(recs):
                sub = fit_bouc_wen(recs[:j] + recs[j + 1 :], cur, free_n=free_n, offset=offset)
                pred = sub.predict(rec)
                holdout[cur][rec.name] = float(
                    np.sqrt(np.mean((pred - rec.force) ** 2)) / np.std(rec.force)
                )
        if progress:
            progress(k + 1, len(groups))
    cm = current_model(fits) if len(fits) >= 3 else None
    result = DamperIdentification(
        store=store,
        fits=tuple(fits),
        holdout=holdout,
        current_model=cm,
        warnings=tuple(warnings),
        seconds=time.perf_counter() - t0,
    )
    _write(store, result, command, groups)
    return result


@dataclass(frozen=True)
class ScreenIdentification:
    """What ``vscreen identify --target screen`` did."""

    store: Path
    runs: dict[str, ScreenFit]
    parameters: dict[str, dict]
    warnings: tuple[str, ...]
    seconds: float

    def to_json(self) -> dict:
        return {
            "target": "screen",
            "store": str(self.store),
            "parameters": self.parameters,
            "runs": [
                {
                    "name": h5_name(name),
                    "t_motor_on_s": f.t_on,
                    "t_motor_off_s": f.t_off,
                    "values": f.values,
                    "stderr": f.stderr,
                    "correlation": f.correlation.tolist(),
                    "rms_residual": f.rms_residual,
                    "converged": f.success,
                }
                for name, f in self.runs.items()
            ],
            "warnings": list(self.warnings),
            "seconds": self.seconds,
        }


_SCREEN_UNITS = {
    "k_sx": "N/m",
    "k_sz": "N/m",
    "c_xs": "N s/m",
    "c_zs": "N s/m",
    "c_phi": "N m s/rad",
    "f_phi": "N m",
    "f_alpha_m": "N m",
}
# relative standard error above which a parameter is reported as poorly determined
POORLY_DETERMINED = 0.25


def identify_screen(
    store: str | Path = "campaign.h5",
    params: ModelParams | None = None,
    command: str = "",
    progress=None,
) -> ScreenIdentification:
    """Fit the suspension and motor friction to every screen run of a store.

    ``params`` gives the fixed parameters (masses, inertias, geometry, motor
    curve) and the starting values of the fitted ones; Table 1 by default.
    Runs are combined by inverse-variance weighting.
    """
    store = Path(store)
    params = params or ModelParams()
    t0 = time.perf_counter()
    runs_data = {}
    with open_campaign(store) as h5:
        if "screen_runs" not in h5 or not len(h5["screen_runs"]):
            raise StoreError(f"{store}: the store holds no screen runs to identify")
        for name, g in h5["screen_runs"].items():
            if abs(float(g.attrs["sample_rate_hz"]) - params.fs) > 1e-6 * params.fs:
                raise StoreError(
                    f"{store}: run {name} is sampled at "
                    f"{g.attrs['sample_rate_hz']:g} Hz; the model runs at "
                    f"{params.fs:g} Hz (set fs in the parameter file)"
                )
            sensors = [
                (*map(float, sg.attrs["position_m"]), sg["x"][...], sg["z"][...])
                for sg in g["sensors"].values()
            ]
            runs_data[name] = (
                g["raw/time"][...],
                g["averaged/acc_x"][...],
                g["averaged/acc_z"][...],
                sensors,
                tuple(json.loads(g.attrs["summary_json"])["window_s"]),
            )
    fits, warnings = {}, []
    # the runs are independent: fit them in parallel on the local cores
    workers = min(len(runs_data), os.cpu_count() or 1)
    with cf.ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(fit_screen, params, *data): name for name, data in runs_data.items()}
        for k, fut in enumerate(cf.as_completed(futures)):
            name = futures[fut]
            try:
                fits[name] = fut.result()
            except ValueError as exc:
                raise StoreError(
                    f"{store}: run {h5_name(name)}: {exc} "
                    "(needs start-up, nominal phase and run-down)"
                ) from None
            if progress:
                progress(k + 1, len(runs_data))
    fits = {name: fits[name] for name in runs_data}
    warnings += [
        f"run {h5_name(n)}: least squares did not converge"
        for n, f in fits.items()
        if not f.success
    ]
    combined = {}
    for key, unit in _SCREEN_UNITS.items():
        v = np.array([f.values[key] for f in fits.values()])
        se = np.array([f.stderr[key] for f in fits.values()])
        w = 1.0 / np.maximum(se, 1e-12 * np.abs(v)) ** 2
        value = float(np.sum(w * v) / np.sum(w))
        err = float(1.0 / np.sqrt(np.sum(w)))
        if v.size > 1:  # the runs' scatter, when larger than their stated errors
            err = max(err, float(np.std(v, ddof=1) / np.sqrt(v.size)))
        start = getattr(params.screen, key, None) if key != "f_alpha_m" else params.motor.f_alpha_m
        lower, upper = start / 3.0, start * 3.0
        at_bound = bool(min(abs(value - lower), abs(value - upper)) < 1e-6 * value)
        if at_bound:
            warnings.append(f"{key} stuck at its bound ({value:.4g} {unit})")
        if not err < POORLY_DETERMINED * value:
            warnings.append(
                f"{key} poorly determined by these runs: {value:.4g} +- {err:.2g} {unit}"
            )
        combined[key] = {
            "value": value,
            "stderr": err,
            "unit": unit,
            "lower": lower,
            "upper": upper,
            "at_bound": at_bound,
        }
    result = ScreenIdentification(
        store=store,
        runs=fits,
        parameters=combined,
        warnings=tuple(warnings),
        seconds=time.perf_counter() - t0,
    )
    with rewrite_group(store, "identification/screen", result, command) as g:
        for name, f in fits.items():
            sim = simulate(f.params, Scenario.switched(f.t_on, f.t_off, runs_data[name][0][-1]))
            xa, za = sim.point_position(f.params.l_a, f.params.h_a)
            rg = g.create_group(f"runs/{name}")
            write_dataset(rg, "time", sim.t, "s", "simulated with the identified model")
            write_dataset(rg, "x_a", xa - np.mean(xa), "m", "simulated x at (l_a, h_a)")
            write_dataset(rg, "z_a", za - np.mean(za), "m", "simulated z at (l_a, h_a)")
            write_dataset(
                rg, "phi_s", sim.X[:, 2] - np.mean(sim.X[:, 2]), "rad", "simulated riddle angle"
            )
    return result
