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

Uncertainty: the Gauss-Newton covariance s^2 (J^T J)^-1 with the residual
variance inflated by n / n_eff, where n_eff = n (1 - rho_1) / (1 + rho_1)
from the lag-1 autocorrelation of the residuals (their model error is
strongly correlated in time; white-noise formulas would be overconfident).
A parameter is *undetermined* when its relative standard error exceeds 50 %,
it sits on a bound, or (the yield displacement) it is shorter than the piston
travel in one sample of the best-sampled record: Table 1's 0 A model yields
over 23 um, a quarter of what a 1 kHz record of a 0.1 m/s stroke moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import differential_evolution, least_squares

from vscreen.identification.boucwen import bw_response
from vscreen.identification.params import BoucWenParams

__all__ = [
    "BWFit",
    "DamperRecordData",
    "FitParameter",
    "fit_bouc_wen",
    "from_invariants",
    "current_model",
    "dissipative_domain",
    "model_at_current",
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


@dataclass(frozen=True)
class FitParameter:
    """An identified value with its uncertainty. Units in ``unit``."""

    name: str
    value: float
    stderr: float
    unit: str
    lower: float
    upper: float
    at_bound: bool
    determined: bool


@dataclass(frozen=True)
class BWFit:
    """Result of :func:`fit_bouc_wen` for one current level."""

    current_a: float
    parameters: dict[str, FitParameter]
    correlation: np.ndarray
    nrmse: dict[str, float]
    """Per record: RMS(F_model - F) / RMS(F) [-]."""
    model: BoucWenParams
    force_offset_n: float
    n_eff_ratio: float
    success: bool
    evaluations: int
    warnings: tuple[str, ...] = field(default=())

    def predict(self, rec: DamperRecordData) -> np.ndarray:
        """Model force for a record's motion [N]."""
        return model_force(self.model, rec) + self.force_offset_n


def from_invariants(
    current: float, f_h: float, x_y: float, r: float, c: float, n: float = 2.0
) -> BoucWenParams:
    """Bouc-Wen parameters with saturation p = 1, from the scale-free combinations."""
    A = 1.0 / x_y
    return BoucWenParams(
        current=current, alpha=A / (1.0 + r), beta=r * A / (1.0 + r), A=A, gamma=f_h, c=c, n=n
    )


_SPEC = {  # name: (unit, lower, upper, log-scaled in the search)
    "hysteretic_force": ("N", 1.0, 2e4, True),
    "yield_displacement": ("m", 1e-6, 5e-3, True),
    "shape": ("1", -0.99, 0.99, False),
    "viscous": ("N s/m", 0.0, 2e4, False),
    "n": ("1", 0.5, 4.0, False),
    "force_offset": ("N", -500.0, 500.0, False),
}


def _effective_ratio(res: np.ndarray) -> float:
    r = res - res.mean()
    den = float(np.dot(r, r))
    if den == 0:
        return 1.0
    rho = float(np.dot(r[1:], r[:-1]) / den)
    rho = min(max(rho, 0.0), 0.999)
    return (1.0 - rho) / (1.0 + rho)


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
    free_n : fit the exponent n too (default n = 2, Table 1)
    offset : fit a constant force offset (real dampers: gas pre-load, load-cell zero)
    seed : seed of the differential-evolution start
    """
    names = ["hysteretic_force", "yield_displacement", "shape", "viscous"]
    if free_n:
        names.append("n")
    if offset:
        names.append("force_offset")
    lo = np.array([_SPEC[k][1] for k in names])
    hi = np.array([_SPEC[k][2] for k in names])
    logs = np.array([_SPEC[k][3] for k in names])
    f_scale = max(float(np.sqrt(np.mean(np.concatenate([r.force for r in records]) ** 2))), 1e-9)
    weights = [1.0 / math.sqrt(r.force.size) for r in records]

    def physical(u):
        return np.array([math.exp(a) if lg else a for a, lg in zip(u, logs, strict=True)])

    def unpack(u):
        p = physical(u)
        d = dict(zip(names, p, strict=True))
        model = from_invariants(
            current,
            d["hysteretic_force"],
            d["yield_displacement"],
            d["shape"],
            d["viscous"],
            d.get("n", 2.0),
        )
        return model, d.get("force_offset", 0.0)

    def residuals(u):
        model, f0 = unpack(u)
        out = []
        for rec, w in zip(records, weights, strict=True):
            out.append(w * (model_force(model, rec) + f0 - rec.force) / f_scale)
        res = np.concatenate(out)
        return np.where(np.isfinite(res), res, 1e3)

    ulo = np.array([math.log(v) if lg else v for v, lg in zip(lo, logs, strict=True)])
    uhi = np.array([math.log(v) if lg else v for v, lg in zip(hi, logs, strict=True)])
    if free_n:
        # the global search runs with n = 2 (closed-form steps, ~100x cheaper than
        # the numerical ones of a general n); n is then freed from that optimum
        start = fit_bouc_wen(records, current, offset=offset, seed=seed, maxiter=maxiter)
        x0 = [start.parameters[k].value if k in start.parameters else 2.0 for k in names]
        x0 = np.clip([math.log(v) if lg else v for v, lg in zip(x0, logs, strict=True)], ulo, uhi)
        nfev0 = start.evaluations
    else:
        de = differential_evolution(
            lambda u: float(np.sum(residuals(u) ** 2)),
            list(zip(ulo, uhi, strict=True)),
            seed=seed,
            maxiter=maxiter,
            popsize=12,
            tol=1e-8,
            polish=False,
            init="sobol",
        )
        x0, nfev0 = de.x, de.nfev
    ls = least_squares(
        residuals,
        x0,
        bounds=(ulo, uhi),
        x_scale="jac",
        method="trf",
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        max_nfev=2000,
    )
    model, f0 = unpack(ls.x)
    warnings: list[str] = []
    # Jacobian in the physical parameters: d/dp = d/du * du/dp (u = log p where logged).
    p_hat = physical(ls.x)
    J = ls.jac / np.where(logs, p_hat, 1.0)
    n_obs = sum(r.force.size for r in records)
    raw_res = np.concatenate([model_force(model, r) + f0 - r.force for r in records])
    ratio = _effective_ratio(raw_res)
    sigma2 = float(np.dot(raw_res, raw_res)) / max(n_obs - len(names), 1)
    # Sandwich covariance for the weighted fit, inflated by n / n_eff.
    var_fun = np.concatenate(
        [
            np.full(r.force.size, (w / f_scale) ** 2 * sigma2)
            for r, w in zip(records, weights, strict=True)
        ]
    )
    try:
        bread = np.linalg.inv(J.T @ J)
        cov = bread @ (J.T * var_fun) @ J @ bread / ratio
        se = np.sqrt(np.clip(np.diag(cov), 0, None))
        with np.errstate(invalid="ignore", divide="ignore"):
            corr = cov / np.outer(se, se)
    except np.linalg.LinAlgError:
        se = np.full(len(names), np.inf)
        corr = np.full((len(names), len(names)), np.nan)
        warnings.append(
            f"{current:g} A: the fit is singular (J^T J not invertible); no standard errors"
        )
    params = {}
    for k, name in enumerate(names):
        unit, lo_k, hi_k, _ = _SPEC[name]
        at_bound = bool(
            abs(p_hat[k] - lo_k) <= 1e-6 * max(abs(lo_k), 1e-12)
            or abs(p_hat[k] - hi_k) <= 1e-6 * abs(hi_k)
        )
        rel = se[k] / abs(p_hat[k]) if p_hat[k] != 0 else np.inf
        if name == "force_offset":  # judged against the force scale: it may well be ~0
            rel = se[k] / f_scale
        determined = bool(np.isfinite(se[k]) and rel <= 0.5 and not at_bound)
        if name == "yield_displacement":
            # Yielding within one sample of piston travel cannot be resolved (by the
            # best-sampled record).
            step = min(float(np.max(np.abs(r.v))) * r.dt for r in records)
            if p_hat[k] < step:
                determined = False
                warnings.append(
                    f"{current:g} A: yield displacement {p_hat[k]:.2g} m is below "
                    f"the piston travel per sample ({step:.2g} m): undetermined"
                )
        if at_bound:
            warnings.append(f"{current:g} A: {name} stuck at its bound ({p_hat[k]:.4g} {unit})")
        elif not determined and name != "yield_displacement":
            warnings.append(
                f"{current:g} A: {name} is poorly determined (relative standard error {rel:.0%})"
            )
        params[name] = FitParameter(
            name=name,
            value=float(p_hat[k]),
            stderr=float(se[k]),
            unit=unit,
            lower=float(lo_k),
            upper=float(hi_k),
            at_bound=at_bound,
            determined=determined,
        )
    nrmse = {}
    for rec in records:
        f = model_force(model, rec)
        nrmse[rec.name] = float(
            np.sqrt(np.mean((f + f0 - rec.force) ** 2))
            / np.sqrt(np.mean((rec.force - np.mean(rec.force)) ** 2))
        )
    if not ls.success:
        warnings.append(f"{current:g} A: least squares did not converge ({ls.message})")
    return BWFit(
        current_a=current,
        parameters=params,
        correlation=corr,
        nrmse=nrmse,
        model=model,
        force_offset_n=float(f0),
        n_eff_ratio=ratio,
        success=bool(ls.success),
        evaluations=int(nfev0 + ls.nfev),
        warnings=tuple(warnings),
    )


def current_model(fits: list[BWFit], degree: int = 2) -> dict[str, list[float]]:
    """Invariants as polynomials in current (least squares, degree <= levels - 1).

    Returns coefficients, highest power first (``numpy.polyval``), for
    hysteretic_force [N], log of yield_displacement [log m], shape [-] and
    viscous [N s/m].
    """
    i = np.array([f.current_a for f in fits])
    deg = min(degree, len(fits) - 1)
    out = {}
    for name in ("hysteretic_force", "yield_displacement", "shape", "viscous"):
        y = np.array([f.parameters[name].value for f in fits])
        if name == "yield_displacement":
            y = np.log(y)
        out[name] = np.polyfit(i, y, deg).tolist()
    return out


def model_at_current(coeffs: dict[str, list[float]], current: float) -> BoucWenParams:
    """Bouc-Wen parameters at any current from :func:`current_model` coefficients."""
    f_h = float(np.polyval(coeffs["hysteretic_force"], current))
    x_y = float(np.exp(np.polyval(coeffs["yield_displacement"], current)))
    r = float(np.clip(np.polyval(coeffs["shape"], current), -0.99, 0.99))
    c = max(float(np.polyval(coeffs["viscous"], current)), 0.0)
    return from_invariants(current, max(f_h, 0.0), x_y, r, c)


def dissipative_domain(
    lb: BoucWenParams,
    ub: BoucWenParams,
    frequency_hz: float = 18.85,
    amplitude_m: float = 1.8e-3,
    cycles: int = 3,
    fs: float = 20000.0,
):
    """Force bounds over one steady cycle of a sinusoidal piston motion (Fig. 21).

    Returns
    -------
    dict of arrays over the last cycle: ``time`` [s], ``displacement`` [m],
    ``velocity`` [m/s], ``force_lb`` and ``force_ub`` [N] (the 0 A and 1 A
    models of Eq. 13's dissipative domain).
    """
    t = np.arange(int(round(cycles * fs / frequency_hz))) / fs
    w = 2 * np.pi * frequency_hz
    x, v = amplitude_m * np.sin(w * t), amplitude_m * w * np.cos(w * t)
    last = t >= t[-1] - 1.0 / frequency_hz
    f_lb, _ = bw_response(lb, x, v, 1.0 / fs)
    f_ub, _ = bw_response(ub, x, v, 1.0 / fs)
    return {
        "time": t[last] - t[last][0],
        "displacement": x[last],
        "velocity": v[last],
        "force_lb": f_lb[last],
        "force_ub": f_ub[last],
    }
