"""Do a level's damper records agree where every model class must agree? And how fast
do they reverse?

Far enough from a reversal, the hysteretic state of every class in
:mod:`vscreen.model.dampers` is saturated and its force is a function of the
piston velocity alone: ``-F_h sign(v) - c v`` for Eq. (11), the same plus
``-f_v tanh(v / v_v)`` for ``eq11tanh``, and ``c0 v + alpha`` in series with
``c1`` for Spencer's model with k0 = k1 = 0 (as it is fitted to the UTFSM
records). On that *saturated branch* two records of one damper at one control
level must therefore show the same force at the same velocity, whatever their
stroke, frequency or excitation. Where they do not (the fluid warmer in one
test, another session, a drifting current), no model of the piston's motion
predicts one record from the others better than the difference, and that is a
property of the data, not of the estimator.

:func:`record_agreement` measures it model-free. For each record, its samples
on the saturated branch (travelled more than ``travel``, and more than a
quarter of its own peak-to-peak stroke, since the last reversal; speed above a
tenth of its peak) are compared with the other
records' force at the same signed velocity: per other record, the median force
in velocity bins (a fiftieth of the campaign's peak speed wide, three samples
or more), linearly interpolated; the others' curves averaged where they
overlap. ``floor_nrmse`` is that difference as the NRMSE it alone adds to a
prediction of the record:

    sqrt( sum over compared samples (F - F_others)^2 / sum over all samples (F - mean F)^2 )

It is a lower estimate of the held-out NRMSE of any class whose saturated
force is a function of velocity alone, fitted exactly to the other records:
it leaves out the reversals, where the classes differ. A damper with a
stiffness on its saturated branch (a gas accumulator, Spencer's k1) adds
``k (x_record - x_others)`` at the same velocity, which this comparison counts
as disagreement, and so does Spencer's k0 > 0, which with c1 makes its force
depend on the rate (2 % on three sines of a test model with k0 = 2 kN/m).

:func:`reversal_accelerations` gives the piston's acceleration at each reversal
(omega^2 times the amplitude for a sine). Near a reversal the piston speed is
that acceleration times the time since it, so records that reverse at one
acceleration go through their reversals on one time scale, whatever their
strokes: how a damper's force at a reversal depends on its rate cannot be
identified from them (the UTFSM cases 10 mm / 2 Hz, 5 mm / 3 Hz and 2 mm / 5 Hz
all reverse at 1.6 m/s^2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vscreen.model.records import JsonRecord

__all__ = [
    "RecordAgreement",
    "force_fade",
    "record_agreement",
    "reversal_accelerations",
    "saturated_mask",
    "yield_samples",
]

_BINS = 50
"""Velocity bins per peak speed of the level's records [-]."""
_MIN_BIN = 3
"""Samples a bin needs to give a median [-]."""
_MIN_SPEED = 0.1
"""Samples slower than this fraction of the record's peak speed are left out [-]:
near zero speed the force changes fastest with velocity, and a bin's median least
represents it."""
_STROKE_FRACTION = 0.25
"""Travel after a reversal, as a fraction of the record's peak-to-peak stroke, before a
sample counts as saturated [-]. On the UTFSM records the floors change by at most
0.3 points between 0.5 mm and 1.3 mm of travel, and by up to 6 points below 0.3 mm
(Eq. 11's yield displacement at 0.25 A is 49 um there, eq11tanh's 155 um)."""
_MIN_COMPARED = 20
"""Compared samples a record needs to be given a floor [-]."""


@dataclass(frozen=True)
class RecordAgreement(JsonRecord):
    """One record against the others at its level, on the saturated branch."""

    floor_nrmse: float
    """NRMSE that the disagreement alone adds to a prediction of this record [-]."""
    bias_n: float
    """How much more force this record resists the motion with than the others, mean
    over the compared samples [N] (negative: less)."""
    relative_bias: float
    """bias_n over the others' mean |force| there [-]."""
    compared: int
    """Samples compared (saturated, and within the others' velocity range) [-]."""
    n_samples: int
    """Samples in the record [-]."""


def _sign_changes(v: np.ndarray) -> np.ndarray:
    """Indices k where the velocity's sign differs between samples k and k + 1."""
    s = np.sign(v)
    return np.flatnonzero(s[1:] != s[:-1])


def saturated_mask(x: np.ndarray, v: np.ndarray, travel: float) -> np.ndarray:
    """Samples that moved more than ``travel`` [m] since the piston last reversed,
    at a speed above a tenth of the record's peak (bool array)."""
    x = np.asarray(x, float)
    v = np.asarray(v, float)
    turn = _sign_changes(v) + 1
    start = np.zeros(len(x), dtype=int)
    start[turn] = turn
    start = np.maximum.accumulate(start)
    moved = np.abs(x - x[start])
    # before the first reversal the travel since the last one is unknown
    known = np.arange(len(x)) >= (turn[0] if len(turn) else len(x))
    return known & (moved > travel) & (np.abs(v) > _MIN_SPEED * np.max(np.abs(v), initial=0.0))


def yield_samples(x: np.ndarray, v: np.ndarray, width: float) -> float:
    """Samples per reversal within ``width`` [m] of piston travel after it [-], median
    over the reversals that travel further than ``width`` (0.0 when none does).

    This is how finely a record resolves a hysteretic state that yields over that
    travel: the piston crosses it at the speeds just after each reversal, not at its
    peak speed (a sine of amplitude X and angular frequency w takes about
    sqrt(2 width / (w^2 X)) / dt samples). Sign changes of the velocity that move the
    piston less than ``width`` before the next one (noise at rest) are not counted.
    """
    x = np.asarray(x, float)
    turn = _sign_changes(np.asarray(v, float)) + 1
    if len(turn) == 0:
        return 0.0
    seg = np.searchsorted(turn, np.arange(len(x)), side="right") - 1
    after = seg >= 0
    seg, moved = seg[after], np.abs(x[after] - x[turn[seg[after]]])
    # the first sample after a sign change is the reference, not a sample within
    within = np.bincount(seg, weights=moved <= width, minlength=len(turn)) - 1
    beyond = np.bincount(seg, weights=moved > width, minlength=len(turn)) > 0
    return float(np.median(within[beyond])) if beyond.any() else 0.0


_FADE_SPEED = 0.8
"""Samples faster than this fraction of a record's peak speed measure its force level
for :func:`force_fade` [-]: there the force is the saturated branch's, and changes
least with the speed."""
_FADE_CYCLES = 4
"""Whole periods a steady sine needs for :func:`force_fade` [-]."""


def force_fade(v: np.ndarray, f: np.ndarray, period: int) -> float | None:
    """Change of a steady sine's force over its record, relative to its mean [-]: the
    mean |force| near peak speed per period, fitted by a line over the periods, its
    rise from the first to the last (negative: the force fades).

    A damper at one level, stroke and frequency in a steady state gives one force per
    period: a trend is the damper changing during the test (the fluid warming, or
    settling after rest), which no model of the piston's motion follows. None for a
    record that is not a steady sine (``period`` 0) or holds fewer than
    :data:`_FADE_CYCLES` periods.
    """
    v, f = np.asarray(v, float), np.asarray(f, float)
    n = v.size // period if period > 0 else 0
    if n < _FADE_CYCLES:
        return None
    fast = np.abs(v) > _FADE_SPEED * np.max(np.abs(v))
    level = []
    for k in range(n):
        sl = slice(k * period, (k + 1) * period)
        level.append(float(np.mean(np.abs(f[sl][fast[sl]]))) if fast[sl].any() else np.nan)
    level = np.asarray(level)
    ok = np.isfinite(level)
    if ok.sum() < _FADE_CYCLES or not np.mean(level[ok]) > 0:
        return None
    slope = np.polyfit(np.flatnonzero(ok), level[ok], 1)[0]
    return float(slope * (n - 1) / np.mean(level[ok]))


def reversal_accelerations(v: np.ndarray, dt: float) -> np.ndarray:
    """|dv/dt| at each sign change of the piston velocity [m/s^2] (mean of the two samples
    either side; central differences)."""
    v = np.asarray(v, float)
    if v.size < 3:
        return np.empty(0)
    k = _sign_changes(v)
    a = np.abs(np.gradient(v, dt))
    return 0.5 * (a[k] + a[k + 1])


def _curve(v: np.ndarray, f: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Median force per velocity bin with enough samples: bin centres, medians."""
    idx = np.digitize(v, edges) - 1
    centres, medians = [], []
    for b in range(len(edges) - 1):
        sel = idx == b
        if sel.sum() >= _MIN_BIN:
            centres.append(0.5 * (edges[b] + edges[b + 1]))
            medians.append(float(np.median(f[sel])))
    return np.asarray(centres), np.asarray(medians)


def _interp(v: np.ndarray, centres: np.ndarray, medians: np.ndarray) -> np.ndarray:
    """The curve at ``v``, NaN outside its bins and across a missing bin's gap."""
    out = np.full(len(v), np.nan)
    if len(centres) < 2:
        return out
    width = np.min(np.diff(centres))
    k = np.searchsorted(centres, v)
    inside = (k > 0) & (k < len(centres))
    k = np.clip(k, 1, len(centres) - 1)
    gap = centres[k] - centres[k - 1] > 1.5 * width
    ok = inside & ~gap
    out[ok] = np.interp(v[ok], centres, medians)
    return out


def record_agreement(records: list, travel: float) -> dict[str, RecordAgreement]:
    """Each record's force on the saturated branch against the other records' (see the
    module docstring).

    Parameters
    ----------
    records : records of one control level (``name``, ``x`` [m], ``v`` [m/s],
        ``force`` [N]); names must differ
    travel : piston travel after a reversal beyond which the hysteretic state counts as
        saturated [m] (a few yield displacements); at least a quarter of each record's
        peak-to-peak stroke is used

    Returns
    -------
    Per record name with enough compared samples, its :class:`RecordAgreement`;
    empty for fewer than two records.
    """
    if len(records) < 2:
        return {}
    peak = max(float(np.max(np.abs(r.v))) for r in records)
    if not peak > 0:
        return {}
    edges = np.linspace(-peak, peak, 2 * _BINS + 1)
    branch = {}
    for r in records:
        m = saturated_mask(r.x, r.v, max(travel, _STROKE_FRACTION * float(np.ptp(r.x))))
        branch[r.name] = (np.asarray(r.v)[m], np.asarray(r.force)[m])
    curves = {name: _curve(v, f, edges) for name, (v, f) in branch.items()}
    out = {}
    for r in records:
        v, f = branch[r.name]
        others = [_interp(v, *curves[o.name]) for o in records if o.name != r.name]
        stack = np.vstack(others)
        count = np.isfinite(stack).sum(axis=0)
        ref = np.where(count > 0, np.nansum(stack, axis=0) / np.maximum(count, 1), np.nan)
        ok = np.isfinite(ref)
        if ok.sum() < _MIN_COMPARED:
            continue
        d = f[ok] - ref[ok]
        more = -np.sign(v[ok]) * d  # the force resists the motion: more of it, positive
        force = np.asarray(r.force, float)
        spread = float(np.sum((force - force.mean()) ** 2))
        out[r.name] = RecordAgreement(
            floor_nrmse=float(np.sqrt(np.sum(d**2) / spread)) if spread > 0 else float("nan"),
            bias_n=float(more.mean()),
            relative_bias=float(more.mean() / np.mean(np.abs(ref[ok]))),
            compared=int(ok.sum()),
            n_samples=len(force),
        )
    return out
