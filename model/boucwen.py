"""Bouc-Wen model of the MR damper, Eq. (11) in the paper.

    dp/dt = -alpha |v| p |p|^(n-1) - beta v |p|^n + A v
    F     = -gamma p - c v

The hysteretic equation has no rate term: p depends on the path of the piston
displacement x, not on time. Along a monotonic stretch of x it is the ODE
``dp/dx = A - kappa(sign p) |p|^n`` with ``kappa = alpha + beta`` while ``p``
has the sign of the motion and ``beta - alpha`` otherwise. For n = 2 that ODE
has closed-form solutions (tanh, coth or tan), so :func:`bw_advance` moves
``p`` exactly over any displacement increment — no step-size limit however
small the yield displacement (Table 1's 0 A model yields over ~23 um). Paths
are split at velocity reversals by :func:`bw_path`. For other n the same ODE is
integrated by RK4 in x with a step bounded by the yield displacement.

Force sign: ``F`` acts on the riddle along the damper axis; piston velocity
``v`` is the velocity of the attachment point along that axis.
"""

from __future__ import annotations

import math

import numpy as np

from vscreen.model._jit import njit
from vscreen.model.params import BoucWenParams

__all__ = [
    "DISSIPATIVE_AMPLITUDE_M",
    "DISSIPATIVE_FREQUENCY_HZ",
    "DISSIPATIVE_UNITS",
    "bw_advance",
    "bw_force",
    "bw_path",
    "bw_rate",
    "bw_response",
    "dissipative_domain",
    "from_invariants",
    "invariants",
    "model_at_current",
    "turning_point",
]

DISSIPATIVE_FREQUENCY_HZ = 18.85
"""Piston frequency of the paper's dissipative-domain case, Fig. 21 [Hz]."""
DISSIPATIVE_AMPLITUDE_M = 1.8e-3
"""Piston amplitude of the paper's dissipative-domain case, Fig. 21 [m]."""


@njit
def bw_rate(p: float, v: float, alpha: float, beta: float, A: float, n: float) -> float:
    """dp/dt of Eq. (11) [1/s]."""
    ap = abs(p)
    return -alpha * abs(v) * p * ap ** (n - 1.0) - beta * v * ap**n + A * v


@njit
def bw_force(p: float, v: float, gamma: float, c: float) -> float:
    """Damper force on the riddle, F_bw = -gamma p - c v, Eq. (11) [N]."""
    return -gamma * p - c * v


@njit
def _quad_solve(p0: float, du: float, kappa: float, A: float) -> float:
    """Exact solution of dp/du = A - kappa p^2 after du >= 0 (p keeps its sign regime)."""
    if kappa > 0.0:
        a = math.sqrt(A / kappa)
        b = math.sqrt(A * kappa)
        r = p0 / a
        if abs(r) < 1.0:
            return a * math.tanh(b * du + math.atanh(r))
        if r == 1.0 or r == -1.0:
            return p0
        return a / math.tanh(b * du + math.atanh(1.0 / r))
    if kappa < 0.0:
        a = math.sqrt(-A / kappa)
        b = math.sqrt(-A * kappa)
        return a * math.tan(b * du + math.atan(p0 / a))
    return p0 + A * du


@njit
def _rise(p0: float, du: float, kappa: float, A: float) -> tuple[float, float, bool]:
    """p0 < 0 moved by du >= 0 under dp/du = A - kappa p^2: (p, 0, False) if it stays
    below zero, else (0, the displacement left after reaching it, True).

    Exact: u0 = -atanh(p0 / a) / b (kappa > 0), -atan(p0 / a) / b (kappa < 0) with
    a = sqrt(A / |kappa|), b = sqrt(A |kappa|), is the displacement to zero; the square
    roots and inverse functions are evaluated once for both (the simulator's Spencer
    states take this path up to nine times per step)."""
    if kappa > 0.0:
        a = math.sqrt(A / kappa)
        r = p0 / a
        if r <= -1.0:  # zero never reached
            return _quad_solve(p0, du, kappa, A), 0.0, False
        b = math.sqrt(A * kappa)
        th = math.atanh(r)
        u0 = -th / b
        if du <= u0:
            return a * math.tanh(b * du + th), 0.0, False
        return 0.0, du - u0, True
    if kappa < 0.0:
        a = math.sqrt(-A / kappa)
        b = math.sqrt(-A * kappa)
        th = math.atan(p0 / a)
        u0 = -th / b
        if du <= u0:
            return a * math.tan(b * du + th), 0.0, False
        return 0.0, du - u0, True
    u0 = -p0 / A
    if du <= u0:
        return p0 + A * du, 0.0, False
    return 0.0, du - u0, True


@njit
def _slope(p: float, alpha: float, beta: float, A: float, n: float) -> float:
    ap = abs(p)
    return A - alpha * p * ap ** (n - 1.0) - beta * ap**n


@njit
def _up(p: float, du: float, alpha: float, beta: float, A: float, n: float) -> float:
    """Advance p over an increasing displacement du > 0."""
    if n == 2.0:
        if p < 0.0:
            p, du, reached = _rise(p, du, beta - alpha, A)
            if not reached:
                return p
        return _quad_solve(p, du, alpha + beta, A)
    # General n: RK4 in displacement, step 1/40 of the yield displacement (the slope
    # has a kink in its second derivative at p = 0, which costs RK4 its order there).
    # Most of a stroke is spent saturated, at the stable fixed point of the slope:
    # once a step no longer moves p, the rest of the stroke would not either.
    kmax = abs(alpha) + abs(beta)
    ell = (A / kmax) ** (1.0 / n) / A if kmax > 0.0 else du
    m = min(int(du / (0.025 * ell)) + 1, 1000000)
    h = du / m
    for _ in range(m):
        k1 = _slope(p, alpha, beta, A, n)
        if abs(h * k1) <= 1e-15 * abs(p):
            break
        k2 = _slope(p + 0.5 * h * k1, alpha, beta, A, n)
        k3 = _slope(p + 0.5 * h * k2, alpha, beta, A, n)
        k4 = _slope(p + h * k3, alpha, beta, A, n)
        p += h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
    return p


@njit
def bw_advance(p: float, du: float, alpha: float, beta: float, A: float, n: float) -> float:
    """Move the hysteretic state p over a monotonic displacement increment du [m].

    Exact for n = 2 (closed form), RK4 in displacement otherwise. Uses the odd
    symmetry p(-x) = -p(x) of Eq. (11) for decreasing displacement.
    """
    if du > 0.0:
        return _up(p, du, alpha, beta, A, n)
    if du < 0.0:
        return -_up(-p, -du, alpha, beta, A, n)
    return p


@njit
def turning_point(u0: float, u1: float, v0: float, v1: float, dt: float) -> float:
    """Displacement at the turning point of a step from (u0, v0) to (u1, v1) over dt
    seconds, on the cubic Hermite interpolant of (u, v); NaN when v keeps its sign."""
    if not (v0 * v1 < 0.0 and dt > 0.0):
        return math.nan
    a = 6.0 * (u0 - u1) + 3.0 * dt * (v0 + v1)
    b = -6.0 * (u0 - u1) - dt * (4.0 * v0 + 2.0 * v1)
    c = dt * v0
    if abs(a) < 1e-300:
        tau = -c / b
    else:
        disc = math.sqrt(max(b * b - 4.0 * a * c, 0.0))
        tau = (-b + disc) / (2.0 * a)
        if not 0.0 < tau < 1.0:
            tau = (-b - disc) / (2.0 * a)
    tau = min(max(tau, 0.0), 1.0)
    t2 = tau * tau
    t3 = t2 * tau
    return (
        (2 * t3 - 3 * t2 + 1) * u0
        + (t3 - 2 * t2 + tau) * dt * v0
        + (-2 * t3 + 3 * t2) * u1
        + (t3 - t2) * dt * v1
    )


@njit
def bw_path(
    p: float,
    u0: float,
    u1: float,
    v0: float,
    v1: float,
    dt: float,
    alpha: float,
    beta: float,
    A: float,
    n: float,
) -> float:
    """Advance p along the piston path from (u0, v0) to (u1, v1) over dt seconds.

    When the velocity changes sign the path has a turning point
    (:func:`turning_point`); the displacement is split there, since p depends
    on the path of x and not only on its end points.
    """
    if v0 * v1 < 0.0 and dt > 0.0:
        ut = turning_point(u0, u1, v0, v1, dt)
        p = bw_advance(p, ut - u0, alpha, beta, A, n)
        return bw_advance(p, u1 - ut, alpha, beta, A, n)
    return bw_advance(p, u1 - u0, alpha, beta, A, n)


@njit
def _response(u, v, dt, p0, alpha, beta, A, n, gamma, c, p_out, f_out):
    p = p0
    p_out[0] = p
    f_out[0] = bw_force(p, v[0], gamma, c)
    for i in range(1, u.shape[0]):
        p = bw_path(p, u[i - 1], u[i], v[i - 1], v[i], dt, alpha, beta, A, n)
        p_out[i] = p
        f_out[i] = bw_force(p, v[i], gamma, c)


def bw_response(
    bw: BoucWenParams, x: np.ndarray, v: np.ndarray, dt: float, p0: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Force and state of Eq. (11) along a sampled piston motion.

    Parameters
    ----------
    x, v : piston displacement [m] and velocity [m/s], uniformly sampled
    dt : sampling interval [s]
    p0 : initial hysteretic state [-]

    Returns
    -------
    force [N] (on the riddle, i.e. opposing v), p [-]
    """
    x = np.ascontiguousarray(x, dtype=float)
    v = np.ascontiguousarray(v, dtype=float)
    p = np.empty_like(x)
    f = np.empty_like(x)
    _response(x, v, float(dt), float(p0), bw.alpha, bw.beta, bw.A, bw.n, bw.gamma, bw.c, p, f)
    return f, p


def invariants(bw: BoucWenParams) -> dict[str, float]:
    """Scale-free combinations of Eq. (11): p -> s p leaves the force unchanged.

    Returns
    -------
    dict with ``hysteretic_force_n`` = gamma (A/(alpha+beta))^(1/n) [N],
    ``yield_displacement_m`` = (A/(alpha+beta))^(1/n) / A [m], ``shape`` =
    beta/alpha [-], ``viscous_ns_per_m`` = c [N s/m]. The first two are NaN
    when alpha + beta <= 0 (no saturation).
    """
    k = bw.alpha + bw.beta
    psat = (bw.A / k) ** (1.0 / bw.n) if k > 0 else math.nan
    return {
        "hysteretic_force_n": bw.gamma * psat,
        "yield_displacement_m": psat / bw.A,
        "shape": bw.beta / bw.alpha,
        "viscous_ns_per_m": bw.c,
    }


def from_invariants(
    current: float, f_h: float, x_y: float, r: float, c: float, n: float = 2.0
) -> BoucWenParams:
    """Eq. (11) parameters with saturation p = 1, from the scale-free combinations.

    The inverse of :func:`invariants`: ``A = 1/x_y``, ``alpha = A/(1 + r)``,
    ``beta = r A/(1 + r)``, ``gamma = f_h``.
    """
    A = 1.0 / x_y
    return BoucWenParams(
        current=current, alpha=A / (1.0 + r), beta=r * A / (1.0 + r), A=A, gamma=f_h, c=c, n=n
    )


def model_at_current(coeffs: dict[str, list[float]], current: float) -> BoucWenParams:
    """The current-dependent Eq. (11) model at any current [A].

    ``coeffs`` are polynomials in current (highest power first, as
    ``numpy.polyval`` takes them) of ``hysteretic_force`` [N], the log of
    ``yield_displacement`` [log m], ``shape`` [-], ``viscous`` [N s/m] and,
    when the exponent was identified, ``n`` [-] (n = 2 otherwise).
    """
    f_h = float(np.polyval(coeffs["hysteretic_force"], current))
    x_y = float(np.exp(np.polyval(coeffs["yield_displacement"], current)))
    r = float(np.clip(np.polyval(coeffs["shape"], current), -0.99, 0.99))
    c = max(float(np.polyval(coeffs["viscous"], current)), 0.0)
    n = float(np.polyval(coeffs["n"], current)) if "n" in coeffs else 2.0
    return from_invariants(current, max(f_h, 0.0), x_y, r, c, max(n, 0.5))


def dissipative_domain(
    lb,
    ub,
    frequency_hz: float = DISSIPATIVE_FREQUENCY_HZ,
    amplitude_m: float = DISSIPATIVE_AMPLITUDE_M,
    cycles: int = 3,
    fs: float = 20000.0,
) -> dict[str, np.ndarray]:
    """Force bounds over one steady cycle of a sinusoidal piston motion (Fig. 21).

    ``lb``, ``ub``: models of any class of the family (:mod:`vscreen.model.dampers`).

    Returns
    -------
    dict of arrays over the last cycle: ``time`` [s], ``displacement`` [m],
    ``velocity`` [m/s], ``force_lb`` and ``force_ub`` [N] (the lower and upper
    bound models of Eq. 13's dissipative domain).
    """
    t = np.arange(int(round(cycles * fs / frequency_hz))) / fs
    w = 2 * np.pi * frequency_hz
    x, v = amplitude_m * np.sin(w * t), amplitude_m * w * np.cos(w * t)
    last = t >= t[-1] - 1.0 / frequency_hz
    # here, not at the top: the family's module builds on this one
    from vscreen.model.dampers import damper_response

    f_lb = damper_response(lb, x, v, 1.0 / fs)
    f_ub = damper_response(ub, x, v, 1.0 / fs)
    return {
        "time": t[last] - t[last][0],
        "displacement": x[last],
        "velocity": v[last],
        "force_lb": f_lb[last],
        "force_ub": f_ub[last],
    }


DISSIPATIVE_UNITS = {
    "time": "s",
    "displacement": "m",
    "velocity": "m/s",
    "force_lb": "N",
    "force_ub": "N",
}
"""Units of the arrays :func:`dissipative_domain` returns."""
