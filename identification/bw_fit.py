"""Least-squares identification of the Bouc-Wen model (Eq. 11) from damper records.

Parameterisation. (alpha, beta, A, gamma) have an exact scale redundancy:
p -> s p leaves the force unchanged. vscreen fits the scale-free combinations
instead, and fixes the scale by saturating p at 1 (A = alpha + beta):

    F_h  = gamma (A / (alpha + beta))^(1/n)   hysteretic force [N]
    x_y  = (A / (alpha + beta))^(1/n) / A      yield displacement [m]
    r    = beta / alpha                        loop shape [-]
    c                                          viscous coefficient [N s/m]
    (n   exponent, when freed; F_0 force offset [N], when asked for)

so that A = 1/x_y, alpha = A/(1 + r), beta = r A/(1 + r), gamma = F_h.

Estimator: differential evolution over bounds (a global start that never sees
the truth), then bounded trust-region least squares. All records at one
current are fitted jointly; each record's residuals are divided by the square
root of its length, so every excitation case weighs the same in the one
mean-squared error (the paper's cost over its three cases).

Uncertainty (:mod:`vscreen.identification.fitrecord`): the sandwich
covariance of the weighted fit with homoscedastic force residuals, inflated
by n / n_eff, where n_eff = n (1 - rho_1) / (1 + rho_1) from the lag-1
autocorrelation of the residuals (their model error is strongly correlated in
time; white-noise formulas would be overconfident). A parameter is
*undetermined* by the one rule of the fit record (relative standard error
above 25 %, or at a bound; the force offset is judged against the force
scale), or, the yield displacement, when it is shorter than the piston travel
in one sample of the best-sampled record: Table 1's 0 A model yields over
23 um, a quarter of what a 1 kHz record of a 0.1 m/s stroke moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.optimize import differential_evolution, least_squares

from vscreen.identification.fitrecord import (
    FitResult,
    covariance,
    effective_ratio,
    fit_parameters,
    nrmse,
    residual_statistics,
)
from vscreen.model.boucwen import bw_response, from_invariants
from vscreen.model.params import BoucWenParams

__all__ = [
    "BWFit",
    "DamperRecordData",
    "INVARIANT_NAMES",
    "current_model",
    "fit_bouc_wen",
    "model_force",
]


@dataclass(frozen=True)
class DamperRecordData:
    """One excitation case at one current: piston motion and force, uniformly sampled.

    ``period`` (samples) of the steady excitation: the model is started one
    period early on a copy of the first period, so its hysteretic state is on
    the periodic loop at the first sample instead of at p = 0.
    """

    name: str
    x: np.ndarray
    v: np.ndarray
    force: np.ndarray
    dt: float
    period: int = 0


def model_force(model: BoucWenParams, rec: DamperRecordData) -> np.ndarray:
    """Eq. (11) force along a record's motion, started on its periodic loop [N]."""
    k = min(rec.period, rec.x.size)
    if k <= 0:
        return bw_response(model, rec.x, rec.v, rec.dt)[0]
    f, _ = bw_response(
        model, np.concatenate([rec.x[:k], rec.x]), np.concatenate([rec.v[:k], rec.v]), rec.dt
    )
    return f[k:]


@dataclass(frozen=True, kw_only=True)
class BWFit(FitResult):
    """Result of :func:`fit_bouc_wen` for one current level: a :class:`FitResult` and the model."""

    current_a: float
    """Current level [A]."""
    model: BoucWenParams
    """The Eq. (11) parameters, scale fixed by p saturating at 1 (A = alpha + beta)."""
    force_offset_n: float
    """Fitted constant force offset [N] (0 when not fitted)."""
    record_nrmse: dict[str, float] = field(default_factory=dict)
    """Per record: NRMSE of the fitted force [-]."""

    def predict(self, rec: DamperRecordData) -> np.ndarray:
        """Model force for a record's motion [N]."""
        return model_force(self.model, rec) + self.force_offset_n


INVARIANT_NAMES = ("hysteretic_force", "yield_displacement", "shape", "viscous")
"""The scale-free combinations of Eq. (11) that the fit identifies."""

_SPEC = {  # name: (unit, lower, upper, log-scaled in the search)
    "hysteretic_force": ("N", 1.0, 2e4, True),
    "yield_displacement": ("m", 1e-6, 5e-3, True),
    "shape": ("1", -0.99, 0.99, False),
    "viscous": ("N s/m", 0.0, 2e4, False),
    "n": ("1", 0.5, 4.0, False),
    "force_offset": ("N", -500.0, 500.0, False),
}


@dataclass(frozen=True)
class _Problem:
    """The weighted least-squares problem of one current level, in search coordinates u."""

    records: list[DamperRecordData]
    current: float
    names: tuple[str, ...]

    @cached_property
    def logs(self) -> np.ndarray:
        return np.array([_SPEC[k][3] for k in self.names])

    @cached_property
    def f_scale(self) -> float:
        f = np.concatenate([r.force for r in self.records])
        return max(float(np.sqrt(np.mean(f**2))), 1e-9)

    @cached_property
    def weights(self) -> list[float]:
        # each record weighs the same in the one mean-squared error
        return [1.0 / math.sqrt(r.force.size) for r in self.records]

    def to_u(self, p) -> np.ndarray:
        return np.array([math.log(v) if lg else v for v, lg in zip(p, self.logs, strict=True)])

    def physical(self, u) -> np.ndarray:
        return np.array([math.exp(a) if lg else a for a, lg in zip(u, self.logs, strict=True)])

    def bounds_u(self) -> tuple[np.ndarray, np.ndarray]:
        lo = self.to_u([_SPEC[k][1] for k in self.names])
        hi = self.to_u([_SPEC[k][2] for k in self.names])
        return lo, hi

    def unpack(self, u) -> tuple[BoucWenParams, float]:
        d = dict(zip(self.names, self.physical(u), strict=True))
        model = from_invariants(self.current, *(d[k] for k in INVARIANT_NAMES), d.get("n", 2.0))
        return model, d.get("force_offset", 0.0)

    def raw_residuals(self, model: BoucWenParams, f0: float) -> list[np.ndarray]:
        return [model_force(model, r) + f0 - r.force for r in self.records]

    def residuals(self, u) -> np.ndarray:
        model, f0 = self.unpack(u)
        fs, w = self.f_scale, self.weights
        res = np.concatenate(
            [wk * r / fs for wk, r in zip(w, self.raw_residuals(model, f0), strict=True)]
        )
        return np.where(np.isfinite(res), res, 1e3)


def _global_start(prob: _Problem, seed: int, maxiter: int) -> tuple[np.ndarray, int]:
    """Differential evolution over the bounds: a start that never sees the truth."""
    lo, hi = prob.bounds_u()
    de = differential_evolution(
        lambda u: float(np.sum(prob.residuals(u) ** 2)),
        list(zip(lo, hi, strict=True)),
        seed=seed,
        maxiter=maxiter,
        popsize=12,
        tol=1e-8,
        polish=False,
        init="sobol",
    )
    return de.x, int(de.nfev)


def _summarise(prob: _Problem, ls, u0: np.ndarray, nfev: int) -> BWFit:
    """The fit record of a least-squares optimum: uncertainty, flags, statistics."""
    model, f0 = prob.unpack(ls.x)
    p_hat = prob.physical(ls.x)
    names = prob.names
    # Jacobian in the physical parameters: d/dp = d/du * du/dp (u = log p where logged)
    J = ls.jac / np.where(prob.logs, p_hat, 1.0)
    raw = prob.raw_residuals(model, f0)
    raw_all = np.concatenate(raw)
    n_obs = raw_all.size
    n_eff = n_obs * effective_ratio(raw_all)
    sigma2 = float(np.dot(raw_all, raw_all)) / max(n_obs - len(names), 1)
    var_fun = np.concatenate(
        [
            np.full(r.force.size, (w / prob.f_scale) ** 2 * sigma2)
            for r, w in zip(prob.records, prob.weights, strict=True)
        ]
    )
    _, se, corr = covariance(J, var_fun, n_obs, n_eff)
    label = f"{prob.current:g} A: "
    warnings = []
    if not np.all(np.isfinite(se)):
        warnings.append(f"{label}the fit is singular (J^T J not invertible); no standard errors")
    # Yielding within one sample of piston travel cannot be resolved (by the best-sampled record)
    step = min(float(np.max(np.abs(r.v))) * r.dt for r in prob.records)
    x_y = p_hat[names.index("yield_displacement")]
    unresolved = {}
    if x_y < step:
        unresolved["yield_displacement"] = (
            f"yield displacement {x_y:.2g} m is below the piston travel per sample "
            f"({step:.2g} m): undetermined"
        )
    params, pw = fit_parameters(
        names,
        p_hat,
        se,
        units=[_SPEC[k][0] for k in names],
        lower=[_SPEC[k][1] for k in names],
        upper=[_SPEC[k][2] for k in names],
        initial=prob.physical(u0),
        # a force offset may well be ~0: judged against the force scale
        scale=[prob.f_scale if k == "force_offset" else None for k in names],
        unresolved=unresolved,
        label=label,
    )
    warnings += pw
    if not ls.success:
        warnings.append(f"{label}least squares did not converge ({ls.message})")
    force = np.concatenate([r.force for r in prob.records])
    return BWFit(
        parameters=params,
        correlation=corr,
        **residual_statistics(ls.fun, raw_all, force, n_eff, len(names)),
        success=bool(ls.success),
        message=str(ls.message),
        nfev=int(nfev + ls.nfev),
        warnings=tuple(warnings),
        current_a=prob.current,
        model=model,
        force_offset_n=float(f0),
        record_nrmse={
            r.name: nrmse(r.force + e, r.force) for r, e in zip(prob.records, raw, strict=True)
        },
    )


def fit_bouc_wen(
    records: list[DamperRecordData],
    current: float,
    free_n: bool = False,
    offset: bool = False,
    seed: int = 0,
    maxiter: int = 60,
) -> BWFit:
    """Fit Eq. (11) jointly to the records of one current level.

    Parameters
    ----------
    records : the excitation cases measured at this current
    current : the current level [A]
    free_n : fit the exponent n too (default n = 2, Table 1)
    offset : fit a constant force offset (real dampers: gas pre-load, load-cell zero)
    seed : seed of the differential-evolution start
    maxiter : generations of the differential evolution
    """
    names = (*INVARIANT_NAMES, *(["n"] if free_n else []), *(["force_offset"] if offset else []))
    prob = _Problem(list(records), current, names)
    lo, hi = prob.bounds_u()
    if free_n:
        # the global search runs with n = 2 (closed-form steps, ~100x cheaper than
        # the numerical ones of a general n); n is then freed from that optimum
        start = fit_bouc_wen(records, current, offset=offset, seed=seed, maxiter=maxiter)
        x0 = np.clip(prob.to_u([start.values.get(k, 2.0) for k in names]), lo, hi)
        nfev0 = start.nfev
    else:
        x0, nfev0 = _global_start(prob, seed, maxiter)
    ls = least_squares(
        prob.residuals,
        x0,
        bounds=(lo, hi),
        x_scale="jac",
        method="trf",
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        max_nfev=2000,
    )
    return _summarise(prob, ls, x0, nfev0)


def current_model(fits: list[BWFit], degree: int = 2) -> dict[str, list[float]]:
    """Invariants as polynomials in current (least squares, degree <= levels - 1).

    Returns coefficients, highest power first (``numpy.polyval``), for
    hysteretic_force [N], log of yield_displacement [log m], shape [-],
    viscous [N s/m] and, when the fits identified it, the exponent n [-]
    (:func:`vscreen.model.boucwen.model_at_current` evaluates them).
    """
    i = np.array([f.current_a for f in fits])
    deg = min(degree, len(fits) - 1)
    names = [*INVARIANT_NAMES, *(["n"] if all("n" in f.parameters for f in fits) else [])]
    out = {}
    for name in names:
        y = np.array([f.parameters[name].value for f in fits])
        if name == "yield_displacement":
            y = np.log(y)
        out[name] = np.polyfit(i, y, deg).tolist()
    return out
