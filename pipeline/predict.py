"""The ``predict`` stage: a damper model identified in one campaign, applied to another.

``vscreen predict --target damper --model MODEL_STORE --store TEST_STORE``
takes the damper model that ``vscreen identify --target damper`` stored in
MODEL_STORE (any class of the family), evaluates it at each damper record's
control level of TEST_STORE without refitting — through the level-dependent
form when the model was identified at three levels or more, else at the
identified level itself — and reports the NRMSE and the error of the peak
force of each record. A level outside the identified range is held at the
nearest end of it, with a warning per record: nothing is extrapolated in
silence. Where MODEL_STORE still holds the records the model was fitted to,
each test record at an identified level is compared with those of its level
where every model class gives the same force (:func:`~vscreen.identification.
agreement.record_agreement`): its agreement floor, the NRMSE that a difference
there adds alone, with a warning above 5 %. A record that reverses much faster or
slower than the cases the model was fitted to, or moves faster than they did, is
predicted with a warning that says so. A record whose level switches during it
(``segmentation = "level_history"``) is predicted along its commanded level
(:mod:`vscreen.model.levels`), with the field's lag the model was identified with, or
the one given (``--level-lag-ms``), or none, said so. Results and the predicted forces go to
``prediction/damper`` of TEST_STORE (rewritten atomically).
"""

from __future__ import annotations

import dataclasses as dc
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from vscreen.identification.agreement import (
    force_fade,
    record_agreement,
    reversal_accelerations,
)
from vscreen.identification.bw_fit import DamperFit, DamperRecordData, model_at_level, model_force
from vscreen.identification.fitrecord import nrmse
from vscreen.model.dampers import DamperModel
from vscreen.model.levels import LevelDependentModel
from vscreen.model.records import JsonRecord
from vscreen.pipeline.h5store import (
    StoreError,
    h5_key,
    input_warnings,
    open_campaign,
    read_record,
    read_state,
    rewrite_group,
    store_state,
    write_dataset,
)
from vscreen.pipeline.identify import (
    RATE_SPREAD,
    DamperIdentification,
    disagreement_warning,
    fade_warning,
    read_damper_records,
    read_damper_store,
    record_temperatures,
    saturated_travel,
)

__all__ = ["DamperPrediction", "PredictedRecord", "predict_damper"]

LEVEL_MATCH = 1e-6
"""Levels closer than this are the same level [A or V]."""


@dataclass(frozen=True)
class PredictedRecord(JsonRecord):
    """One damper record of the test store, predicted by the model."""

    name: str
    current_a: float | None
    """The record's level when the control is a current [A]; None for a voltage."""
    level: float
    level_unit: str
    nrmse: float
    """RMS(pred - meas) / RMS(meas - mean(meas)) over the record's window [-]."""
    peak_force_error_n: float
    """Predicted minus measured peak force, each half its 0.5-99.5 percentile range [N]."""
    n_samples: int
    agreement_floor: float | None = None
    """NRMSE that the record's difference from the records the model was fitted to at its
    level adds alone, where every class gives the same force [-]; None when its level
    was not identified or those records are not in the model store."""
    reversal_acceleration: float | None = None
    """Median piston acceleration at the record's reversals [m/s^2] (omega^2 times the
    amplitude for a sine); None without a reversal."""
    peak_speed: float = math.nan
    """Largest piston speed of the record [m/s]."""
    level_range: tuple[float, float] | None = None
    """A record whose level switches: the 1st and 99th percentiles of its commanded level
    [level unit] (``level`` is then NaN)."""
    force_fade: float | None = None
    """A steady sine's change of force from its first period to its last, relative to
    its mean (:func:`force_fade`) [-]; None for other records and short ones."""


@dataclass(frozen=True)
class DamperPrediction(JsonRecord):
    """What ``vscreen predict --target damper`` did (``prediction/damper`` of the test store)."""

    store: Path
    model: dict[str, str | float]
    """``class`` (the model's) and ``store`` (where it was identified); with records whose
    level switches, the field's lag ``level_lag_s`` [s] (rising) and
    ``level_lag_down_s`` [s] (decaying) and where they came from, ``level_lag``
    (identified, given or none; a given lag is one both ways)."""
    records: tuple[PredictedRecord, ...]
    worst_nrmse: float
    warnings: tuple[str, ...]
    seconds: float
    target: str = "damper"
    identified_levels: tuple[float, ...] = field(default=())
    """The levels the model was identified at [level unit]."""


def _peak(f: np.ndarray) -> float:
    lo, hi = np.percentile(f, [0.5, 99.5])
    return 0.5 * float(hi - lo)


def prediction_is_stale(h5: h5py.File) -> str:
    """A warning when the model store a test store's prediction came from has been
    identified again since ('' when not, or when it is not where it was)."""
    g = h5.get("prediction/damper")
    if g is None or "model_state" not in g.attrs:
        return ""
    model_store = Path(str(g.attrs["model_store_path"]))
    try:
        with open_campaign(model_store) as m:
            now = store_state(m, ["identification/damper"])["identification/damper"]
    except (StoreError, OSError):
        return ""  # moved, deleted or damaged: nothing to compare with
    if now == g.attrs["model_state"]:
        return ""
    return (
        f"the damper model of {model_store} has changed since this prediction was made "
        f"(identified again, or its store ingested again): run vscreen predict --target damper "
        f"--model {model_store} --store {h5.filename} again"
    )


def model_for_level(ident: DamperIdentification, level: float) -> tuple[DamperModel, float]:
    """The identified model at ``level`` (within the identified range) and its force offset [N]."""
    if (joint := ident.level_dependent()) is not None:
        return joint.at(level), float(joint.offset(np.array([level]))[0])
    fits: tuple[DamperFit, ...] = ident.fits
    levels = np.array([f.current_a for f in fits])
    offset = float(np.interp(level, levels, [f.force_offset_n for f in fits]))
    same = np.flatnonzero(np.abs(levels - level) < LEVEL_MATCH)
    if same.size:
        return fits[int(same[0])].model, offset
    if ident.current_model:
        return model_at_level(ident.model_class, ident.current_model, level), offset
    return fits[int(np.argmin(np.abs(levels - level)))].model, offset


GRID_LEVELS = 41
"""Levels the level-dependent form of a model fitted at constant levels is evaluated at,
for a record whose level switches (interpolated between them) [-]."""


def history_model(ident: DamperIdentification) -> LevelDependentModel:
    """The identified model for a record whose level switches: the joint model of a
    level-history fit, or the model at a grid of levels over the identified range
    (:data:`GRID_LEVELS`; the fits themselves without a level-dependent form), no lag."""
    if (joint := ident.level_dependent()) is not None:
        return joint
    levels = [f.current_a for f in ident.fits]
    if ident.current_model:
        levels = np.linspace(min(levels), max(levels), GRID_LEVELS).tolist()
    pairs = [model_for_level(ident, lv) for lv in levels]
    return LevelDependentModel(
        levels=tuple(levels),
        models=tuple(m for m, _ in pairs),
        offsets=tuple(o for _, o in pairs),
    )


def _training_records(model_store: Path) -> dict[float, list[DamperRecordData]]:
    """The damper records of the model's own store, by level (none if it holds none)."""
    try:
        return read_damper_records(model_store)
    except StoreError:
        return {}


def _fitted_at(
    level: float, train: dict[float, list[DamperRecordData]], ident: DamperIdentification
) -> tuple[DamperFit | None, list[DamperRecordData]]:
    """The fit at ``level`` and the model store's records it was fitted to (not its
    ``--holdout`` ones); (None, []) where the level was not identified or its records
    are not in the store."""
    same = [k for k in train if abs(k - level) < LEVEL_MATCH]
    fit = next((f for f in ident.fits if abs(f.current_a - level) < LEVEL_MATCH), None)
    if not same or fit is None:
        return None, []
    return fit, [r for r in train[same[0]] if r.name in fit.record_nrmse]


def _floor(
    rec: DamperRecordData,
    level: float,
    unit: str,
    train: dict[float, list[DamperRecordData]],
    ident: DamperIdentification,
    temperatures: tuple[float | None, dict[float, dict[str, float]]] = (None, {}),
) -> tuple[float | None, str | None]:
    """The record's agreement floor against the records the model was fitted to at its
    level, compared as identify compares them, and a warning when it exceeds the identify
    stage's threshold; ``temperatures``, the record's [°C] and the model store's
    (:func:`record_temperatures`), go into the warning where the record has one."""
    fit, fitted = _fitted_at(level, train, ident)
    if fit is None:
        return None, None
    own, by_level = temperatures
    temps = None
    if own is not None:
        near = (t for k, t in by_level.items() if abs(k - fit.current_a) < LEVEL_MATCH)
        others = next(near, {})
        temps = {r.name: others[r.name] for r in fitted if r.name in others}
        temps[rec.name] = own
    test = dc.replace(rec, name=f"{rec.name} (predicted)")
    tried = ident.candidates.get(fit.current_a) or {fit.model_class: fit}
    a = record_agreement([*fitted, test], saturated_travel(tried.values())).get(test.name)
    if a is None:
        return None, None
    return a.floor_nrmse, disagreement_warning(level, unit, {rec.name: a}, temps)


FASTER = 1.1
"""A test record faster than this times the fastest record the model was fitted to at
its level is predicted beyond the velocities it was identified on [-]."""


def _rate_warnings(rates: dict[str, list[tuple[float, float]]], unit: str, fitted) -> list[str]:
    """One warning per test case whose reversals (median acceleration per level, ``rates``)
    lie beyond :data:`RATE_SPREAD` of the training cases' (``fitted``, per case): the
    force at a reversal is then predicted at a rate the model was not identified on."""
    known = [a for a in fitted.values() if a > 0]
    if not known:
        return []
    lo, hi = min(known), max(known)
    out = []
    for name, per in rates.items():
        far = [(lv, a) for lv, a in per if a > RATE_SPREAD * hi or a < lo / RATE_SPREAD]
        if not far:
            continue
        accs = " / ".join(f"{a:.2g}" for _, a in far)
        levels = " / ".join(f"{lv:g}" for lv, _ in far)
        out.append(
            f"{name} reverses at {accs} m/s^2 ({levels} {unit}), the cases the model was "
            f"fitted to at {lo:.2g}-{hi:.2g} m/s^2: its force at the reversals is predicted "
            "at a rate it was not identified on"
        )
    return out


def _speed_warning(
    name: str,
    speed: float,
    level: float,
    unit: str,
    train: dict[float, list[DamperRecordData]],
    ident: DamperIdentification,
) -> str | None:
    """A warning when record ``name`` (peak ``speed`` [m/s]) moves faster than
    :data:`FASTER` times the records the model was fitted to at its level, else None."""
    _, fitted = _fitted_at(level, train, ident)
    if not fitted:
        return None
    fastest = max(float(np.max(np.abs(r.v))) for r in fitted)
    if speed <= FASTER * fastest:
        return None
    return (
        f"{name} at {level:g} {unit} moves at up to {1e3 * speed:.0f} mm/s, the records "
        f"the model was fitted to at up to {1e3 * fastest:.0f} mm/s: predicted beyond the "
        "velocities it was identified on"
    )


HISTORY = "history"
"""Stands for the level in the names of a level history's datasets."""


def _predict_histories(
    history, ident, unit, lo, hi, forces, warnings, lag, source
) -> list[PredictedRecord]:
    """Records whose level switches, predicted along their commanded level with the
    field's lag ``lag`` [s] (``source``: identified, given or none)."""
    model = history_model(ident)
    if source != "identified":
        model = dc.replace(model, lag_s=float(lag), lag_down_s=None)
    if source == "none":
        warnings.append(
            f"{len(history)} records whose level switches are predicted with a model fitted "
            "at constant levels: the field's lag behind the commanded level is not "
            "identified from those, and is taken as none (give it: --level-lag-ms)"
        )
    out = []
    for rec in history:
        a, b = np.percentile(rec.level, [1, 99])
        if a < lo - LEVEL_SPAN * (hi - lo) or b > hi + LEVEL_SPAN * (hi - lo):
            warnings.append(
                f"{rec.name} switches between {a:.3g} and {b:.3g} {unit}, outside the "
                f"model's identified range {lo:g}-{hi:g} {unit}; held at its ends there "
                "(not extrapolated)"
            )
        pred = model_force(model, rec)
        forces[(rec.name, math.nan)] = pred
        out.append(_predicted(rec, pred, math.nan, unit, level_range=(float(a), float(b))))
    return out


def _lag_entry(lag: float, ident: DamperIdentification, source: str) -> dict:
    """The field's lags the level histories were predicted with, for the JSON's ``model``."""
    down = ident.level_lag_down_s if source == "identified" else None
    return {
        "level_lag_s": float(lag),
        "level_lag_down_s": float(lag if down is None else down),
        "level_lag": source,
    }


def _predicted(
    rec: DamperRecordData,
    pred: np.ndarray,
    level: float,
    unit: str,
    current_a: float | None = None,
    **extra,
) -> PredictedRecord:
    """The record of one prediction: its errors and the record's motion statistics;
    ``extra``, the other fields."""
    acc = reversal_accelerations(rec.v, rec.dt)
    return PredictedRecord(
        name=rec.name,
        level=level,
        level_unit=unit,
        nrmse=nrmse(pred, rec.force),
        peak_force_error_n=_peak(pred) - _peak(rec.force),
        n_samples=int(rec.force.size),
        reversal_acceleration=float(np.median(acc)) if acc.size else None,
        peak_speed=float(np.max(np.abs(rec.v))),
        current_a=current_a,
        **extra,
    )


LEVEL_SPAN = 0.05
"""A level history may reach this share of the identified range beyond its ends before
it is warned about (a measured level's noise) [-]."""


def predict_damper(
    model_store: str | Path, store: str | Path, command: str = "", level_lag_s: float | None = None
) -> DamperPrediction:
    """Apply the damper model identified in ``model_store`` to every damper record of
    ``store``; write and return the result.

    ``level_lag_s`` [s]: the field's lag behind the commanded level for the records whose
    level switches (:mod:`vscreen.model.levels`), in place of the identified one (a model
    fitted at constant levels has none: without it such records are predicted with none,
    and a warning says so).

    Raises
    ------
    StoreError
        No damper model in ``model_store``, no damper records in ``store``, or
        the two measure the control level in different units.
    """
    t0 = time.perf_counter()
    model_store, store = Path(model_store), Path(store)
    with open_campaign(model_store) as h5:
        ident = read_record(h5, "identification/damper", DamperIdentification)
        model_state = store_state(h5, ["identification/damper"])["identification/damper"]
    if ident is None or not ident.fits:
        raise StoreError(
            f"{model_store}: no identified damper model; run vscreen identify --target damper "
            f"--store {model_store} first"
        )
    read = read_state(store)
    groups, history, unit = read_damper_store(store)
    if unit != ident.level_unit:
        raise StoreError(
            f"{store}: its damper levels are in {unit}, the model's ({model_store}) in "
            f"{ident.level_unit}: a model of a current-driven damper cannot predict a "
            "voltage-driven one"
        )
    levels = [f.current_a for f in ident.fits]
    lo, hi = min(levels), max(levels)
    train = _training_records(model_store)
    train_temps, temps = record_temperatures(model_store), record_temperatures(store)
    records, warnings, forces, rates = [], input_warnings(store), {}, {}
    for level, recs in groups.items():
        used = min(max(level, lo), hi)
        model, offset = model_for_level(ident, used)
        for rec in recs:
            if used != level:
                warnings.append(
                    f"{rec.name} at {level:g} {unit}: outside the model's identified range "
                    f"{lo:g}-{hi:g} {unit}; predicted with the model at {used:g} {unit} "
                    "(not extrapolated)"
                )
            pred = model_force(model, rec) + offset
            forces[(rec.name, level)] = pred
            own = temps.get(level, {}).get(rec.name)
            floor, w = _floor(rec, level, unit, train, ident, (own, train_temps))
            if w:
                warnings.append(w)
            fade = force_fade(rec.v, rec.force, rec.period)
            r = _predicted(
                rec, pred, level, unit, current_a=level if unit == "A" else None,
                agreement_floor=floor, force_fade=fade,
            )  # fmt: skip
            if r.reversal_acceleration:
                rates.setdefault(rec.name, []).append((level, r.reversal_acceleration))
            if w := _speed_warning(rec.name, r.peak_speed, level, unit, train, ident):
                warnings.append(w)
            if fade is not None and (w := fade_warning(level, unit, {rec.name: fade})):
                warnings.append(w)
            records.append(r)
    if level_lag_s is not None:
        lag, source = level_lag_s, "given"
    elif ident.level_lag_s is not None:
        lag, source = ident.level_lag_s, "identified"
    else:
        lag, source = 0.0, "none"
    if history:
        records += _predict_histories(history, ident, unit, lo, hi, forces, warnings, lag, source)
    warnings += _rate_warnings(rates, unit, ident.reversal_acceleration)
    result = DamperPrediction(
        store=store,
        model={
            "class": ident.model_class,
            "store": str(model_store),
            **(_lag_entry(lag, ident, source) if history else {}),
        },
        records=tuple(records),
        worst_nrmse=max((r.nrmse for r in records), default=math.nan),
        warnings=tuple(warnings),
        seconds=time.perf_counter() - t0,
        identified_levels=tuple(levels),
    )
    with rewrite_group(store, "prediction/damper", result, command, read) as g:
        # which identification predicted: the report tells a model store re-identified since
        g.attrs.update(
            model_class=ident.model_class,
            model_store=str(model_store),
            model_store_path=str(model_store.resolve()),
            model_state=model_state,
        )
        for (name, level), pred in forces.items():
            write_dataset(
                g,
                f"{h5_key(name)}_{HISTORY if math.isnan(level) else f'{level:g}{unit}'}"
                "_predicted_force",
                pred,
                "N",
                f"force predicted by the {ident.model_class} model of {model_store} "
                "(not fitted to this record)",
            )
    return result
