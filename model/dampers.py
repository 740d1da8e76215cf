"""The MR-damper model family: Eq. (11), Eq. (11) with a tanh viscous term, Spencer et al. (1997).

Every model gives the force on the riddle along the damper axis (opposing the
piston velocity ``v``) for a sampled piston motion ``x(t)``, ``v(t)``:

- ``eq11`` — Bouc-Wen, Eq. (11) in the paper (:mod:`vscreen.model.boucwen`).
- ``eq11tanh`` — Eq. (11) plus a saturating viscous term,
  ``F = -gamma p - c v - f_v tanh(v / v_v)``. It adds what the real UTFSM
  records show and Eq. (11) cannot: the force at low piston velocity (tens of
  mm/s) rises faster than a linear dashpot allows, then continues at the
  slope ``c``. ``f_v -> 0`` is Eq. (11) exactly; ``v_v -> inf`` with
  ``f_v / v_v`` fixed is Eq. (11) with ``c + f_v / v_v``.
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
  stiff (its rate is ``~ n A |v - dy/dt|``, 10^4 1/s at 1 A on the UTFSM
  damper). :func:`spencer_response` integrates it by RK4 with as many
  substeps per sample as keep the step's ``rate * h`` at most 0.5, the
  input linearly interpolated within the sample.

Limits (tested): ``spencer`` with ``c1 -> inf``, ``k0 = k1 = 0`` reduces to
Eq. (11) with ``gamma_bw = alpha`` and ``c_bw = c0``; with ``alpha = 0``,
``k0 = k1 = 0`` it is the dashpot ``c0 c1 / (c0 + c1)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vscreen.model._jit import njit
from vscreen.model.boucwen import bw_response
from vscreen.model.params import BoucWenParams

__all__ = [
    "MODEL_CLASSES",
    "BoucWenTanhParams",
    "DamperModel",
    "SpencerParams",
    "damper_response",
    "dissipated_energy",
    "periodic_response",
    "spencer_limit_eq11",
    "spencer_response",
]


def _p(unit: str, source: str, default: float = 0.0) -> float:
    return field(default=default, metadata={"unit": unit, "source": source})


@dataclass(frozen=True)
class BoucWenTanhParams:
    """Eq. (11) with a saturating viscous term ``f_v tanh(v / v_v)`` at one control level."""

    bw: BoucWenParams
    """The Eq. (11) part (its ``c`` is the high-velocity slope)."""
    f_v: float = _p("N", "identified")
    """Force of the saturating viscous term [N]."""
    v_v: float = _p("m/s", "identified", 0.01)
    """Velocity over which that term saturates [m/s]."""

    @property
    def current(self) -> float:
        """Control level of this model [A or V]."""
        return self.bw.current


@dataclass(frozen=True)
class SpencerParams:
    """Spencer et al. (1997) modified Bouc-Wen model at one control level, z saturating at 1."""

    current: float = _p("A", "control level")
    """Control level of this model [A or V]."""
    alpha: float = _p("N", "identified", 100.0)
    """Hysteretic force alpha (z saturates at 1) [N]."""
    c0: float = _p("N s/m", "identified", 1000.0)
    """Viscous damping at large velocity c0 [N s/m]."""
    k0: float = _p("N/m", "identified")
    """Stiffness at large velocity k0 [N/m]."""
    c1: float = _p("N s/m", "identified", 1e4)
    """Series dashpot c1, the roll-off at low velocity [N s/m]."""
    k1: float = _p("N/m", "identified")
    """Accumulator stiffness k1 [N/m]."""
    A: float = _p("1/m", "identified", 1e4)
    """A [1/m]: 1/A is the yield displacement of z."""
    gamma: float = _p("1/m", "identified", 6e3)
    """gamma [1/m^n] (gamma + beta = A: z saturates at 1)."""
    beta: float = _p("1/m", "identified", 4e3)
    """beta [1/m^n]."""
    n: float = _p("1", "Spencer et al. 1997 (n = 2)", 2.0)
    """Exponent n [-]."""


DamperModel = BoucWenParams | BoucWenTanhParams | SpencerParams
"""Any model of the family at one control level."""

MODEL_CLASSES = {
    "eq11": "Bouc-Wen, Eq. (11) in the paper",
    "eq11tanh": "Eq. (11) with a saturating viscous term f_v tanh(v/v_v)",
    "spencer": "Spencer, Dyke, Sain & Carlson (1997) modified Bouc-Wen",
}
"""The classes, simplest first (the order ties are broken in)."""


@njit
def _spencer_rates(z, y, x, v, alpha, c0, k0, c1, gamma, beta, A, n):
    yd = (alpha * z + c0 * v + k0 * (x - y)) / (c0 + c1)
    u = v - yd
    az = abs(z)
    zd = -gamma * abs(u) * z * az ** (n - 1.0) - beta * u * az**n + A * u
    return zd, yd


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
    slow = A * abs(alpha) / (c0 + c1) + k0 / (c0 + c1)
    for i in range(x.size):
        if i > 0:
            rate = n * (abs(gamma) + abs(beta)) * max(abs(v[i]), abs(v[i - 1])) + slow
            m = int(rate * dt / 0.5) + 1
            h = dt / m
            dx, dv = x[i] - x[i - 1], v[i] - v[i - 1]
            for j in range(m):
                s0, s1 = j / m, (j + 1.0) / m
                sm = 0.5 * (s0 + s1)
                xa, va = x[i - 1] + dx * s0, v[i - 1] + dv * s0
                xb, vb = x[i - 1] + dx * sm, v[i - 1] + dv * sm
                xc, vc = x[i - 1] + dx * s1, v[i - 1] + dv * s1
                z1, y1 = _spencer_rates(z, y, xa, va, alpha, c0, k0, c1, gamma, beta, A, n)
                z2, y2 = _spencer_rates(
                    z + 0.5 * h * z1, y + 0.5 * h * y1, xb, vb, alpha, c0, k0, c1, gamma, beta, A, n
                )
                z3, y3 = _spencer_rates(
                    z + 0.5 * h * z2, y + 0.5 * h * y2, xb, vb, alpha, c0, k0, c1, gamma, beta, A, n
                )
                z4, y4 = _spencer_rates(
                    z + h * z3, y + h * y3, xc, vc, alpha, c0, k0, c1, gamma, beta, A, n
                )
                z += h * (z1 + 2.0 * z2 + 2.0 * z3 + z4) / 6.0
                y += h * (y1 + 2.0 * y2 + 2.0 * y3 + y4) / 6.0
        _, yd = _spencer_rates(z, y, x[i], v[i], alpha, c0, k0, c1, gamma, beta, A, n)
        f_out[i] = -(c1 * yd + k1 * x[i])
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


def damper_response(model: DamperModel, x: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
    """Force on the riddle [N] of any model of the family, started from rest (p = z = 0)."""
    if isinstance(model, BoucWenParams):
        return bw_response(model, x, v, dt)[0]
    if isinstance(model, BoucWenTanhParams):
        return bw_response(model.bw, x, v, dt)[0] - model.f_v * np.tanh(v / model.v_v)
    if isinstance(model, SpencerParams):
        return spencer_response(model, x, v, dt)[0]
    raise TypeError(f"not a damper model: {type(model).__name__}")


def periodic_response(
    model: DamperModel, x: np.ndarray, v: np.ndarray, dt: float, period: int = 0
) -> np.ndarray:
    """Force along a record started on its periodic loop [N].

    The model is first run over a copy of the record's first ``period``
    samples, so its hysteretic state is on the steady loop at the first
    sample instead of at rest. ``period = 0`` (a sweep or random record,
    which starts from rest): started from rest.
    """
    k = min(period, x.size)
    if k <= 0:
        return damper_response(model, x, v, dt)
    return damper_response(model, np.concatenate([x[:k], x]), np.concatenate([v[:k], v]), dt)[k:]


def spencer_limit_eq11(p: SpencerParams) -> BoucWenParams:
    """The Eq. (11) model that Spencer's reduces to for ``c1 -> inf``, ``k0 = k1 = 0``."""
    return BoucWenParams(
        current=p.current, alpha=p.gamma, beta=p.beta, A=p.A, gamma=p.alpha, c=p.c0, n=p.n
    )


def dissipated_energy(force: np.ndarray, v: np.ndarray, dt: float) -> float:
    """Energy the damper takes from the riddle over a record [J]: -sum F v dt (trapezoid)."""
    fv = force * v
    return -float(dt * (np.sum(fv) - 0.5 * (fv[0] + fv[-1])))
