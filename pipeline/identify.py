"""The ``identify`` stage: fit models to a campaign store and store the result.

``--target damper``: the Bouc-Wen model (Eq. 11) per current level, jointly
over all records at that level, with standard errors, correlations, per-record
NRMSE, a leave-one-record-out check, and, with three or more levels, a
current-dependent model. Results go to ``identification/damper`` in the store
(rewritten atomically: the store is copied, updated and renamed).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses as dc
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vscreen.identification.bw_fit import (
    BWFit,
    DamperRecordData,
    current_model,
    fit_bouc_wen,
)
from vscreen.identification.fitrecord import FitParameter, nrmse
from vscreen.identification.screen_fit import (
    ScreenFit,
    at_sensors,
    combine_runs,
    fit_screen,
    with_fitted,
)
from vscreen.model.frequency import LinearMode, linear_modes
from vscreen.model.params import ModelParams
from vscreen.model.records import JsonRecord
from vscreen.model.simulator import Scenario, simulate
from vscreen.pipeline.h5store import (
    StoreError,
    h5_key,
    h5_name,
    open_campaign,
    read_state,
    rewrite_group,
    store_machine,
    write_dataset,
)
from vscreen.pipeline.screenrun import RunSummary

__all__ = [
    "DamperIdentification",
    "ScreenIdentification",
    "identify_damper",
    "identify_screen",
    "leave_one_out",
    "read_damper_records",
    "read_screen_runs",
]


@dataclass(frozen=True)
class DamperIdentification(JsonRecord):
    """What ``vscreen identify --target damper`` did (the ``identification/damper`` record)."""

    store: Path
    fits: tuple[BWFit, ...]
    """One fit per current level, lowest first."""
    holdout: dict[float, dict[str, float]]
    """Per current [A] and record: NRMSE of the model fitted without that record [-]."""
    current_model: dict[str, list[float]] | None
    """Polynomials in current of the invariants (:func:`current_model`), three levels or more."""
    warnings: tuple[str, ...]
    seconds: float
    target: str = "damper"

    def bounds(self) -> tuple[BWFit, BWFit] | None:
        """The fits at the lowest and highest current (Eq. 13's bounds), two levels or more."""
        return (self.fits[0], self.fits[-1]) if len(self.fits) >= 2 else None


def read_damper_records(store: Path) -> dict[float, list[DamperRecordData]]:
    """Damper segments of a campaign store, grouped by current [A]."""
    with open_campaign(store) as h5:
        if "damper_tests" not in h5 or not len(h5["damper_tests"]):
            raise StoreError(f"{store}: the store holds no damper tests to identify")
        out: dict[float, list[DamperRecordData]] = {}
        for name, g in h5["damper_tests"].items():
            fs = float(g.attrs["sample_rate_hz"])
            for seg in g["segments"].values():
                a = seg.attrs
                level = round(float(a["level"] if "level" in a else a["current_a"]), 6)
                period = a.get("period_samples")
                period = int(round(fs / float(a["frequency_hz"]))) if period is None else period
                out.setdefault(level, []).append(
                    DamperRecordData(
                        name=h5_name(name),
                        x=seg["displacement"][...],
                        v=seg["velocity"][...],
                        force=seg["force"][...],
                        dt=1.0 / fs,
                        period=int(period),
                    )
                )
    return dict(sorted(out.items()))


def _write_damper(
    store: Path,
    result: DamperIdentification,
    command: str,
    recs: dict[float, list[DamperRecordData]],
    read: dict[str, str],
) -> None:
    with rewrite_group(store, "identification/damper", result, command, read) as g:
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


def leave_one_out(recs: list[DamperRecordData], current: float, **fit_options) -> dict[str, float]:
    """NRMSE of each record predicted by the model fitted to the others [-]."""
    out = {}
    for j, rec in enumerate(recs):
        sub = fit_bouc_wen(recs[:j] + recs[j + 1 :], current, **fit_options)
        out[rec.name] = nrmse(sub.predict(rec), rec.force)
    return out


def identify_damper(
    store: str | Path = "campaign.h5",
    free_n: bool = False,
    offset: bool = True,
    command: str = "",
    progress=None,
) -> DamperIdentification:
    """Fit Eq. (11) per current level of a campaign store; write and return the result.

    Parameters
    ----------
    store : campaign store from ``vscreen ingest``
    free_n : fit the exponent n too (and carry it into the current-dependent model)
    offset : fit a constant force offset per level
    progress : optional callable(done, total), once per current level
    """
    store = Path(store)
    t0 = time.perf_counter()
    read = read_state(store)
    groups = read_damper_records(store)
    fits, holdout, warnings = [], {}, []
    options = {"free_n": free_n, "offset": offset}
    if progress:
        progress(0, len(groups))
    for k, (cur, recs) in enumerate(groups.items()):
        fit = fit_bouc_wen(recs, cur, **options)
        fits.append(fit)
        warnings += fit.warnings
        if len(recs) >= 2:
            holdout[cur] = leave_one_out(recs, cur, **options)
        if progress:
            progress(k + 1, len(groups))
    result = DamperIdentification(
        store=store,
        fits=tuple(fits),
        holdout=holdout,
        current_model=current_model(fits) if len(fits) >= 3 else None,
        warnings=tuple(warnings),
        seconds=time.perf_counter() - t0,
    )
    _write_damper(store, result, command, groups, read)
    return result


@dataclass(frozen=True)
class ScreenIdentification(JsonRecord):
    """What ``vscreen identify --target screen`` did (the ``identification/screen`` record)."""

    store: Path
    runs: dict[str, ScreenFit]
    """Per screen run (the manifest's name): its fit."""
    parameters: dict[str, FitParameter]
    """The runs combined (:func:`combine_runs`)."""
    warnings: tuple[str, ...]
    seconds: float
    target: str = "screen"
    modes: dict[str, LinearMode] = field(default_factory=dict)
    """The identified suspension's linear modes (python-control, :func:`linear_modes`)."""


def read_screen_runs(store: Path, fs: float) -> dict[str, tuple]:
    """Each screen run's (time, averaged a_x, a_z, sensors, nominal window, declared
    motor switch times) from a store.

    ``sensors`` is ``[(l, h, x, z, impulsive event times), ...]`` as
    :func:`fit_screen` takes it; keys are the runs' HDF5 names.
    """
    runs = {}
    with open_campaign(store) as h5:
        if "screen_runs" not in h5 or not len(h5["screen_runs"]):
            raise StoreError(f"{store}: the store holds no screen runs to identify")
        for name, g in h5["screen_runs"].items():
            if abs(float(g.attrs["sample_rate_hz"]) - fs) > 1e-6 * fs:
                raise StoreError(
                    f"{store}: run {h5_name(name)} is sampled at "
                    f"{g.attrs['sample_rate_hz']:g} Hz; the model runs at "
                    f"{fs:g} Hz (set fs in the parameter file)"
                )
            t = g["raw/time"][...]
            sensors = [
                (
                    *map(float, sg.attrs["position_m"]),
                    sg["x"][...],
                    sg["z"][...],
                    t[0] + np.asarray(sg.attrs.get("impulsive_events_s", []), float),
                )
                for sg in g["sensors"].values()
            ]
            declared = tuple(
                None if math.isnan(v := float(g.attrs.get(k, math.nan))) else v
                for k in ("motor_on_s", "motor_off_s")
            )
            runs[name] = (
                t,
                g["averaged/acc_x"][...],
                g["averaged/acc_z"][...],
                sensors,
                RunSummary.from_json(json.loads(g.attrs["summary_json"])).window_s,
                declared,
            )
    return runs


def _others(fits: dict[str, ScreenFit], name: str) -> dict[str, float]:
    """The combined values of every run's fit but ``name``'s."""
    combined, _ = combine_runs({n: f for n, f in fits.items() if n != name})
    return {k: p.value for k, p in combined.items()}


def _fit_runs(store: Path, params: ModelParams, runs_data: dict, progress) -> dict[str, ScreenFit]:
    """Fit the runs in parallel on the local cores, then refit each from the others.

    The damping parameters of one run can stall in a local minimum of its
    envelope match (screen A of benchmarks/screens from 30 % below: c_xs -13 %
    with a 2 % standard error, where the other runs found the truth). Runs of one
    screen share its parameters, so with two runs or more each is refitted from
    the combination of the others (:func:`combine_runs`) and the lower of the two
    objectives kept; a refit that starts in its own minimum ends in a few steps.
    """
    names = list(runs_data)
    rounds = 2 if len(names) > 1 else 1
    workers = min(len(names), os.cpu_count() or 1)
    done = 0
    if progress:
        progress(0, rounds * len(names))
    with cf.ProcessPoolExecutor(max_workers=workers) as pool:

        def run_all(starts: dict[str, ModelParams], restart: bool) -> dict[str, ScreenFit]:
            nonlocal done
            futures = {
                pool.submit(fit_screen, starts[n], *runs_data[n], restart=restart): n for n in names
            }
            out = {}
            for fut in cf.as_completed(futures):
                name = futures[fut]
                try:
                    out[name] = fut.result()
                except ValueError as exc:
                    raise StoreError(
                        f"{store}: run {h5_name(name)}: {exc} "
                        "(needs start-up, nominal phase and run-down)"
                    ) from None
                done += 1
                if progress:
                    progress(done, rounds * len(names))
            return out

        fits = run_all(dict.fromkeys(names, params), restart=False)
        if rounds == 2:
            starts = {n: with_fitted(params, _others(fits, n)) for n in names}
            refits = run_all(starts, restart=True)
            for n, refit in refits.items():
                if refit.cost < fits[n].cost:
                    gain = 1.0 - refit.cost / fits[n].cost
                    note = (
                        f"refitted from the other runs' values: objective {100 * gain:.1f} % "
                        "lower (the first fit had stalled in a local minimum)"
                    )
                    fits[n] = dc.replace(
                        refit, warnings=refit.warnings + ((note,) if gain > 0.01 else ())
                    )
    return {name: fits[name] for name in names}


def _write_screen(
    store: Path, result: ScreenIdentification, command: str, runs_data, read: dict[str, str]
) -> None:
    """The record, and each run replayed by its identified model at (l_a, h_a)."""
    with rewrite_group(store, "identification/screen", result, command, read) as g:
        for name, data in runs_data.items():
            f = result.runs[h5_name(name)]
            sim = simulate(f.params, Scenario.switched(f.t_on, f.t_off, data[0][-1]))
            xa, za = sim.point_position(f.params.l_a, f.params.h_a)
            rg = g.create_group(f"runs/{name}")
            write_dataset(rg, "time", sim.t, "s", "simulated with the identified model")
            write_dataset(rg, "x_a", xa - np.mean(xa), "m", "simulated x at (l_a, h_a)")
            write_dataset(rg, "z_a", za - np.mean(za), "m", "simulated z at (l_a, h_a)")
            write_dataset(
                rg, "phi_s", sim.X[:, 2] - np.mean(sim.X[:, 2]), "rad", "simulated riddle angle"
            )


def identify_screen(
    store: str | Path = "campaign.h5",
    params: ModelParams | None = None,
    command: str = "",
    progress=None,
) -> ScreenIdentification:
    """Fit the suspension and motor friction to every screen run of a store.

    ``params`` gives the fixed parameters (masses, inertias, geometry, motor
    curve) and the starting values of the fitted ones; by default the store's
    machine description (the manifest's ``[machine]`` over Table 1).
    Runs are combined by inverse-variance weighting.
    """
    store = Path(store)
    params = params or store_machine(store)[0]
    t0 = time.perf_counter()
    read = read_state(store)
    runs_data = read_screen_runs(store, params.fs)
    fits = _fit_runs(store, params, runs_data, progress)
    warnings = [f"run {h5_name(n)}: {w}" for n, f in fits.items() for w in f.warnings]
    combined, cw = combine_runs(fits)
    sensors = next(iter(runs_data.values()))[3]
    identified = with_fitted(at_sensors(params, sensors), {k: p.value for k, p in combined.items()})
    result = ScreenIdentification(
        store=store,
        runs={h5_name(n): f for n, f in fits.items()},
        parameters=combined,
        warnings=tuple(warnings + cw),
        seconds=time.perf_counter() - t0,
        modes=linear_modes(identified),
    )
    _write_screen(store, result, command, runs_data, read)
    return result
