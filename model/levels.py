"""A damper whose control level changes during a record: the coil's lag and the
parameters at the level of each instant.

Dampers are often tested with the level switched during the record (Dyke's
white-noise tests of the Spencer et al. 1997 damper switch its voltage on and off
every 20-200 ms). Spencer, Dyke, Sain & Carlson (1997), "Phenomenological model for
magnetorheological dampers", J. Eng. Mech. 123(3), Eqs. (12)-(13) there, model
such a damper as the constant-level model with

- the field following the commanded level ``v`` through a first-order lag,
  ``du/dt = -eta (u - v)`` (the coil's inductance and the fluid's response; their
  damper: eta = 190 1/s, a lag of 5 ms), and
- the parameters that the field sets (alpha, c0, c1) linear in ``u``.

vscreen's lag may have one time constant while the field rises toward a higher command
and another while it decays toward a lower one (a driver can force a coil's current up
faster than it lets it fall, and eddy currents in the steel slow the field's decay).
Dyke's real white-noise record of that damper (NEES-2012-1158, ``ranran_50``, its
first second) gives 5.3-5.8 ms rising and 15.3-15.7 ms decaying
(docs/identification.md). With one time constant given (``lag_down_s`` None) it is
Spencer et al.'s form.

vscreen does the same for every class of the family (:mod:`vscreen.model.dampers`):
the model's step parameters at the lagged level ``u(t)`` are interpolated linearly
between models of one class at a list of levels (two, for a model identified from a
record switching between two levels; a grid of the level-dependent form otherwise).
The states (Eq. 11's p, the play's q, Spencer's z and y) carry on across a change of
level, each moved by the parameters of its step (the mean of the step's two ends).
With one level, or a lag and a level that do not change, this is the class's own
response exactly (tested).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from vscreen.model._jit import njit
from vscreen.model.boucwen import bw_path
from vscreen.model.dampers import play_advance, play_force, spencer_advance, spencer_force
from vscreen.model.params import (
    BoucWenParams,
    BoucWenPlayParams,
    BoucWenTanhParams,
    DamperModel,
    SpencerParams,
)

__all__ = [
    "LevelDependentModel",
    "kernel_row",
    "lagged_level",
    "level_dependent_response",
    "model_from_row",
]


@njit
def _two_way_lag(command, a_up, a_down, out):
    u = command[0]
    for i in range(command.size):
        a = a_up if command[i] > u else a_down
        u = command[i] + (u - command[i]) * a
        out[i] = u


def lagged_level(
    command: np.ndarray, dt: float, lag_s: float, lag_down_s: float | None = None
) -> np.ndarray:
    """The level the damper's field follows: the commanded level through a first-order
    lag of time constant ``lag_s`` [s] (Eq. 13 of Spencer et al. 1997, eta = 1 / lag_s),
    exact for a command held over each sample; started at the first command (the level
    held before the record). ``lag_s = 0``: the command itself.

    ``lag_down_s`` [s]: the time constant of the steps where the command is below the
    field's level (the field decaying), ``lag_s`` then being that of the steps where it
    is above (rising); None: ``lag_s`` both ways."""
    command = np.asarray(command, dtype=float)
    if command.size == 0 or (lag_s <= 0.0 and not lag_down_s):
        return command.copy()
    if lag_down_s is None or lag_down_s == lag_s:
        a = math.exp(-dt / lag_s)
        out, _ = lfilter([1.0 - a], [1.0, -a], command, zi=[a * command[0]])
        return out
    a_up, a_down = (math.exp(-dt / t) if t > 0.0 else 0.0 for t in (lag_s, lag_down_s))
    out = np.empty_like(command)
    _two_way_lag(np.ascontiguousarray(command), a_up, a_down, out)
    return out


def kernel_row(model: DamperModel) -> tuple[str, np.ndarray]:
    """A model's step parameters as one row of the kernels below, and its kernel's name:
    ``bw`` (eq11, eq11tanh, eq11play: alpha, beta, A, n, gamma, c, f_v, v_v, share,
    half the play's width) or ``spencer`` (alpha, c0, k0, c1, k1, gamma, beta, A, n)."""
    if isinstance(model, SpencerParams):
        m = model
        return "spencer", np.array(
            [m.alpha, m.c0, m.k0, m.c1, m.k1, m.gamma, m.beta, m.A, m.n], dtype=float
        )
    share = gap = 0.0
    if isinstance(model, BoucWenPlayParams):
        share, gap, model = model.share, model.gap, model.base
    f_v, v_v = 0.0, 1.0
    if isinstance(model, BoucWenTanhParams):
        f_v, v_v, model = model.f_v, model.v_v, model.bw
    if not isinstance(model, BoucWenParams):
        raise TypeError(f"not a damper model: {type(model).__name__}")
    b = model
    return "bw", np.array(
        [b.alpha, b.beta, b.A, b.n, b.gamma, b.c, f_v, v_v, share, gap / 2], dtype=float
    )


@dataclass(frozen=True)
class LevelDependentModel:
    """Models of one class at a list of levels and the coil's lag: the damper at any
    level history (module docstring)."""

    levels: tuple[float, ...]
    """Control levels of ``models``, increasing [A or V]."""
    models: tuple[DamperModel, ...]
    """The class's model at each level."""
    lag_s: float = 0.0
    """Time constant of the field's first-order lag behind the commanded level [s]
    (identified from a record whose level switches; 0 where it was not); while the
    field rises, where ``lag_down_s`` is given."""
    lag_down_s: float | None = None
    """Time constant of the lag while the field decays toward a lower command [s]
    (identified from records whose level switches); None: ``lag_s`` both ways."""
    offsets: tuple[float, ...] = ()
    """Constant force offset at each level [N] (none: 0)."""

    def __post_init__(self):
        if len(self.levels) != len(self.models) or not self.levels:
            raise ValueError("one model per level, at least one")
        if any(b <= a for a, b in zip(self.levels, self.levels[1:], strict=False)):
            raise ValueError(f"levels must increase: {self.levels}")
        kinds = {kernel_row(m)[0] for m in self.models}
        if len(kinds) > 1 or len({type(m) for m in self.models}) > 1:
            raise ValueError("the models must be of one class")

    def table(self) -> tuple[str, np.ndarray]:
        """The kernel's name and the models' rows (:func:`kernel_row`), one per level; a
        single level's row twice."""
        kind = kernel_row(self.models[0])[0]
        table = np.array([kernel_row(m)[1] for m in self.models])
        return kind, np.vstack([table, table]) if len(self.models) == 1 else table

    def weights(self, level: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per (lagged) level, the row ``k`` of :meth:`table` below it and the weight ``w``
        of row ``k + 1``: linear between the levels, held outside them."""
        level = np.atleast_1d(np.asarray(level, dtype=float))
        lv = np.asarray(self.levels if len(self.levels) > 1 else self.levels * 2, dtype=float)
        k = np.clip(np.searchsorted(lv, level, side="right") - 1, 0, lv.size - 2)
        span = lv[k + 1] - lv[k]
        w = np.clip((level - lv[k]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
        return k.astype(np.int64), w

    def rows(self, level: np.ndarray) -> tuple[str, np.ndarray]:
        """Step parameters at each (lagged) level: rows interpolated linearly between the
        models' (held at the first or last model outside their levels)."""
        kind, table = self.table()
        k, w = self.weights(level)
        return kind, table[k] * (1.0 - w[:, None]) + table[k + 1] * w[:, None]

    def at(self, level: float) -> DamperModel:
        """The model of the class at one constant level (its step parameters interpolated)."""
        kind, rows = self.rows(np.array([float(level)]))
        return model_from_row(self.models[0], rows[0], float(level))

    def offset(self, level: np.ndarray) -> np.ndarray:
        """Force offset at each (lagged) level [N]."""
        if not self.offsets:
            return np.zeros(np.size(level))
        return np.interp(level, self.levels, self.offsets)


def model_from_row(like: DamperModel, row: np.ndarray, level: float) -> DamperModel:
    """The model of ``like``'s class with the step parameters ``row`` (:func:`kernel_row`)."""
    r = [float(v) for v in row]
    if isinstance(like, SpencerParams):
        alpha, c0, k0, c1, k1, gamma, beta, A, n = r
        return SpencerParams(
            current=level, alpha=alpha, c0=c0, k0=k0, c1=c1, k1=k1, A=A, gamma=gamma, beta=beta, n=n
        )
    alpha, beta, A, n, gamma, c, f_v, v_v, share, half = r
    bw = BoucWenParams(current=level, alpha=alpha, beta=beta, A=A, gamma=gamma, c=c, n=n)
    if isinstance(like, BoucWenParams):
        return bw
    tanh = BoucWenTanhParams(bw=bw, f_v=f_v, v_v=v_v)
    if isinstance(like, BoucWenTanhParams):
        return tanh
    return BoucWenPlayParams(base=tanh, share=share, gap=2.0 * half)


@njit
def _row(T, k, w, i, out):
    """Row ``i`` of the step parameters into ``out``: table rows k[i], k[i] + 1 mixed."""
    a, b = k[i], k[i] + 1
    for j in range(T.shape[1]):
        out[j] = T[a, j] * (1.0 - w[i]) + T[b, j] * w[i]


@njit
def _bw_varying(x, v, dt, T, k, w, f_out):
    r0, r1 = np.empty(T.shape[1]), np.empty(T.shape[1])
    _row(T, k, w, 0, r0)
    p, q, u = 0.0, 0.0, x[0]
    f_out[0] = play_force(p, q, v[0], r0[8], r0[4], r0[5], r0[6], r0[7])
    for i in range(1, x.size):
        _row(T, k, w, i, r1)
        alpha = 0.5 * (r0[0] + r1[0])
        beta = 0.5 * (r0[1] + r1[1])
        A = 0.5 * (r0[2] + r1[2])
        n = 0.5 * (r0[3] + r1[3])
        p = bw_path(p, x[i - 1], x[i], v[i - 1], v[i], dt, alpha, beta, A, n)
        if r0[8] > 0.0 or r1[8] > 0.0:
            half = 0.5 * (r0[9] + r1[9])
            q, u = play_advance(q, u, x[i - 1], x[i], v[i - 1], v[i], dt, half, alpha, beta, A, n)
        else:
            q, u = p, x[i]
        f_out[i] = play_force(p, q, v[i], r1[8], r1[4], r1[5], r1[6], r1[7])
        r0, r1 = r1, r0


@njit
def _spencer_varying(x, v, dt, T, k, w, f_out):
    r0, r1, m = np.empty(T.shape[1]), np.empty(T.shape[1]), np.empty(T.shape[1])
    _row(T, k, w, 0, r0)
    z, y = 0.0, x[0]
    f_out[0] = spencer_force(z, y, x[0], v[0], r0[0], r0[1], r0[2], r0[3], r0[4])
    for i in range(1, x.size):
        _row(T, k, w, i, r1)
        for j in range(9):
            m[j] = 0.5 * (r0[j] + r1[j])
        z, y = spencer_advance(
            z, y, x[i - 1], x[i], v[i - 1], v[i], dt, m[0], m[1], m[2], m[3], m[5], m[6], m[7], m[8]
        )
        f_out[i] = spencer_force(z, y, x[i], v[i], r1[0], r1[1], r1[2], r1[3], r1[4])
        r0, r1 = r1, r0


def level_dependent_response(
    model: LevelDependentModel,
    command: np.ndarray,
    x: np.ndarray,
    v: np.ndarray,
    dt: float,
) -> np.ndarray:
    """Force on the riddle [N] along a piston motion with the commanded level of each
    sample, from rest, offsets included.

    Parameters
    ----------
    model : the models at their levels and the field's lag (rising and decaying)
    command : commanded control level at each sample [A or V] (a scalar: held)
    x, v : piston displacement [m] and velocity [m/s], uniformly sampled
    dt : sampling interval [s]
    """
    x = np.ascontiguousarray(x, dtype=float)
    v = np.ascontiguousarray(v, dtype=float)
    command = np.broadcast_to(np.asarray(command, dtype=float), x.shape)
    level = lagged_level(command, dt, model.lag_s, model.lag_down_s)
    kind, table = model.table()
    k, w = model.weights(level)
    f = np.empty_like(x)
    (_spencer_varying if kind == "spencer" else _bw_varying)(x, v, float(dt), table, k, w, f)
    return f + model.offset(level)
