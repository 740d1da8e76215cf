"""The MR-damper model family: Eq. (11), Eq. (11) with a tanh viscous term and with a
delayed share behind a play, Spencer et al. (1997).

Every model gives the force on the riddle along the damper axis (opposing the
piston velocity ``v``) for a sampled piston motion ``x(t)``, ``v(t)``:

- ``eq11`` — Bouc-Wen, Eq. (11) in the paper (:mod:`vscreen.model.boucwen`).
- ``eq11tanh`` — Eq. (11) plus a saturating viscous term,
  ``F = -gamma p - c v - f_v tanh(v / v_v)``. It adds what the real UTFSM
  records show and Eq. (11) cannot: the force at low piston velocity (tens of
  mm/s) rises faster than a linear dashpot allows, then continues at the
  slope ``c``. ``f_v -> 0`` is Eq. (11) exactly; ``v_v -> inf`` with
  ``f_v / v_v`` fixed is Eq. (11) with ``c + f_v / v_v``.
- ``eq11play`` — ``eq11tanh`` with a share ``s`` of its hysteretic force
  moved through a play (backlash) operator of width ``g`` (Krasnosel'skii &
  Pokrovskii 1989, "Systems with Hysteresis", the play operator):

      F = -gamma ((1 - s) p + s q) - c v - f_v tanh(v / v_v)

  ``p`` is Eq. (11)'s state along ``x``; ``q`` follows Eq. (11)'s law along
  the play's output ``u``, which stays within ``g / 2`` of ``x`` and moves
  only when dragged (``u = clip(u, x - g/2, x + g/2)``). After a reversal the
  share ``s`` keeps its old sign for ``g`` of travel, then yields: the force
  rises, stalls on a plateau, rises again. That is what every UTFSM record at
  0.25 to 1 A shows after each reversal (a plateau at ~40 % of the peak force
  over ~0.3 mm; identified gap 0.30 to 0.35 mm at every current), and no
  other class of the family has: its force at the
  reversals is most of the error of the others on the 2 mm / 5 Hz record,
  where reversals are the largest part of the cycle. Those records all reverse
  at one acceleration (1.5-1.7 m/s^2); the same damper's records at 0.39 and
  4-5 m/s^2 show no plateau, so ``auto`` tries the class only on cases that
  reverse at different rates (``pipeline.identify.AUTO_NEEDS_RATES``).
  ``s = 0`` or ``g = 0`` is ``eq11tanh`` exactly.
- ``spencer`` — the modified Bouc-Wen model of Spencer, Dyke, Sain & Carlson
  (1997), "Phenomenological model for magnetorheological dampers", J. Eng.
  Mech. 123(3), Eqs. (9)-(11) there:

      F  = c1 (dy/dt) + k1 (x - x0)
      dy/dt = (alpha z + c0 v + k0 (x - y)) / (c0 + c1)
      dz/dt = -gamma |v - dy/dt| z |z|^(n-1) - beta (v - dy/dt) |z|^n + A (v - dy/dt)

  with the internal displacement ``y``, the series dashpot ``c1`` (the
  pre-yield, roll-off at low velocity), the accumulator stiffness ``k1``
  (its pre-load ``k1 x0`` is the constant force offset the fit carries
  separately), ``k0`` and ``c0``. Here ``F`` is the resisting force of
  Spencer's paper; the force on the riddle is ``-F``. The scale of ``z`` is
  redundant (``z -> s z`` with ``alpha -> alpha / s``, ``gamma, beta ->
  gamma / s^n, beta / s^n``, ``A`` kept) and is fixed by ``z`` saturating at
  1: ``A = gamma + beta`` for ``n = 2``; ``alpha`` is then a force [N].

  Stiffness: with a small yield displacement ``1/A`` the ``z`` equation is
  stiff (its rate is up to ``n (gamma - beta) |v - dy/dt|``, 10^5 1/s for
  Table 1's 0 A model in the screen). But ``dz/dt`` is ``dw/dt`` times a
  function of ``z`` with ``w = x - y``: ``z`` is a path function of ``w``,
  moved exactly as Eq. (11)'s ``p`` is along ``x``; only ``y`` is stepped, by
  Kutta's third-order Runge-Kutta (:func:`spencer_advance`), the input
  interpolated within the sample on the cubic Hermite curve of its end points.

Limits (tested): ``spencer`` with ``c1 -> inf``, ``k0 = k1 = 0`` reduces to
Eq. (11) with ``gamma_bw = alpha`` and ``c_bw = c0``; with ``alpha = 0``,
``k0 = k1 = 0`` it is the dashpot ``c0 c1 / (c0 + c1)``.
"""

from __future__ import annotations

import math

import numpy as np

from vscreen.model._jit import njit
from vscreen.model.boucwen import bw_advance, bw_path, bw_response, turning_point
from vscreen.model.params import (
    BoucWenParams,
    BoucWenPlayParams,
    BoucWenTanhParams,
    DamperModel,
    SpencerParams,
)

__all__ = [
    "MODEL_CLASSES",
    "BoucWenPlayParams",
    "BoucWenTanhParams",
    "DamperModel",
    "SpencerParams",
    "damper_response",
    "spencer_advance",
    "spencer_stage",
    "spencer_force",
    "dissipated_energy",
    "periodic_response",
    "play_advance",
    "play_force",
    "play_response",
    "spencer_limit_eq11",
    "spencer_response",
]


MODEL_CLASSES = {
    "eq11": "Bouc-Wen, Eq. (11) in the paper",
    "eq11tanh": "Eq. (11) with a saturating viscous term f_v tanh(v/v_v)",
    "spencer": "Spencer, Dyke, Sain & Carlson (1997) modified Bouc-Wen",
    "eq11play": "Eq. (11) with the tanh term and a share of its hysteresis behind a play",
}
"""The classes, fewest parameters first (the order ties are broken in)."""


@njit
def _yd(z, y, x, v, alpha, c0, k0, c1):
    """dy/dt of Spencer's model at piston displacement x, velocity v [m/s]."""
    return (alpha * z + c0 * v + k0 * (x - y)) / (c0 + c1)


@njit
def spencer_force(z, y, x, v, alpha, c0, k0, c1, k1):
    """Force on the riddle of Spencer's model, -(c1 dy/dt + k1 x) [N]."""
    return -(c1 * _yd(z, y, x, v, alpha, c0, k0, c1) + k1 * x)


@njit
def _hermite(x0, x1, v0, v1, tau, s):
    """Piston displacement and velocity at fraction s of the interval, on the cubic Hermite
    interpolant of the end points (fourth order, above the y step's own third)."""
    s2 = s * s
    s3 = s2 * s
    x = (2 * s3 - 3 * s2 + 1) * x0 + (s3 - 2 * s2 + s) * tau * v0
    x += (-2 * s3 + 3 * s2) * x1 + (s3 - s2) * tau * v1
    v = (6 * s2 - 6 * s) * (x0 - x1) / tau + (3 * s2 - 4 * s + 1) * v0 + (3 * s2 - 2 * s) * v1
    return x, v


@njit
def spencer_advance(z, y, x0, x1, v0, v1, tau, alpha, c0, k0, c1, gamma, beta, A, n):
    """Move (z, y) over tau seconds along the piston path (x0, v0) -> (x1, v1) (its cubic
    Hermite interpolant).

    z is a path function of the Bouc-Wen element's own displacement w = x - y
    (dz/dw = A - gamma sgn(z dw) |z|^n - beta |z|^n, Eq. 11's form), so it is
    moved exactly along w by :func:`~vscreen.model.boucwen.bw_path` (turning
    points of w located on its Hermite interpolant) — no step limit however
    small the yield displacement 1/A. y follows a smooth, slow ODE and is
    stepped by Kutta's third-order rule (three path moves of z per step where
    RK4 takes four: the simulator 10 % faster, its error against four times
    the substeps unchanged), with substeps only where its own rate
    (A alpha + k0) / (c0 + c1) times the step exceeds 0.5.
    """
    if tau <= 0.0:
        return z, y
    m = int((A * abs(alpha) + k0) / (c0 + c1) * tau / 0.5) + 1
    h = tau / m
    for j in range(m):
        s0, s1 = j / m, (j + 1.0) / m
        sm = 0.5 * (s0 + s1)
        xa, va = _hermite(x0, x1, v0, v1, tau, s0)
        xb, vb = _hermite(x0, x1, v0, v1, tau, sm)
        xc, vc = _hermite(x0, x1, v0, v1, tau, s1)
        wa = xa - y
        k1 = _yd(z, y, xa, va, alpha, c0, k0, c1)
        y2 = y + 0.5 * h * k1
        z2 = bw_path(z, wa, xb - y2, va - k1, vb - k1, 0.5 * h, gamma, beta, A, n)
        k2 = _yd(z2, y2, xb, vb, alpha, c0, k0, c1)
        y3 = y + h * (2.0 * k2 - k1)
        z3 = bw_path(z, wa, xc - y3, va - k1, vc - k2, h, gamma, beta, A, n)
        k3 = _yd(z3, y3, xc, vc, alpha, c0, k0, c1)
        y += h * (k1 + 4.0 * k2 + k3) / 6.0
        z = bw_path(z, wa, xc - y, va - k1, vc - k3, h, gamma, beta, A, n)
    return z, y


@njit
def spencer_stage(z, y, x0, x1, v0, v1, tau, alpha, c0, k0, c1, gamma, beta, A, n, final):
    """(z, y) at an integrator's stage, tau seconds into a step from (x0, v0) to
    the stage's own piston state (x1, v1); at the step's end (``final``) by
    :func:`spencer_advance`.

    A stage's state is never carried to the next step, so it is moved more
    cheaply than the step's end: y by one trapezoidal (Heun) step, z exactly
    along the resulting w = x - y (two path moves instead of three). Its error
    in y, about (rate tau)^3 / 12 of y's change, is about 1e-5 of it where
    rate tau <= 0.05; beyond that (a stiff y: small c0 + c1) as at the step's
    end. One Euler step instead made the simulated stroke 10x less accurate.
    """
    if tau <= 0.0:
        return z, y
    # the threshold is a literal: a module global would be frozen into cached kernels
    if final or (A * abs(alpha) + k0) / (c0 + c1) * tau > 0.05:
        return spencer_advance(z, y, x0, x1, v0, v1, tau, alpha, c0, k0, c1, gamma, beta, A, n)
    w0 = x0 - y
    yd0 = _yd(z, y, x0, v0, alpha, c0, k0, c1)
    y1 = y + tau * yd0
    z1 = bw_path(z, w0, x1 - y1, v0 - yd0, v1 - yd0, tau, gamma, beta, A, n)
    yd1 = _yd(z1, y1, x1, v1, alpha, c0, k0, c1)
    y1 = y + 0.5 * tau * (yd0 + yd1)
    return bw_path(z, w0, x1 - y1, v0 - yd0, v1 - yd1, tau, gamma, beta, A, n), y1


@njit
def _spencer(x, v, dt, prm, z0, y0, f_out, state):
    alpha, c0, k0, c1, k1, gamma, beta, A, n = (
        prm[0],
        prm[1],
        prm[2],
        prm[3],
        prm[4],
        prm[5],
        prm[6],
        prm[7],
        prm[8],
    )
    z, y = z0, y0
    for i in range(x.size):
        if i > 0:
            z, y = spencer_advance(
                z, y, x[i - 1], x[i], v[i - 1], v[i], dt, alpha, c0, k0, c1, gamma, beta, A, n
            )
        f_out[i] = spencer_force(z, y, x[i], v[i], alpha, c0, k0, c1, k1)
    state[0] = z
    state[1] = y


def spencer_response(
    p: SpencerParams, x: np.ndarray, v: np.ndarray, dt: float, z0: float = 0.0, y0=None
) -> tuple[np.ndarray, tuple[float, float]]:
    """Force on the riddle of the Spencer model along a sampled piston motion.

    Parameters
    ----------
    x, v : piston displacement [m] and velocity [m/s], uniformly sampled
    dt : sampling interval [s]
    z0, y0 : initial hysteretic state [-] and internal displacement [m] (``x[0]``)

    Returns
    -------
    force [N], final state (z, y)
    """
    x = np.ascontiguousarray(x, dtype=float)
    v = np.ascontiguousarray(v, dtype=float)
    prm = np.array([p.alpha, p.c0, p.k0, p.c1, p.k1, p.gamma, p.beta, p.A, p.n], dtype=float)
    f = np.empty_like(x)
    state = np.zeros(2)
    _spencer(x, v, float(dt), prm, float(z0), float(x[0] if y0 is None else y0), f, state)
    return f, (float(state[0]), float(state[1]))


@njit
def play_advance(q, u, u0, u1, v0, v1, dt, half, alpha, beta, A, n):
    """Move the play's output ``u`` and the delayed state ``q`` as the piston goes from
    (u0, v0) to (u1, v1) over dt; ``half`` is half the play's width [m].

    Returns (q, u). The output is dragged to the step's turning point
    (:func:`~vscreen.model.boucwen.turning_point`), if any, then toward its
    end, ``q`` moved exactly along each piece; with ``half = 0`` these are
    Eq. (11)'s own steps (:func:`~vscreen.model.boucwen.bw_path`).
    """
    ut = turning_point(u0, u1, v0, v1, dt)
    if not math.isnan(ut):
        um = min(max(u, ut - half), ut + half)
        q = bw_advance(q, um - u, alpha, beta, A, n)
        u = um
    un = min(max(u, u1 - half), u1 + half)
    return bw_advance(q, un - u, alpha, beta, A, n), un


@njit
def play_force(p, q, v, share, gamma, c, f_v, v_v):
    """Force on the riddle of ``eq11play`` at states (p, q), piston velocity v [N]."""
    return -gamma * ((1.0 - share) * p + share * q) - c * v - f_v * math.tanh(v / v_v)


@njit
def _play(x, v, dt, prm, f_out):
    alpha, beta, A, n, gamma, c, f_v, v_v, share, half = (
        prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6], prm[7], prm[8], prm[9]
    )  # fmt: skip
    p, q, u = 0.0, 0.0, x[0]
    f_out[0] = play_force(p, q, v[0], share, gamma, c, f_v, v_v)
    for i in range(1, x.size):
        p = bw_path(p, x[i - 1], x[i], v[i - 1], v[i], dt, alpha, beta, A, n)
        q, u = play_advance(q, u, x[i - 1], x[i], v[i - 1], v[i], dt, half, alpha, beta, A, n)
        f_out[i] = play_force(p, q, v[i], share, gamma, c, f_v, v_v)


def play_response(m: BoucWenPlayParams, x: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
    """Force on the riddle [N] of ``eq11play`` along a sampled piston motion, from rest
    (p = q = 0, the play's output at ``x[0]``)."""
    bw = m.base.bw
    prm = np.array(
        [bw.alpha, bw.beta, bw.A, bw.n, bw.gamma, bw.c, m.base.f_v, m.base.v_v, m.share, m.gap / 2]
    )
    f = np.empty(len(x))
    _play(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(v, dtype=float), dt, prm, f)
    return f


def damper_response(model: DamperModel, x: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
    """Force on the riddle [N] of any model of the family, started from rest (p = z = 0)."""
    if isinstance(model, BoucWenParams):
        return bw_response(model, x, v, dt)[0]
    if isinstance(model, BoucWenTanhParams):
        return bw_response(model.bw, x, v, dt)[0] - model.f_v * np.tanh(v / model.v_v)
    if isinstance(model, BoucWenPlayParams):
        return play_response(model, x, v, float(dt))
    if isinstance(model, SpencerParams):
        return spencer_response(model, x, v, dt)[0]
    raise TypeError(f"not a damper model: {type(model).__name__}")


def _loop_length(x: np.ndarray, v: np.ndarray, period: int) -> int:
    """Samples of the pre-run of :func:`periodic_response`: the one within half a
    period of ``period`` whose (x, v) is nearest the record's first sample, i.e.
    the record's first cycle. A whole number of samples need not be a period
    (3 Hz at 1 kHz), nor is a rig's drive exactly at its nominal frequency."""
    lo, hi = max(period - period // 2, 1), min(period + period // 2, x.size - 1)
    if hi <= lo:
        return period
    sx = float(np.ptp(x)) or 1.0
    sv = float(np.ptp(v)) or 1.0
    d = ((x[lo:hi] - x[0]) / sx) ** 2 + ((v[lo:hi] - v[0]) / sv) ** 2
    return lo + int(np.argmin(d))


def periodic_response(
    model: DamperModel, x: np.ndarray, v: np.ndarray, dt: float, period: int = 0
) -> np.ndarray:
    """Force along a record started on its periodic loop [N].

    The model is first run over a copy of the record's first cycle (about
    ``period`` samples: :func:`_loop_length`), shifted so that it ends where
    the record begins, so its hysteretic state is on the steady loop at the
    first sample instead of at rest. The shift matters: a piston that drifts
    by a fraction of a millimetre per cycle (0.45 mm on the UTFSM 10 mm / 2 Hz
    record at 1 A) would otherwise jump by that much between the copy and the
    record, more than the 1 A model's yield displacement, and flip its
    hysteretic state (a 1.6 kN spike in the first 30 ms). ``period = 0`` (a
    sweep or random record, which starts from rest): started from rest.
    """
    k = min(period, x.size)
    if k <= 0:
        return damper_response(model, x, v, dt)
    k = _loop_length(x, v, k)
    pre = x[:k] + (x[0] - x[k])
    return damper_response(model, np.concatenate([pre, x]), np.concatenate([v[:k], v]), dt)[k:]


def spencer_limit_eq11(p: SpencerParams) -> BoucWenParams:
    """The Eq. (11) model that Spencer's reduces to for ``c1 -> inf``, ``k0 = k1 = 0``."""
    return BoucWenParams(
        current=p.current, alpha=p.gamma, beta=p.beta, A=p.A, gamma=p.alpha, c=p.c0, n=p.n
    )


def dissipated_energy(force: np.ndarray, v: np.ndarray, dt: float) -> float:
    """Energy the damper takes from the riddle over a record [J]: -sum F v dt (trapezoid)."""
    fv = force * v
    return -float(dt * (np.sum(fv) - 0.5 * (fv[0] + fv[-1])))
