"""Identification of a damper from records whose control level switches during them.

A white-noise test of an MR damper (Dyke's NEES tests of the Spencer et al. 1997
damper: voltage switched on and off every 20-200 ms) has no stretch of constant
level to fit a model at, as :func:`vscreen.identification.bw_fit.fit_damper` does. It
identifies instead one class of the family at two levels at once, the low and the high
level the record switches between, with the coil's lag
(:mod:`vscreen.model.levels`): the damper's step parameters at the lagged level are
interpolated between the two models.

Which parameters the level sets follows Spencer et al. (1997): their alpha, c0 and c1
grow with the field, gamma, beta, A, n, k0, k1 do not. Here the forces and dampings
(:data:`VARYING`: Eq. 11's hysteretic force and viscous coefficient, the tanh force,
Spencer's alpha, c0, c1) have a value at each level (``<name>`` at the low one,
``<name>_high`` at the high one); the loop's shape (yield displacement, shape, tanh
velocity, play, k0, k1) is one for both, and so are the time constants of the field's
first-order lag (1 / eta), ``level_lag`` [s] while it rises toward a higher command and
``level_lag_down`` [s] while it decays toward a lower one
(:func:`vscreen.model.levels.lagged_level`), and the force offset.

Start: Eq. (11) fitted as if at one level (a global search over its shape, on the first
12 s of the records, shared among them), then, for that shape and every pair of rising
and decaying lags of 1 to 100 ms, the forces at the two levels by linear least squares
(with the shape fixed Eq. 11's force is linear in them); the best pair's solution is
refined with every parameter free. The other classes start from that optimum as
:func:`~vscreen.identification.bw_fit.fit_damper` starts them from Eq. (11)'s.
Uncertainty and statistics: as every fit (:func:`~vscreen.identification.bw_fit.
fit_damper`), over all samples of the records.
"""

from __future__ import annotations

import dataclasses as dc
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from vscreen.identification.bw_fit import (
    _SPENCER_MIN_YIELD,
    CLASS_PARAMETERS,
    HIGH,
    DamperFit,
    DamperRecordData,
    _build,
    _Problem,
    _refine,
    base_name,
    fit_bouc_wen,
)
from vscreen.model.boucwen import bw_response, from_invariants
from vscreen.model.dampers import MODEL_CLASSES
from vscreen.model.levels import LevelDependentModel, lagged_level

__all__ = ["VARYING", "fit_level_history", "history_levels", "split_levels", "switching_levels"]

VARYING = ("hysteretic_force", "viscous", "tanh_force", "c0", "c1")
"""Parameters with a value at each of the two levels: those the field sets."""

LAG_STARTS = (0.001, 0.003, 0.01, 0.03, 0.1)
"""Lags [s] the linear start is tried at, rising and decaying in every pair (Spencer et
al.'s damper: 5 ms both ways)."""

START_S = 12.0
"""Seconds of the records (their beginnings, shared equally) the global search for the
loop's shape runs over; at least :data:`START_MIN_S` of each [s]."""
START_MIN_S = 1.0
"""Least seconds of each record in that search, however many records there are [s]."""

MIN_SPAN = 0.05
"""Least difference between the two levels a record must switch between [A or V]."""


def switching_levels(level: np.ndarray) -> tuple[float, float]:
    """The low and high level a commanded level switches between: its 1st and 99th
    percentiles, rounded to 3 significant digits [A or V]."""
    lo, hi = (float(f"{v:.3g}") + 0.0 for v in np.percentile(level, [1, 99]))
    return lo, hi


def history_levels(records: list[DamperRecordData]) -> tuple[float, float]:
    """The low and high level the records switch between (:func:`switching_levels` of all
    their commanded levels) [A or V]."""
    return switching_levels(np.concatenate([r.level for r in records]))


def joint_names(kind: str, offset: bool) -> tuple[str, ...]:
    """The joint fit's parameters: the class's, those of :data:`VARYING` twice."""
    names = list(CLASS_PARAMETERS[kind])
    names += [k + HIGH for k in CLASS_PARAMETERS[kind] if k in VARYING]
    return (*names, "level_lag", "level_lag_down", *(["force_offset"] if offset else []))


def history_model(kind: str, levels: tuple[float, float], d: dict) -> LevelDependentModel:
    """The two-level model of a joint fit's parameters ``d``."""
    low = {k: v for k, v in d.items() if not k.endswith(HIGH)}
    high = {**low, **{base_name(k): v for k, v in d.items() if k.endswith(HIGH)}}
    f0 = float(d.get("force_offset", 0.0))
    return LevelDependentModel(
        levels=levels,
        models=(_build(kind, levels[0], low), _build(kind, levels[1], high)),
        lag_s=float(d["level_lag"]),
        lag_down_s=float(d.get("level_lag_down", d["level_lag"])),
        offsets=(f0, f0),
    )


@dataclass(frozen=True)
class _HistoryProblem(_Problem):
    """The least-squares problem of records switching between ``levels``."""

    levels: tuple[float, float] = (0.0, 1.0)

    @property
    def label(self) -> str:
        return f"{self.levels[0]:g}-{self.levels[1]:g} {self.unit}: "

    def unpack(self, u):
        d = dict(zip(self.names, self.physical(u), strict=True))
        return history_model(self.kind, self.levels, d), 0.0


def _scales(records, levels, x_y: float, r: float, lags, offset: bool):
    """Eq. (11)'s hysteretic forces and viscous coefficients at the two levels, for a
    fixed shape and each (rising, decaying) lag pair of ``lags``, by linear least
    squares; the best pair's (lags, values, cost)."""
    bw = from_invariants(levels[0], 1.0, x_y, r, 0.0)
    lo, hi = levels
    hyst = [bw_response(bw, rec.x, rec.v, rec.dt)[0] for rec in records]  # per newton
    best = None
    for up, down in lags:
        blocks, rhs = [], []
        for rec, h in zip(records, hyst, strict=True):
            lagged = lagged_level(rec.level, rec.dt, up, down)
            s = np.clip((lagged - lo) / (hi - lo), 0.0, 1.0)
            w = 1.0 / math.sqrt(rec.force.size)
            cols = [h * (1 - s), h * s, -rec.v * (1 - s), -rec.v * s]
            blocks.append(w * np.column_stack([*cols, *([np.ones_like(s)] if offset else [])]))
            rhs.append(w * rec.force)
        A, b = np.vstack(blocks), np.concatenate(rhs)
        k = A.shape[1]
        sol = lsq_linear(A, b, bounds=([0.0] * 4 + [-np.inf] * (k - 4), [np.inf] * k))
        if best is None or sol.cost < best[2]:
            best = ((up, down), sol.x, float(sol.cost))
    return best


def _eq11_start(prob: _HistoryProblem, offset: bool, seed: int, unit: str) -> tuple[dict, int]:
    """Parameters of the joint Eq. (11) fit to start from (module docstring)."""
    # the shape of the loop, from Eq. (11) at one level (its forces a mean over the
    # levels), over the first START_S shared among the records: the global search's cost
    held = []
    for r in prob.records:
        k = max(int(max(START_S / len(prob.records), START_MIN_S) / r.dt), 2)
        held.append(dc.replace(r, x=r.x[:k], v=r.v[:k], force=r.force[:k], level=None, period=0))
    one = fit_bouc_wen(held, prob.levels[0], offset=offset, seed=seed, unit=unit)
    x_y, r = one.values["yield_displacement"], one.values["shape"]
    pairs = [(up, down) for up in LAG_STARTS for down in LAG_STARTS]
    (up, down), sol, _ = _scales(prob.records, prob.levels, x_y, r, pairs, offset)
    f_lo, f_hi, c_lo, c_hi = (max(v, 1e-3) for v in sol[:4])
    d = {"yield_displacement": x_y, "shape": r, "level_lag": up, "level_lag_down": down}
    d |= {"hysteretic_force": max(f_lo, 1.0), "hysteretic_force" + HIGH: max(f_hi, 1.0)}
    d |= {"viscous": c_lo, "viscous" + HIGH: c_hi}
    if offset:
        d["force_offset"] = float(sol[4])
    return d, one.nfev


def _starts(kind: str, prob: _HistoryProblem, b: dict, tanh: dict | None) -> list[dict]:
    """Starts of class ``kind`` from the joint Eq. (11) optimum ``b`` (as fit_damper's)."""
    vmax = max(float(np.max(np.abs(r.v))) for r in prob.records)
    common = {k: b[k] for k in ("level_lag", "level_lag_down", "force_offset") if k in b}
    common["yield_displacement"] = max(b["yield_displacement"], _SPENCER_MIN_YIELD)
    common["shape"] = float(np.clip(b["shape"], -0.9, 0.9))
    out = []
    if kind == "eq11tanh":
        for share in (0.2, 0.5):
            for knee in (0.05, 0.3):
                d = {**common, "tanh_velocity": knee * vmax}
                for sfx in ("", HIGH):
                    f_h = b["hysteretic_force" + sfx]
                    d["hysteretic_force" + sfx] = (1 - share) * f_h
                    d["tanh_force" + sfx] = share * f_h
                    d["viscous" + sfx] = b["viscous" + sfx]
                out.append(d)
    elif kind == "eq11play":
        for share in (0.15, 0.35):
            for gap in (1e-4, 4e-4):
                out.append({**tanh, "play_share": share, "play_gap": gap})
    elif kind == "spencer":
        for ratio in (3.0, 30.0):
            d = {**common, "k0": 0.0, "k1": 0.0}
            for sfx in ("", HIGH):
                c = max(b["viscous" + sfx], 2.0)
                d |= {"hysteretic_force" + sfx: b["hysteretic_force" + sfx], "c0" + sfx: c}
                d["c1" + sfx] = ratio * c
            out.append(d)
    return out


def fit_level_history(
    records: list[DamperRecordData],
    kind: str = "eq11",
    levels: tuple[float, float] | None = None,
    offset: bool = True,
    seed: int = 0,
    unit: str = "V",
    start: DamperFit | None = None,
    tanh: DamperFit | None = None,
    warm: DamperFit | None = None,
) -> DamperFit:
    """Fit one class at two levels and the coil's lag jointly to records whose commanded
    level switches between them.

    Parameters
    ----------
    records : records with their commanded level (``DamperRecordData.level``)
    kind : ``eq11``, ``eq11tanh``, ``eq11play`` or ``spencer``
    levels : the low and high level (default: :func:`history_levels` of the records)
    offset : fit a constant force offset
    seed : seed of Eq. (11)'s global search
    unit : unit of the level (A or V)
    start : the joint Eq. (11) fit of the same records the other classes start from
        (fitted when None)
    tanh : eq11play only: the joint eq11tanh fit of the same records
    warm : a joint fit of this class to overlapping records (leave-one-out): its
        optimum is then the one start (no global search, ``start`` and ``tanh`` unused)

    Returns
    -------
    the joint fit; its ``model`` is the two-level
    :class:`~vscreen.model.levels.LevelDependentModel` (offset included), its
    parameters those of :func:`joint_names` (:func:`split_levels` gives one fit per level)
    """
    if kind not in MODEL_CLASSES:
        raise ValueError(f"unknown damper model class {kind!r} ({', '.join(MODEL_CLASSES)})")
    if any(r.level is None for r in records):
        raise ValueError("every record needs its commanded level (DamperRecordData.level)")
    levels = levels or history_levels(records)
    if levels[1] - levels[0] < MIN_SPAN:
        raise ValueError(
            f"the records' level stays within {levels[0]:g}-{levels[1]:g} {unit}: "
            "no two levels to identify; fit them at one level"
        )
    names = joint_names(kind, offset)
    prob = _HistoryProblem(list(records), levels[0], names, kind, unit, levels=levels)
    nfev = 0
    if warm is not None:
        # a refit of overlapping records (leave-one-out) from the optimum of them all
        starts = [warm.values]
    elif kind == "eq11":
        d, nfev = _eq11_start(prob, offset, seed, unit)
        starts = [d]
    else:
        base = start or fit_level_history(records, "eq11", levels, offset, seed, unit)
        if kind == "eq11play" and tanh is None:
            tanh = fit_level_history(records, "eq11tanh", levels, offset, seed, unit, start=base)
        starts = _starts(kind, prob, base.values, tanh.values if tanh else None)
        nfev = base.nfev
    lo, hi = prob.bounds_u()
    u0 = [np.clip(prob.to_u([d[k] for k in names]), lo, hi) for d in starts]
    return _refine(prob, u0, nfev, max_nfev=100 * len(names))


def split_levels(joint: DamperFit) -> tuple[DamperFit, DamperFit]:
    """The joint fit as one fit per level, each with its level's parameters (the shared
    ones, the lag and the offset in both) and their correlations; warnings on the first.
    Their residual statistics are the joint fit's, and ``nvarys`` its variable count."""
    model: LevelDependentModel = joint.model
    names = joint.names
    out = []
    low = [k for k in names if not k.endswith(HIGH)]
    for j, level in enumerate(model.levels):
        own = [k + HIGH if j and k + HIGH in names else k for k in low]
        idx = [names.index(k) for k in own]
        params = {base_name(k): dc.replace(joint.parameters[k], name=base_name(k)) for k in own}
        out.append(
            dc.replace(
                joint,
                parameters=params,
                correlation=joint.correlation[np.ix_(idx, idx)],
                current_a=float(level),
                model=model.models[j],
                force_offset_n=float(model.offsets[j]) if model.offsets else 0.0,
                warnings=joint.warnings if j == 0 else (),
                joint_variables=joint.nvarys,
            )
        )
    return out[0], out[1]
