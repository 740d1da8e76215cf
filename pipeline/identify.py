"""The ``identify`` stage: fit models to a campaign store and store the result.

``--target damper``: a class of the damper model family (Eq. 11 by default;
``--model auto`` tries every class and keeps the one that predicts records it
did not see best) per control level, jointly over all records at that level,
with standard errors, correlations, per-record NRMSE, a leave-one-record-out
check, the NRMSE of ``--holdout`` records and, with three or more levels, a
level-dependent model. Results go to ``identification/damper`` in the store
(rewritten atomically: the store is copied, updated and renamed).
"""

from __future__ import annotations

import contextlib
import dataclasses as dc
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from vscreen.identification.agreement import (
    RecordAgreement,
    force_fade,
    record_agreement,
    reversal_accelerations,
)
from vscreen.identification.bw_fit import (
    DamperFit,
    DamperRecordData,
    current_model,
    fit_damper,
    model_force,
)
from vscreen.identification.fitrecord import FitParameter, nrmse, with_case_stderr
from vscreen.identification.level_fit import fit_level_history, split_levels
from vscreen.identification.screen_fit import (
    FITTED,
    ScreenFit,
    at_sensors,
    combine_runs,
    fit_screen,
    fitted_value,
    rebias_switch_off,
    table1_suspension,
    with_fitted,
)
from vscreen.model.dampers import MODEL_CLASSES
from vscreen.model.frequency import LinearMode, linear_modes
from vscreen.model.host import usable_cpus
from vscreen.model.levels import LevelDependentModel
from vscreen.model.params import ModelParams, at_sample_rate
from vscreen.model.records import JsonRecord
from vscreen.model.simulator import Scenario, simulate
from vscreen.pipeline.h5store import (
    StoreError,
    damper_segments,
    h5_key,
    h5_name,
    input_warnings,
    level_of,
    open_campaign,
    read_state,
    rewrite_group,
    store_machine,
    write_dataset,
)
from vscreen.pipeline.screenrun import RunSummary
from vscreen.pipeline.workers import process_pool

__all__ = [
    "DamperIdentification",
    "disagreement_warning",
    "fade_warning",
    "record_temperatures",
    "ScreenIdentification",
    "identify_damper",
    "identify_screen",
    "leave_one_out",
    "read_damper_records",
    "read_damper_store",
    "read_screen_runs",
    "saturated_travel",
]


TIE_NRMSE = 0.005
"""Leave-one-out NRMSE within which a richer class does not beat a simpler one [-]."""
DISAGREE_NRMSE = 0.05
"""Agreement floor above which the records of one level are reported as disagreeing [-]:
the twin's records, one model with sensor noise, stay at or below 2 %."""
RATE_SPREAD = 2.0
"""Ratio of the fastest to the slowest reversal acceleration of the training records
(90th over 10th percentile) below which identify warns that the force's rate dependence
at the reversals is not identifiable from them [-]."""
AUTO_NEEDS_RATES = ("eq11play",)
"""Classes ``auto`` tries only when the training cases reverse at different rates (the
rate warning silent). eq11play's play holds a share of the force for a fixed travel
after each reversal; cases reversing at one acceleration pass a fixed travel in one
time, so their leave-one-out cannot tell it from a time- or rate-locked effect. On the
UTFSM campaign (1.5-1.7 m/s^2) it won leave-one-out (mean 7.2 % against eq11tanh's
8.0 %) and predicted ten records at other rates worse (mean 15.9 % against 15.4 %):
the records at 0.4 and 4-5 m/s^2 show no such plateau (docs/identification.md)."""
SATURATED_TRAVEL = 3.0
"""Travel after a reversal, in yield displacements, beyond which the hysteretic state
counts as saturated (Eq. 11, n = 2: p = tanh of the travel over x_y past its zero) [-]."""


@dataclass(frozen=True)
class DamperIdentification(JsonRecord):
    """What ``vscreen identify --target damper`` did (the ``identification/damper`` record)."""

    store: Path
    fits: tuple[DamperFit, ...]
    """One fit per control level of the chosen class, lowest level first."""
    holdout: dict[float, dict[str, float]]
    """Per level and training record: NRMSE of the chosen class fitted without that
    record (leave-one-out) [-]."""
    current_model: dict[str, list[float]] | None
    """The chosen class's parameters as polynomials in level (:func:`current_model`),
    three levels or more."""
    warnings: tuple[str, ...]
    seconds: float
    target: str = "damper"
    model_class: str = "eq11"
    """The chosen class (a key of :data:`vscreen.model.dampers.MODEL_CLASSES`)."""
    requested: str = "eq11"
    """What ``--model`` asked for: one class, or ``auto``."""
    level_unit: str = "A"
    """Unit of the control levels (A: current; V: voltage)."""
    heldout: dict[float, dict[str, float]] = field(default_factory=dict)
    """Per level and ``--holdout`` record: NRMSE of the chosen class, which never saw it [-]."""
    candidates: dict[float, dict[str, DamperFit]] = field(default_factory=dict)
    """Per level, every class tried (its fit, train, leave-one-out and held-out NRMSE)."""
    scores: dict[str, float] = field(default_factory=dict)
    """Per class tried: the score it was chosen by (mean leave-one-out NRMSE over levels
    and records; mean BIC per level with a single training record) [-]."""
    score: str = ""
    """What ``scores`` are: ``leave-one-out NRMSE`` or ``BIC`` ("" with one class)."""
    reversal_acceleration: dict[str, float] = field(default_factory=dict)
    """Per training case, the median piston acceleration at its reversals [m/s^2]
    (:func:`reversal_accelerations`; omega^2 times the amplitude for a sine)."""
    agreement: dict[float, dict[str, RecordAgreement]] = field(default_factory=dict)
    """Per level with two records or more (held-out ones included), each record's force
    on the saturated branch against the others' (:func:`record_agreement`): the NRMSE
    below which no model of the piston's motion predicts it from them."""

    force_fade: dict[float, dict[str, float]] = field(default_factory=dict)
    """Per level, each steady-sine record's change of force over its periods, relative
    to its mean (:func:`force_fade`; negative: fading) [-]."""
    level_lag_s: float | None = None
    """Identified from records whose level switches (``segmentation = "level_history"``):
    the field's lag behind the commanded level while it rises [s]
    (:mod:`vscreen.model.levels`), the two fits being one joint fit at the low and high
    level; None for fits at constant levels."""
    level_lag_down_s: float | None = None
    """With ``level_lag_s``: the field's lag while it decays toward a lower command [s]
    (None in a record written before vscreen identified it: ``level_lag_s`` both ways)."""

    def level_dependent(self) -> LevelDependentModel | None:
        """A model identified from level histories: its two levels and lag as one model
        of any level history (None for fits at constant levels)."""
        if self.level_lag_s is None:
            return None
        return LevelDependentModel(
            levels=tuple(f.current_a for f in self.fits),
            models=tuple(f.model for f in self.fits),
            lag_s=self.level_lag_s,
            lag_down_s=self.level_lag_down_s,
            offsets=tuple(f.force_offset_n for f in self.fits),
        )

    def bounds(self) -> tuple[DamperFit, DamperFit] | None:
        """The fits at the lowest and highest level (Eq. 13's bounds), two levels or more."""
        return (self.fits[0], self.fits[-1]) if len(self.fits) >= 2 else None


def lags_in_words(up: float, down: float | None) -> str:
    """The field's lag behind the commanded level [s] in words: one time constant, or
    rising and decaying."""
    if down is None or f"{1e3 * up:.3g}" == f"{1e3 * down:.3g}":
        return f"{1e3 * up:.3g} ms"
    return f"{1e3 * up:.3g} ms rising, {1e3 * down:.3g} ms decaying"


def _level_key(attrs) -> float:
    """A constant-level segment's level, as the levels are keyed here [A or V]."""
    return round(level_of(attrs), 6)


def read_damper_store(store: Path) -> tuple[dict[float, list[DamperRecordData]], list, str]:
    """Damper segments of a campaign store: those at one level grouped by it, the level
    histories, and the levels' unit."""
    units = set()
    with open_campaign(store) as h5:
        if "damper_tests" not in h5 or not len(h5["damper_tests"]):
            raise StoreError(f"{store}: the store holds no damper tests to identify")
        out: dict[float, list[DamperRecordData]] = {}
        history: list[DamperRecordData] = []
        # a case recorded one file per level is one record name across levels
        for g, case, seg in damper_segments(h5):
            fs = float(g.attrs["sample_rate_hz"])
            units.add(str(g.attrs.get("level_unit", "A")))
            a = seg.attrs
            period = a.get("period_samples")
            period = int(round(fs / float(a["frequency_hz"]))) if period is None else period
            rec = DamperRecordData(
                name=case,
                x=seg["displacement"][...],
                v=seg["velocity"][...],
                force=seg["force"][...],
                dt=1.0 / fs,
                period=int(period),
            )
            if a.get("level_history", False):
                history.append(dc.replace(rec, period=0, level=seg["level"][...]))
                continue
            out.setdefault(_level_key(a), []).append(rec)
    if len(units) > 1:
        raise StoreError(
            f"{store}: damper tests driven by current and by voltage ({', '.join(sorted(units))}):"
            " identify them from separate campaigns"
        )
    return dict(sorted(out.items())), history, units.pop()


def history_range(store: Path) -> tuple[float, float]:
    """The low and high level the store's level histories switch between, as ingest
    found them (or the manifest gave them): the lowest and the highest over the records."""
    with open_campaign(store) as h5:
        segs = [s.attrs for g in h5["damper_tests"].values() for s in g["segments"].values()]
        ranges = [(float(a["level_low"]), float(a["level_high"])) for a in segs if "level_low" in a]
    return min(lo for lo, _ in ranges), max(hi for _, hi in ranges)


def read_damper_records(
    store: Path, with_unit: bool = False
) -> dict[float, list[DamperRecordData]] | tuple[dict[float, list[DamperRecordData]], str]:
    """Damper segments at one level of a campaign store, grouped by control level (and,
    with ``with_unit``, the levels' unit); with the level histories: :func:`read_damper_store`."""
    out, _, unit = read_damper_store(store)
    return (out, unit) if with_unit else out


def record_days(store: Path) -> dict[str, str]:
    """Per damper case, the day its logger says it was recorded (ISO date; cases
    without one are left out)."""
    out: dict[str, str] = {}
    with open_campaign(store) as h5:
        for g, case, _ in damper_segments(h5):
            if started := str(g.attrs.get("started_at", "")):
                out[case] = started[:10]
    return out


def record_temperatures(store: Path | h5py.File) -> dict[float, dict[str, float]]:
    """Per control level, each damper case's mean temperature over its window [°C]
    (cases whose test names no ``temperature_channel`` are left out); ``store`` a path
    or an open store."""
    if not isinstance(store, h5py.File):
        with open_campaign(store) as h5:
            return record_temperatures(h5)
    out: dict[float, dict[str, float]] = {}
    for _, case, seg in damper_segments(store):
        a = seg.attrs
        if "temperature_c" in a and not a.get("level_history", False):
            out.setdefault(_level_key(a), {})[case] = float(a["temperature_c"])
    return out


def sessions_warning(days: dict[str, str]) -> str | None:
    """A warning when the damper cases were recorded on more than one day, else None."""
    by_day: dict[str, list[str]] = {}
    for case, day in days.items():
        by_day.setdefault(day, []).append(case)
    if len(by_day) < 2:
        return None
    parts = "; ".join(f"{d}: {', '.join(sorted(c))}" for d, c in sorted(by_day.items()))
    return (
        f"damper records from {len(by_day)} days ({parts}): at a low level the force is "
        "mostly the fluid's viscous force, which changes with its temperature between "
        "sessions; leave-one-out and --holdout across days measure that as well as the model"
    )


def _write_damper(
    store: Path,
    result: DamperIdentification,
    command: str,
    recs: dict[float, list[DamperRecordData]],
    read: dict[str, str],
) -> None:
    joint = result.level_dependent()
    with rewrite_group(store, "identification/damper", result, command, read) as g:
        g.attrs.update(model_class=result.model_class, level_unit=result.level_unit)
        if joint is not None:
            down = joint.lag_s if joint.lag_down_s is None else joint.lag_down_s
            g.attrs.update(level_history=True, level_lag_s=joint.lag_s, level_lag_down_s=down)
        for f in result.fits:
            lg = g.create_group(f"{f.current_a:g}{result.level_unit}")
            lg.attrs.update(level=f.current_a, level_unit=result.level_unit)
            if result.level_unit == "A":
                lg.attrs["current_a"] = f.current_a
            lg.attrs["model_class"] = f.model_class
            for k, p in f.parameters.items():
                lg.attrs[f"{k}"] = p.value
                lg.attrs[f"{k}_stderr"] = p.stderr
                if p.case_stderr is not None:
                    lg.attrs[f"{k}_case_stderr"] = p.case_stderr
                lg.attrs[f"{k}_unit"] = p.unit
            for name, a in result.agreement.get(f.current_a, {}).items():
                lg.attrs[f"{h5_key(name)}_agreement_floor"] = a.floor_nrmse
            for rec in recs.get(f.current_a, ()):
                write_dataset(
                    lg,
                    f"{h5_key(rec.name)}_model_force",
                    model_force(joint, rec) if rec.level is not None else f.predict(rec),
                    "N",
                    f"fitted {f.model_class} force along the record's motion",
                )


def leave_one_out(
    recs: list[DamperRecordData],
    current: float,
    kind: str = "eq11",
    warm: DamperFit | None = None,
    base: DamperFit | None = None,
    folds: list[dict[str, float]] | None = None,
    **fit_options,
) -> dict[str, float]:
    """NRMSE of each record predicted by the class fitted to the others [-].

    ``warm``: the class's fit to all of ``recs``; each refit starts from its
    optimum (``fit_damper(warm=)``): Eq. (11)'s instead of the global search,
    another class's beside its standard starts, which come from Eq. (11)'s refit,
    itself started from ``base`` (Eq. 11's fit to all of ``recs``) when given.
    benchmarks/leave_one_out.py measures the scores against refits from scratch.
    ``folds``: when given, each refit's parameter values are appended to it.
    """
    out = {}
    for j, rec in enumerate(recs):
        sub = recs[:j] + recs[j + 1 :]
        start = None
        if kind != "eq11" and base is not None:
            start = fit_damper(sub, current, "eq11", warm=base, **fit_options)
        fit = fit_damper(sub, current, kind, start=start, warm=warm, **fit_options)
        out[rec.name] = nrmse(fit.predict(rec), rec.force)
        if folds is not None:
            folds.append(fit.values)
    return out


def _fit_level(args) -> dict[str, DamperFit]:
    """Every requested class at one level: fit, leave-one-out, held-out NRMSE."""
    level, train, test, kinds, options = args
    base = fit_damper(train, level, "eq11", **options)
    out = {}
    for kind in kinds:
        opts = {k: v for k, v in options.items() if kind == "eq11" or k != "free_n"}
        # eq11play starts from eq11tanh's optimum: the one fitted just before, if any
        tanh = {"tanh": out["eq11tanh"]} if kind == "eq11play" and "eq11tanh" in out else {}
        fit = base if kind == "eq11" else fit_damper(train, level, kind, start=base, **opts, **tanh)
        loo, folds = {}, []
        if len(train) >= 2:
            loo = leave_one_out(train, level, kind, warm=fit, base=base, folds=folds, **opts)
        held = {r.name: nrmse(fit.predict(r), r.force) for r in test}
        # a load cell's offset may differ from file to file: not judged by the cases
        fit = with_case_stderr(fit, folds, f"{level:g} {options['unit']}: ", ("force_offset",))
        out[kind] = dc.replace(fit, holdout_nrmse=loo, heldout_nrmse=held)
    return out


def _agreement(
    groups: dict[float, list[DamperRecordData]], candidates: dict[float, dict[str, DamperFit]]
) -> dict[float, dict[str, RecordAgreement]]:
    """Per level, :func:`record_agreement` past :func:`saturated_travel`."""
    out = {}
    for level, fits in candidates.items():
        if a := record_agreement(groups[level], saturated_travel(fits.values())):
            out[level] = a
    return out


FADE_WARN = 0.025
"""Change of a record's force over its periods (:func:`force_fade`) beyond which the
damper is reported as not in a steady state [-]. The twin's records: at most 0.2 %
(noise); the UTFSM records at 0.25-1 A: -0.7 to +2.3 %, at 0 A -3.0 to -7.3 % in 2-5 s
(the first level of each file, the damper having rested before it)."""


def _fades(groups: dict[float, list[DamperRecordData]]) -> dict[float, dict[str, float]]:
    """Per level, :func:`force_fade` of each steady-sine record."""
    out: dict[float, dict[str, float]] = {}
    for level, recs in groups.items():
        for r in recs:
            if (d := force_fade(r.v, r.force, r.period)) is not None:
                out.setdefault(level, {})[r.name] = d
    return out


def fade_warning(level: float, unit: str, fades: dict[str, float]) -> str | None:
    """A warning naming the records of one level whose force changes by more than
    :data:`FADE_WARN` over their periods, else None."""
    bad = {k: d for k, d in fades.items() if abs(d) > FADE_WARN}
    if not bad:
        return None
    parts = ", ".join(f"{k} {100 * d:+.1f} %" for k, d in sorted(bad.items()))
    return (
        f"{level:g} {unit}: the force at peak speed changes over the record's periods "
        f"({parts}, first to last): the damper was not in a steady state (its fluid "
        "warming, or settling after rest), which no model of the piston's motion follows; "
        "records taken at other times may differ by more (run the damper in before a test)"
    )


def saturated_travel(fits) -> float:
    """Travel after a reversal past which the hysteretic state counts as saturated [m]:
    :data:`SATURATED_TRAVEL` times the longest yield displacement of ``fits`` (the classes
    fitted at one level), as identify and predict both compare records."""
    return SATURATED_TRAVEL * max(f.parameters["yield_displacement"].value for f in fits)


def _reversal_rates(jobs) -> tuple[dict[str, float], str | None]:
    """Per training case, the median acceleration at its reversals [m/s^2]; and a warning
    when all of them reverse within :data:`RATE_SPREAD` of one another."""
    per: dict[str, list[np.ndarray]] = {}
    for job in jobs:
        for r in job[1]:
            per.setdefault(r.name, []).append(reversal_accelerations(r.v, r.dt))
    acc = {k: np.concatenate(v) for k, v in per.items()}
    acc = {k: a for k, a in acc.items() if a.size}
    med = {k: float(np.median(a)) for k, a in acc.items()}
    if len(acc) < 2:
        return med, None
    lo = min(float(np.percentile(a, 10)) for a in acc.values())
    hi = max(float(np.percentile(a, 90)) for a in acc.values())
    if not (lo > 0 and hi / lo < RATE_SPREAD):
        return med, None
    cases = ", ".join(f"{k} {a:.2g}" for k, a in sorted(med.items()))
    return med, (
        f"the damper cases reverse at about one acceleration ({lo:.2g}-{hi:.2g} m/s^2: "
        f"{cases}): how the force at a reversal depends on its rate is not identifiable "
        "from them, nor tested by leave-one-out; add a case at another omega^2 x "
        "amplitude (a test reversing much faster or slower may be predicted worse)"
    )


def disagreement_warning(
    level: float,
    unit: str,
    agree: dict[str, RecordAgreement],
    temperatures: dict[str, float] | None = None,
) -> str | None:
    """A warning naming the records of one level whose agreement floor exceeds
    :data:`DISAGREE_NRMSE`, else None; with the records' ``temperatures`` [°C] where
    their tests recorded one."""
    bad = {k: a for k, a in agree.items() if a.floor_nrmse > DISAGREE_NRMSE}
    if not bad:
        return None
    parts = ", ".join(
        f"{k} {abs(a.relative_bias):.0%} {'more' if a.relative_bias > 0 else 'less'} force"
        f" than the others there ({a.floor_nrmse:.1%} NRMSE from that alone)"
        for k, a in bad.items()
    )
    if temperatures:
        why = (
            "temperatures "
            + ", ".join(
                f"{k} {t:.1f} °C" for k, t in sorted(temperatures.items(), key=lambda kv: kv[1])
            )
            + "; the session or the level may differ too"
        )
    else:
        why = "the fluid's temperature, the session or the level may differ"
    return (
        f"{level:g} {unit}: the records disagree where every model class gives the same "
        f"force (past the reversals, at the same piston velocity): {parts}; no model of "
        f"the piston's motion predicts them from the others better than that ({why})"
    )


def comparable_bic(fits: dict[str, DamperFit]) -> dict[str, float]:
    """BIC of each class at one level over one effective sample count, the least of
    theirs: n_eff (from each fit's residual autocorrelation) describes the data, and
    a BIC over each fit's own n_eff differs between classes by n_eff ln(chi2 / n)
    terms far larger than the fits' differences (a 1 % change of n_eff moved it by
    hundreds on one 2700-sample record)."""
    n_eff = max(min(f.n_eff for f in fits.values()), 1.0)
    return {
        k: n_eff * math.log(max(f.chi2, 1e-300) / f.n) + f.nvarys * math.log(n_eff)
        for k, f in fits.items()
    }


def _choose(candidates: dict[float, dict[str, DamperFit]], kinds) -> tuple[str, dict, str]:
    """The class with the lowest mean leave-one-out NRMSE; within :data:`TIE_NRMSE`
    of it, the simplest. Without leave-one-out (one training record): the lowest mean
    BIC over levels (:func:`comparable_bic`), within 2 of it the simplest. Returns the
    class, every class's score and what the scores are."""
    loo = all(c[k].holdout_nrmse for c in candidates.values() for k in kinds)
    bics = [comparable_bic({k: c[k] for k in kinds}) for c in candidates.values()]
    scores = {}
    for k in kinds:
        if loo:
            scores[k] = float(
                np.mean([v for c in candidates.values() for v in c[k].holdout_nrmse.values()])
            )
        else:
            scores[k] = float(np.mean([b[k] for b in bics]))
    best = min(scores.values())
    tie = TIE_NRMSE if loo else 2.0  # BIC: a difference under 2 is no evidence
    chosen = next(k for k in kinds if scores[k] <= best + tie)
    return chosen, scores, "leave-one-out NRMSE" if loo else "BIC"


def _history_class(kind, train, test, levels, offset, unit, done) -> DamperFit:
    """One class fitted to level histories: joint fit, leave-one-case-out, held-out."""
    opts = {"offset": offset, "unit": unit}
    start = {} if kind == "eq11" else {"start": done["eq11"]}
    tanh = {"tanh": done["eq11tanh"]} if kind == "eq11play" and "eq11tanh" in done else {}
    fit = fit_level_history(train, kind, levels, **opts, **start, **tanh)
    cases = sorted({r.name for r in train})
    loo = {}
    for case in cases if len(cases) >= 2 else ():
        sub = [r for r in train if r.name != case]
        refit = fit_level_history(sub, kind, levels, **opts, warm=fit)
        out = [r for r in train if r.name == case]
        loo[case] = nrmse(
            np.concatenate([model_force(refit.model, r) for r in out]),
            np.concatenate([r.force for r in out]),
        )
    held = {r.name: nrmse(model_force(fit.model, r), r.force) for r in test}
    return dc.replace(fit, holdout_nrmse=loo, heldout_nrmse=held)


def _history_job(args) -> DamperFit:
    return _history_class(*args)


def _identify_history(
    store,
    history,
    kinds,
    model,
    holdout,
    offset,
    unit,
    warnings,
    command,
    read,
    t0,
    progress,
    workers,
) -> DamperIdentification:
    """:func:`identify_damper` of a store whose damper records all switch level: each
    class fitted at the two levels at once with the field's lag
    (:func:`~vscreen.identification.level_fit.fit_level_history`)."""
    levels = history_range(store)
    train = [r for r in history if r.name not in holdout]
    test = [r for r in history if r.name in holdout]
    if not train:
        raise StoreError(f"{store}: --holdout leaves no record to fit")
    rates, w = _reversal_rates([(None, train)])
    if w:
        warnings.append(w)
    joint: dict[str, DamperFit] = {}
    if progress:
        progress(0, len(kinds))
    # Eq. (11) first: the other classes start from it, eq11play from eq11tanh; the
    # classes of a stage in parallel (each worker's BLAS on one thread, workers.py)
    stages = [["eq11"], ["eq11tanh", "spencer"], ["eq11play"]]
    n_workers = min(workers or usable_cpus(), 2)
    with process_pool(n_workers) if n_workers > 1 else contextlib.nullcontext() as pool:
        run = pool.map if pool else map
        for stage in stages:
            todo = [k for k in stage if k in kinds]
            if stage == ["eq11"] and not todo:
                joint["eq11"] = fit_level_history(train, levels=levels, offset=offset, unit=unit)
                continue
            jobs = [(k, train, test, levels, offset, unit, dict(joint)) for k in todo]
            for kind, fit in zip(todo, run(_history_job, jobs), strict=True):
                joint[kind] = fit
                if progress:
                    progress(sum(k in joint for k in kinds), len(kinds))
    joint = {k: joint[k] for k in kinds}
    candidates: dict[float, dict[str, DamperFit]] = {}
    for kind, fit in joint.items():
        for f in split_levels(fit):
            candidates.setdefault(f.current_a, {})[kind] = f
    result = _identification(store, candidates, kinds, model, unit, warnings, t0, rates)
    _write_damper(store, result, command, {result.fits[0].current_a: train}, read)
    return result


def _identification(
    store, candidates, kinds, model, unit, warnings, t0, rates, agreement=None, fades=None
) -> DamperIdentification:
    """The record of the class chosen among ``candidates`` (per level, per class): the
    fits' warnings and, with ``agreement``, the records' disagreements added to
    ``warnings``. Fitted to level histories (a ``level_lag`` parameter): one joint fit at
    two levels, no polynomial in level."""
    chosen, scores, score = _choose(candidates, kinds) if len(kinds) > 1 else (kinds[0], {}, "")
    fits = [c[chosen] for c in candidates.values()]
    warnings = [*warnings, *(w for f in fits for w in f.warnings)]
    agreement = agreement or {}
    temps = record_temperatures(store) if agreement else {}
    fades = fades or {}
    warnings += filter(None, (fade_warning(k, unit, d) for k, d in fades.items()))
    warnings += filter(
        None, (disagreement_warning(k, unit, a, temps.get(k)) for k, a in agreement.items())
    )
    lag = fits[0].values.get("level_lag")
    return DamperIdentification(
        store=store,
        fits=tuple(fits),
        holdout={f.current_a: f.holdout_nrmse for f in fits if f.holdout_nrmse},
        current_model=current_model(fits) if len(fits) >= 3 and lag is None else None,
        warnings=tuple(warnings),
        seconds=time.perf_counter() - t0,
        model_class=chosen,
        requested=model,
        level_unit=unit,
        heldout={f.current_a: f.heldout_nrmse for f in fits if f.heldout_nrmse},
        candidates=candidates,
        scores=scores,
        score=score,
        reversal_acceleration=rates,
        agreement=agreement,
        force_fade=fades,
        level_lag_s=lag,
        level_lag_down_s=fits[0].values.get("level_lag_down"),
    )


def identify_damper(
    store: str | Path = "campaign.h5",
    free_n: bool = False,
    offset: bool = True,
    command: str = "",
    progress=None,
    model: str = "eq11",
    holdout: tuple[str, ...] = (),
    workers: int | None = None,
) -> DamperIdentification:
    """Fit the damper model family per control level of a campaign store; write and
    return the result.

    Parameters
    ----------
    store : campaign store from ``vscreen ingest``
    free_n : fit Eq. (11)'s exponent n too (and carry it into the level-dependent model)
    offset : fit a constant force offset per level
    model : ``eq11`` (the paper's), ``eq11tanh``, ``spencer``, ``eq11play``, or ``auto``:
        every class (:data:`AUTO_NEEDS_RATES` only when the cases reverse at different
        rates), the one with the lowest leave-one-record-out NRMSE chosen (ties to the
        simpler)
    holdout : damper cases (a test's ``case``, by default its name) left out of every
        fit and predicted (NRMSE)
    workers : processes for the levels (default: the CPUs this process may use, at most the levels)
    progress : optional callable(done, total), once per level
    """
    store = Path(store)
    t0 = time.perf_counter()
    read = read_state(store)
    groups, history, unit = read_damper_store(store)
    kinds = tuple(MODEL_CLASSES) if model == "auto" else (model,)
    if model != "auto" and model not in MODEL_CLASSES:
        raise StoreError(f"--model {model!r}: expected auto or one of {', '.join(MODEL_CLASSES)}")
    names = {r.name for recs in [*groups.values(), history] for r in recs}
    unknown = [h for h in holdout if h not in names]
    if unknown:
        raise StoreError(
            f"{store}: --holdout {', '.join(unknown)}: no such damper case (the store has "
            f"{', '.join(sorted(names))})"
        )
    options = {"free_n": free_n, "offset": offset, "unit": unit}
    jobs, warnings = [], input_warnings(store)
    if w := sessions_warning(record_days(store)):
        warnings.append(w)
    if history and not groups:
        if free_n:
            warnings.append("--free-n: not for records whose level switches; fitted with n = 2")
        return _identify_history(
            store, history, kinds, model, holdout, offset, unit, warnings, command, read, t0,
            progress, workers,
        )  # fmt: skip
    if history:
        warnings.append(
            f"{len(history)} damper records whose level switches ("
            f"{', '.join(sorted({r.name for r in history}))}) are not fitted: the fit is per "
            "level, of the records at one level; vscreen predict predicts them"
        )
    for level, recs in groups.items():
        train = [r for r in recs if r.name not in holdout]
        if not train:
            warnings.append(f"{level:g} {unit}: every record is held out; level not identified")
            continue
        jobs.append((level, train, [r for r in recs if r.name in holdout], kinds, options))
    if not jobs:
        raise StoreError(f"{store}: --holdout leaves no record to fit at any level")
    rates, w = _reversal_rates(jobs)
    if w:
        warnings.append(w)
        if model == "auto":
            kinds = tuple(k for k in kinds if k not in AUTO_NEEDS_RATES)
            jobs = [(*job[:3], kinds, job[4]) for job in jobs]
            warnings.append(
                f"auto left out {', '.join(AUTO_NEEDS_RATES)}: at one reversal rate "
                "leave-one-out cannot test its play (a fixed travel is then a fixed time); "
                "fit it by name (--model eq11play) and test it on a case at another rate"
            )
    if progress:
        progress(0, len(jobs))
    candidates = {}
    n_workers = min(workers or usable_cpus(), len(jobs))
    with process_pool(n_workers) if n_workers > 1 else contextlib.nullcontext() as pool:
        results = (pool.map if pool else map)(_fit_level, jobs)
        for k, (job, res) in enumerate(zip(jobs, results, strict=True)):
            candidates[job[0]] = res
            if progress:
                progress(k + 1, len(jobs))
    agreement = _agreement(groups, candidates)
    result = _identification(
        store, candidates, kinds, model, unit, warnings, t0, rates, agreement, _fades(groups)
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


def read_screen_runs(store: Path) -> dict[str, tuple]:
    """Each screen run's (time, averaged a_x, a_z, sensors, nominal window, declared
    motor switch times, sample rate [Hz]) from a store.

    ``sensors`` is ``[(l, h, x, z, impulsive event times), ...]`` as
    :func:`fit_screen` takes it; keys are the runs' HDF5 names.
    """
    runs = {}
    with open_campaign(store) as h5:
        if "screen_runs" not in h5 or not len(h5["screen_runs"]):
            raise StoreError(f"{store}: the store holds no screen runs to identify")
        for name, g in h5["screen_runs"].items():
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
                round(float(g.attrs["sample_rate_hz"]), 6),  # 1/median step: 500.00000000006
            )
    return runs


def _values(parameters: dict[str, FitParameter]) -> dict[str, float]:
    """The fitted values of a fit's (or a combination's) parameters."""
    return {k: p.value for k, p in parameters.items()}


def _others(fits: dict[str, ScreenFit], name: str) -> dict[str, float]:
    """The combined values of every run's fit but ``name``'s."""
    combined, _ = combine_runs({n: f for n, f in fits.items() if n != name})
    return _values(combined)


def _apart(a: ScreenFit, b: ScreenFit) -> dict[str, float]:
    """How far apart two runs' fits are in each parameter, in combined standard errors."""
    out = {}
    for k, p in a.parameters.items():
        q = b.parameters[k]
        d, se = abs(p.value - q.value), math.hypot(p.stderr, q.stderr)
        out[k] = d / se if se > 0 else (math.inf if d > 0 else 0.0)
    return out


def _disagree(a: ScreenFit, b: ScreenFit) -> bool:
    """Two runs' fits in different minima: a parameter more than
    :data:`DISAGREE_SE` combined standard errors apart."""
    return any(v > DISAGREE_SE for v in _apart(a, b).values())


REFIT_ROUNDS = 2
"""Rounds of refits of runs in different minima (:func:`_fit_runs`): the second
offers the solutions the first found."""

DISAGREE_SE = 3.0
"""Runs of one screen whose values lie this many combined standard errors apart in
a parameter ended in different minima; each is then refitted from the other's [-]."""


def _still_disagree(fits: dict[str, ScreenFit]) -> list[str]:
    """A warning for each pair of runs whose fits still disagree (:func:`_disagree`)
    after the refits: naming the parameter furthest apart, in combined standard errors."""
    out = []
    names = list(fits)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            if not _disagree(fits[a], fits[b]):
                continue
            pa, pb = fits[a].parameters, fits[b].parameters
            apart = _apart(fits[a], fits[b])
            k = max(apart, key=apart.__getitem__)
            out.append(
                f"runs {h5_name(a)} and {h5_name(b)} disagree on {k} ({pa[k].value:.4g} and "
                f"{pb[k].value:.4g} {pa[k].unit}, {apart[k]:.1f} combined standard errors apart) "
                "after refitting each from the other: one may have ended in another minimum of "
                "its envelope match; the combined standard error includes their scatter"
            )
    return out


class UnfittableRun(StoreError):
    """A screen run the fit cannot use (``why``: which, and what it lacks)."""

    def __init__(self, store: Path, why: str):
        super().__init__(f"{store}: {why}")
        self.why = why


def _starts(params: ModelParams) -> tuple[ModelParams | None, str | None]:
    """A second start for each run's first fit beside ``params`` (None: none), and
    the warning's name for it where it wins (None: no warning).

    Beside a start of Table 1's suspension (the default), :func:`table1_suspension`
    on this machine: Table 1's damping ratios rather than its coefficients, where
    they differ (not on Table 1's machine). Each wins on some screens: the ratios
    on screen G (600 kg: from the coefficients every run ended elsewhere), the
    coefficients on screen E seed 31 (from the ratios every run ended at c_xs
    -24 %, from the coefficients -3.6 %). Beside a start given otherwise (a
    parameter file's), the same.
    """
    similar = table1_suspension(params)
    table1_values = {k: fitted_value(ModelParams(), k) for k in FITTED}
    if all(fitted_value(params, k) == v for k, v in table1_values.items()):
        return (None if similar == params else similar), None
    return similar, "Table 1's suspension (its damping ratios on this machine)"


def _fit_runs(
    store: Path, params: ModelParams, runs_data: dict, progress
) -> tuple[dict[str, ScreenFit], dict[str, str]]:
    """Fit the runs, then refit each from the others; returns the fits and, of several
    runs, those that cannot be fitted (no run-down, or too short a nominal phase
    before it) with why.

    One run after the other: each fit spreads its Jacobian's replays over the
    local cores (threads), which keeps every core busy whatever the number of
    runs (three runs in processes on two cores left one idle half the time).

    The damping parameters of one run can stall in a local minimum of its
    envelope match (screen A of benchmarks/screens from 30 % below: c_xs -13 %
    with a 2 % standard error, where the other runs found the truth). Runs of one
    screen share its parameters, so with two runs or more each is first fitted
    coarsely (``fit_screen(coarse=True)``: it only has to find its basin), then
    refitted in full from the combination of the others (:func:`combine_runs`).
    Where that refit ends above the objective of the run's own coarse fit, the
    run's own basin is the better one and the coarse fit is finished from there;
    where it ends more than 1 % below, a warning says the run's result came from the
    others' start (the coarse search stops early, so its own basin, finished, may be
    the same one: on screen B of benchmarks/screens, two of three runs).

    Beside the given start, a second (:func:`_starts`: Table 1's damping ratios on
    this machine): each run's first fit is made from both, and the lower objective
    (by more than 1 %) goes on, with a warning where it beat a parameter file's.
    Every run of screen E from 1.3 x its truth ended in one wrong minimum.

    Last, runs whose values disagree (:func:`_disagree`) are each refitted from the
    other's, the lower objective kept, with a warning where the other's won; then
    from what those refits found (:data:`REFIT_ROUNDS`).
    """
    names = list(runs_data)
    several = len(names) > 1
    second, second_name = _starts(params)
    total = len(names) * (2 if several else 1) + (len(names) if second is not None else 0)
    done = 0
    if progress:
        progress(0, total)

    def fit(name: str, start: ModelParams, **kw) -> ScreenFit:
        nonlocal done
        *data, fs = runs_data[name]
        try:  # replayed at the run's own rate (a logger unlike Table 1's 1 kHz)
            # an estimated switch-off's bias is measured again once, on each run's
            # final fit (rebiased)
            out = fit_screen(at_sample_rate(start, fs), *data, **{"rebias": False, **kw})
        except ValueError as exc:
            why = f"run {h5_name(name)}: {exc} (needs a nominal phase and the run-down)"
            raise UnfittableRun(store, why) from None
        done += 1
        if progress:
            progress(done, total)
        return out

    notes: dict[str, tuple[str, ...]] = {}  # which start won
    refit_notes: dict[str, tuple[str, ...]] = {}  # what the latest refit came from
    spare: dict[str, ScreenFit] = {}  # each run's coarse fit from the start that lost

    def rebiased(name: str, f: ScreenFit) -> ScreenFit:
        def refit(start: ModelParams, **kw) -> ScreenFit:
            nonlocal total  # known only once the bias is measured again
            total += 1
            return fit(name, start, **kw)

        return rebias_switch_off(f, *runs_data[name][:-1], refit=refit)

    def either_start(name: str, coarse: bool = False) -> ScreenFit:
        # a start far from the screen (a parameter file's, 30 % off) can lead every
        # run into one wrong minimum (screen E from 1.3 x truth: objective 17.5
        # against 9.9, c_xs +43 %); a second start is tried beside it (_starts)
        given = fit(name, params, coarse=coarse)
        if second is None:
            return given
        other = fit(name, second, coarse=coarse)
        won = given if other.cost >= given.cost * (1 - 0.01) else other
        spare[name] = other if won is given else given
        if won is other and second_name:
            notes[name] = (
                f"fitted from {second_name} as a start: from the given one its fit "
                f"ended {100 * (given.cost / other.cost - 1):.0f} % above it",
            )
        return won

    def noted(fits: dict[str, ScreenFit]) -> dict[str, ScreenFit]:
        # each run's final fit, its switch-off's bias measured again, with the notes
        return {
            n: dc.replace(f, warnings=f.warnings + notes.get(n, ()) + refit_notes.get(n, ()))
            for n, f in ((n, rebiased(n, f)) for n, f in fits.items())
        }

    if not several:
        return noted({name: either_start(name) for name in names}), {}
    first, skipped = {}, {}

    def motor(name: str):
        # A refit reuses the run's motor-only fit where the manifest declares its
        # switch times. Where it does not, the estimates' bias is measured on the
        # model's replay, so they are only as good as the suspension replayed:
        # screen E's run 3 (seed 77, from 0.7 x truth) kept a switch-off 2.5 ms early
        # from its start and every refit of it stalled at objective 15.4 (c_xs -28
        # %); redone from run 1's values the motor-only fit gave 0.05 ms, the fit 9.91.
        return first[name].motor if None not in runs_data[name][5] else None

    for n in names:
        try:
            first[n] = either_start(n, coarse=True)
        except UnfittableRun as exc:
            # a log stopped before the switch-off has no run-down to fit: the other
            # runs identify the screen
            skipped[n] = exc.why
            total -= 3 if second is not None else 2
    if not first:
        raise StoreError(f"{store}: no screen run can be fitted: {'; '.join(skipped.values())}")
    if len(first) == 1:  # no others to refit it from: fitted in full
        (n,) = first
        total += second is not None
        return noted({n: either_start(n)}), skipped
    fits = {}
    for n in first:
        refit = fit(n, with_fitted(params, _others(first, n)), restart=True, motor=motor(n))
        if refit.cost <= first[n].cost:
            gain = 1.0 - refit.cost / first[n].cost
            # the coarse search stops early: a lower cost here may be its own basin
            # finished, or another one (screen B: two of three runs were the former)
            note = (
                f"fitted from the other runs' values, which end {100 * gain:.1f} % below "
                "its own coarse search's objective: not an independent check of them"
            )
            fits[n], refit_notes[n] = refit, ((note,) if gain > 0.01 else ())
        else:
            total += 1
            own = with_fitted(params, _values(first[n].parameters))
            fits[n] = fit(n, own, restart=True, motor=motor(n))
    # Runs of one screen share its parameters: where two runs' fits disagree, one of
    # them (or both) ended in another minimum of its envelope match (screen E, seed
    # 31, from Table 1: two runs at c_xs -26 %, objectives 14.8 and 15.1, one at -4 %,
    # 9.9). Each run is refitted from every distinct solution it disagrees with, and
    # keeps the lower objective. With two starts, the coarse fits from the one that
    # lost are such solutions too (screen E from 0.7 x its truth: every run in the
    # minimum at c_xs -25 %, objective 15, which Table 1's start avoids).
    # A run that leaves its minimum this way is offered to the others once more
    # (E, seed 77, from 0.7 x: runs 1 and 2 found the truth's basin from run 1's
    # other start, run 3 had only been offered their values from before: c_xs -25 %).
    solutions = [(f"run {h5_name(m)}'s values", f) for m, f in fits.items()]
    solutions += [(f"run {h5_name(m)}'s fit from the other start", f) for m, f in spare.items()]
    for _ in range(REFIT_ROUNDS):
        moved = {}
        for n in list(fits):
            tried: list[ScreenFit] = []
            for source, other in solutions:
                own = fits[n]
                if (
                    other is own
                    or not _disagree(own, other)
                    or any(not _disagree(other, t) for t in tried)
                ):
                    continue
                tried.append(other)
                total += 1
                start = with_fitted(params, _values(other.parameters))
                trial = fit(n, start, restart=True, motor=motor(n))
                if trial.cost < own.cost * (1 - 0.01):
                    note = (
                        f"refitted from {source}, which end "
                        f"{100 * (1 - trial.cost / own.cost):.0f} % below its own fit's "
                        "objective (another minimum)"
                    )
                    fits[n] = moved[n] = trial
                    refit_notes[n] = (note,)
        if not moved:
            break
        solutions = [(f"run {h5_name(m)}'s refitted values", f) for m, f in moved.items()]
    return noted(fits), skipped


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
    runs_data = read_screen_runs(store)
    fits, skipped = _fit_runs(store, params, runs_data, progress)
    runs_data = {n: d for n, d in runs_data.items() if n not in skipped}
    warnings = input_warnings(store)
    warnings += [
        f"{why}: not used; the screen is identified from {', '.join(map(h5_name, fits))}"
        for why in skipped.values()
    ]
    warnings += [f"run {h5_name(n)}: {w}" for n, f in fits.items() for w in f.warnings]
    warnings += _still_disagree(fits)
    combined, cw = combine_runs(fits)
    sensors = next(iter(runs_data.values()))[3]
    identified = with_fitted(at_sensors(params, sensors), _values(combined))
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
