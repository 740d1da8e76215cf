"""One fit record for every estimator: parameters with uncertainty, residual statistics.

Modelled on lmfit's ``Parameter`` and ``MinimizerResult``: each identified
parameter carries its value, standard error, unit, bounds, initial value and
two flags; the fit carries the correlation matrix with the parameter names,
the residual statistics (RMS, NRMSE, n, n_eff, chi-square, AIC, BIC), the
optimiser's message, and :meth:`FitResult.fit_report` prints it all.

Definitions, used by every estimator:

- Covariance: the sandwich ``B (J^T diag(var) J) B`` with ``B = (J^T J)^-1``,
  ``J`` the Jacobian of the minimised residual vector in the physical
  parameters and ``var`` the variance of each residual under the estimator's
  noise model, multiplied by ``n / n_eff``: model error is correlated in time,
  and ``n_eff`` is the number of independent residuals it leaves
  (:func:`covariance`).
- NRMSE: RMS(prediction - measurement) / RMS(measurement - mean(measurement)).
- chi-square: the sum of squares of the minimised (weighted) residual vector;
  ``AIC = n_eff ln(chi2 / n) + 2 k`` and ``BIC = n_eff ln(chi2 / n) + k ln(n_eff)``
  for k parameters: the Gaussian likelihood of n_eff independent residuals.
- At a bound: within 1e-6 of the bound interval's width from either end.
- Determined: a finite standard error at most :data:`POORLY_DETERMINED` of the
  parameter's scale (its magnitude, unless the estimator names another scale,
  e.g. the force scale for a force offset that may well be zero), and not at
  a bound; where the fit has leave-one-case-out refits (three cases or more),
  also a case standard error (:func:`jackknife_stderr`) at most that share of
  its magnitude (:func:`with_case_stderr`). The residuals' standard error
  sees the noise and the model error of these records; the case one sees
  how the estimate moves from case to case, which is what a prediction of
  another case meets.
"""

from __future__ import annotations

import dataclasses as dc
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from vscreen.model.records import JsonRecord

__all__ = [
    "POORLY_DETERMINED",
    "FitParameter",
    "FitResult",
    "MIN_CASES",
    "covariance",
    "effective_ratio",
    "fit_parameters",
    "jackknife_stderr",
    "nrmse",
    "residual_statistics",
    "with_case_stderr",
]

POORLY_DETERMINED = 0.25
"""Relative standard error above which a parameter is reported as poorly determined [-]:
its 95 % interval is then wider than +-50 % of its value."""


@dataclass(frozen=True)
class FitParameter(JsonRecord):
    """An identified value with its uncertainty; value, stderr and bounds in ``unit``."""

    name: str
    value: float
    stderr: float
    unit: str
    lower: float
    upper: float
    initial: float
    at_bound: bool
    determined: bool
    case_stderr: float | None = None
    """Delete-one-case jackknife standard error, in ``unit``: the spread of the refits
    that each leave one excitation case out (systematic case-to-case differences
    included, which ``stderr`` is not); None with fewer than :data:`MIN_CASES` cases."""

    @property
    def relative_stderr(self) -> float:
        """stderr / |value| [-] (inf for a zero value)."""
        return self.stderr / abs(self.value) if self.value else math.inf


@dataclass(frozen=True, kw_only=True)
class FitResult(JsonRecord):
    """A least-squares fit: parameters, correlations and residual statistics."""

    parameters: dict[str, FitParameter]
    correlation: np.ndarray
    """Correlation matrix of the parameters, in the order of ``parameters`` [-]."""
    n: int
    """Number of residuals [-]."""
    n_eff: float
    """Effective number of independent residuals (correlated model error) [-]."""
    rms: float
    """RMS of the unweighted residuals, in the unit of the data."""
    nrmse: float
    """RMS(prediction - measurement) / RMS(measurement - its mean) [-]."""
    chi2: float
    """Sum of squares of the minimised (weighted) residual vector [-]."""
    aic: float
    bic: float
    success: bool
    message: str
    nfev: int
    """Model evaluations, global search included [-]."""
    warnings: tuple[str, ...] = field(default=())
    joint_variables: int = 0
    """Variables of the fit these statistics are of, where that is more than the
    parameters listed [-]: one level's share of a fit over several levels (its n,
    chi2, AIC and BIC are the joint fit's). 0: one per parameter listed."""

    @property
    def nvarys(self) -> int:
        """Variables of the fit that the residual statistics are of [-]."""
        return self.joint_variables or len(self.parameters)

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names, in the order of the correlation matrix."""
        return tuple(self.parameters)

    @property
    def values(self) -> dict[str, float]:
        """Parameter values by name (each in its parameter's unit)."""
        return {k: p.value for k, p in self.parameters.items()}

    @property
    def redchi(self) -> float:
        """chi2 / (n - k) [-]."""
        return self.chi2 / max(self.n - self.nvarys, 1)

    def correlations(self, min_abs: float = 0.1) -> dict[tuple[str, str], float]:
        """Named correlations with |C| >= ``min_abs``, largest first."""
        out = {}
        names = self.names
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                c = float(self.correlation[i, j])
                if np.isfinite(c) and abs(c) >= min_abs:
                    out[(names[i], names[j])] = c
        return dict(sorted(out.items(), key=lambda kv: -abs(kv[1])))

    def fit_report(self, min_correl: float = 0.1) -> str:
        """A text report of the fit, in the manner of lmfit's ``fit_report``."""
        lines = [
            "[[Fit Statistics]]",
            f"    # function evals   = {self.nfev}",
            f"    # data points      = {self.n}",
            f"    # effective points = {self.n_eff:.1f}",
            f"    # variables        = {self.nvarys}"
            + (
                f" (the joint fit's; {len(self.parameters)} listed here)"
                if self.nvarys != len(self.parameters)
                else ""
            ),
            f"    chi-square         = {self.chi2:.6g}",
            f"    reduced chi-square = {self.redchi:.6g}",
            f"    Akaike info crit   = {self.aic:.6g}",
            f"    Bayesian info crit = {self.bic:.6g}",
            f"    RMS residual       = {self.rms:.6g}",
            f"    NRMSE              = {self.nrmse:.4%}",
            f"    converged          = {self.success} ({self.message})",
            "[[Variables]]",
        ]
        width = max((len(k) for k in self.parameters), default=0)
        for p in self.parameters.values():
            rel = f" ({p.relative_stderr:.2%})" if math.isfinite(p.relative_stderr) else ""
            rel += f" (cases +/- {p.case_stderr:.3g})" if p.case_stderr is not None else ""
            flags = ("  at bound" if p.at_bound else "") + (
                "" if p.determined else "  poorly determined"
            )
            lines.append(
                f"    {p.name + ':':<{width + 1}} {p.value:.6g} +/- {p.stderr:.3g}{rel} {p.unit}"
                f" (init = {p.initial:.6g}, bounds [{p.lower:.4g}, {p.upper:.4g}]){flags}"
            )
        corr = self.correlations(min_correl)
        if corr:
            lines.append(f"[[Correlations]] (unreported correlations are < {min_correl:.3f})")
            for (a, b), c in corr.items():
                lines.append(f"    C({a}, {b}) = {c:+.4f}")
        for w in self.warnings:
            lines.append(f"    warning: {w}")
        return "\n".join(lines)


def effective_ratio(residual: np.ndarray) -> float:
    """n_eff / n from the lag-1 autocorrelation rho of the residuals: (1 - rho)/(1 + rho)."""
    r = np.asarray(residual, float) - np.mean(residual)
    den = float(np.dot(r, r))
    if den == 0:
        return 1.0
    rho = float(np.dot(r[1:], r[:-1]) / den)
    rho = min(max(rho, 0.0), 0.999)
    return (1.0 - rho) / (1.0 + rho)


def covariance(
    jac: np.ndarray, var, n: int, n_eff: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parameter covariance, standard errors and correlation matrix of a least-squares optimum.

    Parameters
    ----------
    jac : Jacobian of the minimised residual vector in the physical parameters
    var : variance of each residual under the noise model (scalar or per residual)
    n, n_eff : number of residuals and of independent ones (the covariance is
        inflated by n / n_eff)

    Returns
    -------
    covariance, standard errors, correlation; infinite errors and NaN
    correlations when J^T J is singular.
    """
    k = jac.shape[1]
    try:
        bread = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return np.full((k, k), np.nan), np.full(k, np.inf), np.full((k, k), np.nan)
    var = np.broadcast_to(np.asarray(var, float), (jac.shape[0],))
    cov = bread @ (jac.T * var) @ jac @ bread * (n / n_eff)
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    return cov, se, corr


MIN_CASES = 3
"""Excitation cases below which no case standard error is given [-]."""


def jackknife_stderr(folds: list[Mapping[str, float]]) -> dict[str, float]:
    """Delete-one jackknife standard error of each parameter over m leave-one-out refits:
    sqrt((m - 1) / m * sum_j (theta_j - mean theta)^2)."""
    m = len(folds)
    names = set.intersection(*(set(f) for f in folds)) if folds else set()
    out = {}
    for k in names:
        v = np.array([f[k] for f in folds], float)
        out[k] = float(np.sqrt((m - 1) / m * np.sum((v - v.mean()) ** 2)))
    return out


def with_case_stderr(
    fit, folds: list[Mapping[str, float]], label: str = "", skip: tuple[str, ...] = ()
):
    """``fit`` with each parameter's :attr:`FitParameter.case_stderr` from its
    leave-one-case-out refits ``folds``; a parameter whose case standard error exceeds
    :data:`POORLY_DETERMINED` of its magnitude is not determined by these cases, with a
    warning (``skip``: nuisance parameters that may differ between cases, such as a
    load cell's offset, left unjudged)."""
    if len(folds) < MIN_CASES:
        return fit
    se = jackknife_stderr(folds)
    params, warnings = {}, list(fit.warnings)
    for k, p in fit.parameters.items():
        s = se.get(k)
        weak = (
            s is not None
            and k not in skip
            and p.determined
            and not s <= POORLY_DETERMINED * abs(p.value)
        )
        if weak:
            unit = "" if p.unit in ("", "1") else f" {p.unit}"
            by = f"{s / abs(p.value):.0%}" if p.value else f"{s:.3g}{unit} about 0"
            warnings.append(
                f"{label}{k} moves by {by} between the fits that leave one case out (case "
                f"standard error {s:.3g}{unit}, against {p.stderr:.2g} from the residuals): "
                "undetermined by these cases"
            )
        params[k] = dc.replace(p, case_stderr=s, determined=p.determined and not weak)
    return dc.replace(fit, parameters=params, warnings=tuple(warnings))


def nrmse(prediction: np.ndarray, measurement: np.ndarray) -> float:
    """RMS(prediction - measurement) / RMS(measurement - mean(measurement)) [-]."""
    m = np.asarray(measurement, float)
    den = float(np.sqrt(np.mean((m - np.mean(m)) ** 2)))
    num = float(np.sqrt(np.mean((np.asarray(prediction, float) - m) ** 2)))
    return num / den if den > 0 else math.inf


def fit_parameters(
    names,
    values,
    stderr,
    *,
    units,
    lower,
    upper,
    initial,
    scale=None,
    unresolved: Mapping[str, str] | None = None,
    label: str = "",
) -> tuple[dict[str, FitParameter], list[str]]:
    """Parameter records with the one rule for "at a bound" and "determined".

    ``scale`` (optional, per parameter; None entries use |value|) is what the
    standard error is judged against. ``unresolved`` names parameters the
    estimator knows the data cannot resolve, with the reason: they are not
    determined and their warning gives that reason. ``label`` prefixes the warnings.

    Returns
    -------
    the records by name, and a warning for each parameter at a bound or
    poorly determined.
    """
    params, warnings = {}, []
    scale = [None] * len(names) if scale is None else list(scale)
    unresolved = unresolved or {}
    for k, name in enumerate(names):
        v, se, lo, hi = float(values[k]), float(stderr[k]), float(lower[k]), float(upper[k])
        tol = 1e-6 * (hi - lo) if math.isfinite(hi - lo) else 1e-6 * max(abs(v), 1.0)
        at_bound = bool(abs(v - lo) <= tol or abs(hi - v) <= tol)
        ref = abs(v) if scale[k] is None else float(scale[k])
        rel = se / ref if ref > 0 else math.inf
        determined = bool(math.isfinite(se) and rel <= POORLY_DETERMINED and not at_bound)
        if name in unresolved:
            determined = False
            warnings.append(f"{label}{unresolved[name]}")
        elif at_bound:
            unit = "" if units[k] in ("", "1") else f" {units[k]}"
            warnings.append(f"{label}{name} stuck at its bound ({v:.4g}{unit})")
        elif not determined:
            warnings.append(
                f"{label}{name} is poorly determined: {v:.4g} +- {se:.2g} {units[k]}"
                f" (relative standard error {rel:.0%})"
            )
        params[name] = FitParameter(
            name=name,
            value=v,
            stderr=se,
            unit=units[k],
            lower=lo,
            upper=hi,
            initial=float(initial[k]),
            at_bound=at_bound,
            determined=determined,
        )
    return params, warnings


def residual_statistics(
    fun: np.ndarray,
    residual: np.ndarray,
    measurement: np.ndarray,
    n_eff: float,
    k: int,
) -> dict[str, float]:
    """The residual fields of :class:`FitResult`.

    Parameters
    ----------
    fun : the minimised (weighted) residual vector
    residual : the unweighted residuals (prediction - measurement), data unit
    measurement : the data they are residuals of
    n_eff : effective number of independent residuals
    k : number of fitted parameters
    """
    n = int(np.size(fun))
    chi2 = float(np.dot(fun, fun))
    ll = n_eff * math.log(chi2 / n) if chi2 > 0 else -math.inf
    return {
        "n": n,
        "n_eff": float(n_eff),
        "rms": float(np.sqrt(np.mean(np.square(residual)))),
        "nrmse": nrmse(np.asarray(measurement) + np.asarray(residual), measurement),
        "chi2": chi2,
        "aic": ll + 2 * k,
        "bic": ll + k * math.log(max(n_eff, 1.0)),
    }
