"""Least-squares identification of the damper model family from damper records.

The classes are those of :mod:`vscreen.model.dampers`: ``eq11`` (Eq. 11),
``eq11tanh`` (Eq. 11 with a saturating viscous term) and ``spencer``
(Spencer et al. 1997). Eq. (11) is fitted as below; the richer classes start
from its optimum (each reduces to it, see their parameterisations at the
end of this docstring) and are refined by the same least squares, so they
never end worse than Eq. (11) on the training records.

Eq. (11) parameterisation. (alpha, beta, A, gamma) have an exact scale redundancy:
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

``eq11tanh``: the four Eq. (11) combinations plus ``tanh_force`` f_v [N] and
``tanh_velocity`` v_v [m/s] (log-scaled). Started from Eq. (11)'s optimum
with f_v a fraction of F_h taken from it (several starts, the best kept).

``spencer``: ``hysteretic_force`` alpha [N] (z saturating at 1),
``yield_displacement`` 1/A [m], ``shape`` beta/gamma [-], ``c0``, ``c1``
[N s/m] (log-scaled), ``k0``, ``k1`` [N/m]; its scale redundancy is fixed
as Eq. (11)'s. Started from Eq. (11)'s optimum with c1 a multiple of c
(Spencer's model with c1 -> inf and k0 = k1 = 0 is Eq. 11).

NRMSE, everywhere: RMS(prediction - measurement) / RMS(measurement -
mean(measurement)) over the record's window (the steady window of a sine,
the moving window of a sweep or random test).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.optimize import differential_evolution, least_squares

from vscreen.identification.agreement import yield_samples
from vscreen.identification.fitrecord import (
    FitResult,
    covariance,
    effective_ratio,
    fit_parameters,
    nrmse,
    residual_statistics,
)
from vscreen.model.boucwen import from_invariants
from vscreen.model.dampers import (
    MODEL_CLASSES,
    BoucWenPlayParams,
    BoucWenTanhParams,
    DamperModel,
    SpencerParams,
    periodic_response,
)
from vscreen.model.levels import LevelDependentModel, level_dependent_response

__all__ = [
    "CLASS_PARAMETERS",
    "DamperFit",
    "DamperRecordData",
    "INVARIANT_NAMES",
    "current_model",
    "fit_bouc_wen",
    "fit_damper",
    "model_at_level",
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
    level: np.ndarray | None = None
    """Commanded control level at each sample [A or V], for a record whose level changes
    during it (None: the record is at one level)."""


def model_force(model: DamperModel | LevelDependentModel, rec: DamperRecordData) -> np.ndarray:
    """A model's force along a record's motion [N]: started on its periodic loop, or,
    a level-dependent model (:mod:`vscreen.model.levels`), from rest along the
    record's commanded level."""
    if isinstance(model, LevelDependentModel):
        if rec.level is None:
            raise ValueError(f"{rec.name}: a level-dependent model needs the record's level")
        return level_dependent_response(model, rec.level, rec.x, rec.v, rec.dt)
    if rec.level is not None:
        raise ValueError(f"{rec.name}: its level changes; a model at one level cannot follow it")
    return periodic_response(model, rec.x, rec.v, rec.dt, rec.period)


@dataclass(frozen=True, kw_only=True)
class DamperFit(FitResult):
    """One model class fitted at one control level: a :class:`FitResult` and the model."""

    current_a: float
    """Control level [A, or V for a voltage-driven damper: the store's ``level_unit``]."""
    model: DamperModel
    """The model; for Eq. (11) with the scale fixed by p saturating at 1 (A = alpha + beta)."""
    model_class: str = "eq11"
    """Its class (a key of :data:`vscreen.model.dampers.MODEL_CLASSES`)."""
    force_offset_n: float
    """Fitted constant force offset [N] (0 when not fitted)."""
    record_nrmse: dict[str, float] = field(default_factory=dict)
    """Per record: NRMSE of the fitted force [-]."""
    holdout_nrmse: dict[str, float] = field(default_factory=dict)
    """Per training record: NRMSE of this class fitted without that record [-]."""
    heldout_nrmse: dict[str, float] = field(default_factory=dict)
    """Per ``--holdout`` record (never used for fitting): NRMSE [-]."""

    def predict(self, rec: DamperRecordData) -> np.ndarray:
        """Model force for a record's motion [N]."""
        return model_force(self.model, rec) + self.force_offset_n


INVARIANT_NAMES = ("hysteretic_force", "yield_displacement", "shape", "viscous")
"""The scale-free combinations of Eq. (11) that the fit identifies."""

CLASS_PARAMETERS = {
    "eq11": INVARIANT_NAMES,
    "eq11tanh": (*INVARIANT_NAMES, "tanh_force", "tanh_velocity"),
    "eq11play": (*INVARIANT_NAMES, "tanh_force", "tanh_velocity", "play_share", "play_gap"),
    "spencer": ("hysteretic_force", "yield_displacement", "shape", "c0", "c1", "k0", "k1"),
}
"""The identified parameters of each class (a force offset may be added to any)."""

_SPEC = {  # name: (unit, lower, upper, log-scaled in the search)
    "hysteretic_force": ("N", 1.0, 2e4, True),
    "yield_displacement": ("m", 1e-6, 5e-3, True),
    "shape": ("1", -0.99, 0.99, False),
    "viscous": ("N s/m", 0.0, 2e4, False),
    "n": ("1", 0.5, 4.0, False),
    "force_offset": ("N", -500.0, 500.0, False),
    "tanh_force": ("N", 0.0, 2e4, False),
    "tanh_velocity": ("m/s", 1e-4, 1.0, True),
    "play_share": ("1", 0.0, 0.95, False),
    "play_gap": ("m", 1e-6, 5e-3, True),
    "c0": ("N s/m", 1.0, 2e5, True),
    "level_lag": ("s", 1e-4, 0.5, True),
    "level_lag_down": ("s", 1e-4, 0.5, True),
    "c1": ("N s/m", 10.0, 1e7, True),
    "k0": ("N/m", 0.0, 1e6, False),
    "k1": ("N/m", 0.0, 1e6, False),
}
_SPENCER_MIN_YIELD = 1e-5
"""Spencer's yield displacement lower bound [m]. It dates from a substepped z; z is now
moved exactly (:func:`vscreen.model.dampers.spencer_advance`) and the bound only limits
the search (the UTFSM records' Spencer fits at 0 A and 1 A yield over 44 and 153 um)."""


_SPENCER_MAX_SHAPE = 1.0
"""Spencer's shape beta/gamma upper bound [-]: Spencer et al.'s own beta = gamma. In
Ikhouane & Rodellar's normalised form sigma = gamma / A = 1 / (1 + shape), shape <= 1
keeps sigma >= 1/2: a z loop that yields, so the force at a slow reversal still swings
by twice the hysteretic force within a few yield displacements (a yield stress, as an
MR fluid has). A thinner loop (shape > 1, 0 < sigma < 1/2; reversible, z = tanh(A w),
as shape -> inf) leaves the hysteresis to the series dashpot c1: free, the UTFSM fits
chose 25-63 and then predicted the authors' 0.29 Hz stroke at 1 A at 23 % NRMSE (10 %
bounded), its force building over 10 mm of travel instead of 1 mm (docs/identification.md)."""


_SCALED = {
    "hysteretic_force": "force",
    "tanh_force": "force",
    "force_offset": "force",
    "viscous": "damping",
    "c0": "damping",
    "c1": "damping",
    "k0": "stiffness",
    "k1": "stiffness",
    "yield_displacement": "length",
    "play_gap": "length",
}
"""Parameters whose upper search bound grows with the damper's size (:func:`data_scales`)."""

DESIGN_SCALES = {"force": 1e4, "damping": 2e4, "stiffness": 1e6, "length": 0.02}
"""The size of damper the bounds of ``_SPEC`` are made for: peak force [N], peak force
over peak piston speed [N s/m], over stroke amplitude [N/m], and stroke amplitude [m]
(a lab damper of up to ~10 kN, as the paper's and the UTFSM one)."""


HIGH = "_high"
"""Suffix of a parameter's value at the higher level, in a fit of two levels at once
(:mod:`vscreen.identification.level_fit`)."""


def base_name(name: str) -> str:
    """The parameter a name is of (``c0_high`` -> ``c0``)."""
    return name.removesuffix(HIGH)


def data_scales(records: list[DamperRecordData]) -> dict[str, float]:
    """How many times larger than :data:`DESIGN_SCALES` the records' damper is (>= 1).

    A 200 kN structural damper tested at 30 mm/s has a viscous coefficient of 10^6
    N s/m, 50 times the bound made for a 10 kN lab damper: its upper bounds (and the
    force offset's range) grow by these factors: the force bounds to twice the peak
    force, the damping bound to the peak force over the fastest record's peak speed
    (c v cannot exceed the force at the peak speed, so it never cuts a fit).
    """
    f = max(float(np.max(np.abs(r.force))) for r in records)
    v = max(float(np.max(np.abs(r.v))) for r in records)
    x = max(float(np.max(np.abs(r.x - np.mean(r.x)))) for r in records)
    size = {
        "force": f,
        "damping": f / max(v, 1e-12),
        "stiffness": f / max(x, 1e-12),
        "length": x,
    }
    return {k: max(1.0, size[k] / DESIGN_SCALES[k]) for k in DESIGN_SCALES}


def _bounds(kind: str, name: str, scales: dict[str, float] | None = None) -> tuple[float, float]:
    """Search bounds of parameter ``name`` in class ``kind`` [its unit], grown by
    ``scales`` (:func:`data_scales`) for a damper larger than the defaults are made for."""
    name = base_name(name)
    lo, hi = _SPEC[name][1], _SPEC[name][2]
    if scales and name in _SCALED:
        k = scales[_SCALED[name]]
        lo, hi = (k * lo if name == "force_offset" else lo), k * hi
    if kind == "spencer" and name == "yield_displacement":
        lo = _SPENCER_MIN_YIELD
    if kind == "spencer" and name == "shape":
        hi = _SPENCER_MAX_SHAPE
    return lo, hi


def _build(kind: str, level: float, d: dict[str, float]) -> DamperModel:
    """The model of class ``kind`` from its identified parameters ``d``."""
    d = {k: float(v) for k, v in d.items()}
    if kind == "spencer":
        A = 1.0 / d["yield_displacement"]
        r = d["shape"]
        return SpencerParams(
            current=level,
            alpha=d["hysteretic_force"],
            c0=d["c0"],
            k0=d["k0"],
            c1=d["c1"],
            k1=d["k1"],
            A=A,
            gamma=A / (1.0 + r),
            beta=r * A / (1.0 + r),
            n=2.0,
        )
    bw = from_invariants(level, *(d[k] for k in INVARIANT_NAMES), d.get("n", 2.0))
    if kind in ("eq11tanh", "eq11play"):
        tanh = BoucWenTanhParams(bw=bw, f_v=d["tanh_force"], v_v=d["tanh_velocity"])
        if kind == "eq11play":
            return BoucWenPlayParams(base=tanh, share=d["play_share"], gap=d["play_gap"])
        return tanh
    return bw


@dataclass(frozen=True)
class _Problem:
    """The weighted least-squares problem of one current level, in search coordinates u."""

    records: list[DamperRecordData]
    current: float
    names: tuple[str, ...]
    kind: str = "eq11"
    unit: str = "A"

    @cached_property
    def logs(self) -> np.ndarray:
        return np.array([_SPEC[base_name(k)][3] for k in self.names])

    @cached_property
    def f_scale(self) -> float:
        f = np.concatenate([r.force for r in self.records])
        return max(float(np.sqrt(np.mean(f**2))), 1e-9)

    @cached_property
    def weights(self) -> list[float]:
        # each record weighs the same in the one mean-squared error
        return [1.0 / math.sqrt(r.force.size) for r in self.records]

    @property
    def label(self) -> str:
        """Prefix of the fit's warnings."""
        return f"{self.current:g} {self.unit}: "

    def to_u(self, p) -> np.ndarray:
        return np.array([math.log(v) if lg else v for v, lg in zip(p, self.logs, strict=True)])

    def physical(self, u) -> np.ndarray:
        return np.array([math.exp(a) if lg else a for a, lg in zip(u, self.logs, strict=True)])

    @cached_property
    def scales(self) -> dict[str, float]:
        return data_scales(self.records)

    def lower(self) -> list[float]:
        return [_bounds(self.kind, k, self.scales)[0] for k in self.names]

    def upper(self) -> list[float]:
        return [_bounds(self.kind, k, self.scales)[1] for k in self.names]

    def bounds_u(self) -> tuple[np.ndarray, np.ndarray]:
        return self.to_u(self.lower()), self.to_u(self.upper())

    def unpack(self, u) -> tuple[DamperModel, float]:
        d = dict(zip(self.names, self.physical(u), strict=True))
        return _build(self.kind, self.current, d), d.get("force_offset", 0.0)

    def raw_residuals(self, model: DamperModel, f0: float) -> list[np.ndarray]:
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


def _summarise(prob: _Problem, ls, u0: np.ndarray, nfev: int) -> DamperFit:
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
    label = prob.label
    warnings = []
    if not np.all(np.isfinite(se)):
        warnings.append(f"{label}the fit is singular (J^T J not invertible); no standard errors")
    # A yield passed within one sample after the reversals of every record is not
    # resolved by any of them (the best-resolved record decides)
    x_y = p_hat[names.index("yield_displacement")]
    resolved = max(yield_samples(r.x, r.v, x_y) for r in prob.records)
    unresolved = {}
    if resolved < 1.0:
        unresolved["yield_displacement"] = (
            f"yield displacement {x_y:.2g} m is travelled within one sample after the "
            f"piston's reversals in every record ({resolved:.1f} samples, median over "
            "the reversals of the best-resolved record): undetermined"
        )
    params, pw = fit_parameters(
        names,
        p_hat,
        se,
        units=[_SPEC[base_name(k)][0] for k in names],
        lower=prob.lower(),
        upper=prob.upper(),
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
    return DamperFit(
        parameters=params,
        correlation=corr,
        **residual_statistics(ls.fun, raw_all, force, n_eff, len(names)),
        success=bool(ls.success),
        message=str(ls.message),
        nfev=int(nfev + ls.nfev),
        warnings=tuple(warnings),
        current_a=prob.current,
        model=model,
        model_class=prob.kind,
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
    unit: str = "A",
    warm: DamperFit | None = None,
) -> DamperFit:
    """Fit Eq. (11) jointly to the records of one current level.

    Parameters
    ----------
    records : the excitation cases measured at this current
    current : the current level [A]
    free_n : fit the exponent n too (default n = 2, Table 1)
    offset : fit a constant force offset (real dampers: gas pre-load, load-cell zero)
    seed : seed of the differential-evolution start
    maxiter : generations of the differential evolution
    unit : unit of the level in messages (A, or V for a voltage-driven damper)
    warm : an Eq. (11) fit of overlapping records (leave-one-out: the fit to all
        of them) whose optimum starts the local refinement, instead of the
        global search
    """
    names = (*INVARIANT_NAMES, *(["n"] if free_n else []), *(["force_offset"] if offset else []))
    prob = _Problem(list(records), current, names, unit=unit)
    lo, hi = prob.bounds_u()
    if warm is not None:
        x0, nfev0 = _warm_start(prob, warm), 0
    elif free_n:
        # the global search runs with n = 2 (closed-form steps, ~100x cheaper than
        # the numerical ones of a general n); n is then freed from that optimum
        start = fit_bouc_wen(records, current, offset=offset, seed=seed, maxiter=maxiter, unit=unit)
        x0 = np.clip(prob.to_u([start.values.get(k, 2.0) for k in names]), lo, hi)
        nfev0 = start.nfev
    else:
        x0, nfev0 = _global_start(prob, seed, maxiter)
    return _refine(prob, [x0], nfev0, max_nfev=2000, tol=1e-12)


def _warm_start(prob: _Problem, warm: DamperFit) -> np.ndarray:
    """``warm``'s optimum in ``prob``'s search coordinates, inside its bounds (a
    parameter ``warm`` lacks: its default, n = 2 and no offset)."""
    d = {"n": 2.0, "force_offset": 0.0, **warm.values}
    lo, hi = prob.bounds_u()
    return np.clip(prob.to_u([d[k] for k in prob.names]), lo, hi)


def _refine(
    prob: _Problem, starts: list[np.ndarray], nfev0: int, max_nfev: int, tol: float = 1e-10
) -> DamperFit:
    """Bounded least squares from each start (search coordinates); the lowest cost kept."""
    lo, hi = prob.bounds_u()
    span = hi - lo
    best = None
    for u0 in starts:
        # strictly inside the bounds: trf needs a feasible interior start
        u0 = np.clip(u0, lo + 1e-9 * span, hi - 1e-9 * span)
        ls = least_squares(
            prob.residuals,
            u0,
            bounds=(lo, hi),
            x_scale="jac",
            method="trf",
            xtol=tol,
            ftol=tol,
            gtol=tol,
            max_nfev=max_nfev,
        )
        nfev0 += ls.nfev
        if best is None or ls.cost < best[0].cost:
            best = (ls, u0)
    return _summarise(prob, best[0], best[1], nfev0)


def fit_damper(
    records: list[DamperRecordData],
    current: float,
    kind: str = "eq11",
    offset: bool = False,
    free_n: bool = False,
    seed: int = 0,
    start: DamperFit | None = None,
    unit: str = "A",
    warm: DamperFit | None = None,
    tanh: DamperFit | None = None,
) -> DamperFit:
    """Fit one class of the family jointly to the records of one control level.

    Parameters
    ----------
    records : the excitation cases measured at this level
    current : the control level [A or V]
    kind : ``eq11``, ``eq11tanh``, ``eq11play`` or ``spencer``
    offset : fit a constant force offset (real dampers: gas pre-load, load-cell zero)
    free_n : Eq. (11) only: fit the exponent n too
    seed : seed of Eq. (11)'s differential-evolution start
    start : an Eq. (11) fit of the same records to start from (fitted when None)
    unit : unit of the level in messages (A, or V for a voltage-driven damper)
    warm : a fit of this class to overlapping records (leave-one-out: the fit to
        all of them) whose optimum starts a local refinement too: for Eq. (11)
        instead of the global search, for the others beside the standard
        starts from ``start`` (the lowest objective kept)
    tanh : eq11play only: the eq11tanh fit of the same records that its starts come from
        (fitted from ``start`` when None)
    """
    if kind not in MODEL_CLASSES:
        raise ValueError(f"unknown damper model class {kind!r} ({', '.join(MODEL_CLASSES)})")
    if kind == "eq11":
        return fit_bouc_wen(
            records, current, free_n=free_n, offset=offset, seed=seed, unit=unit, warm=warm
        )
    names = (*CLASS_PARAMETERS[kind], *(["force_offset"] if offset else []))
    prob = _Problem(list(records), current, names, kind, unit)
    base = start or fit_bouc_wen(records, current, offset=offset, seed=seed, unit=unit)
    b = base.values
    f_h, x_y, r, c = (b[k] for k in INVARIANT_NAMES)
    vmax = max(float(np.max(np.abs(rec.v))) for rec in records)
    common = {
        "yield_displacement": max(x_y, _SPENCER_MIN_YIELD),
        "shape": float(np.clip(r, -0.9, 0.9)),
    }
    common["force_offset"] = b.get("force_offset", 0.0)
    starts = []
    if kind == "eq11play":
        # from eq11tanh's optimum (the play's limit): the share and the gap on a grid
        # spanning the plateaus of the UTFSM records (20-35 %, 0.3 mm)
        if tanh is None:
            tanh = fit_damper(records, current, "eq11tanh", offset=offset, start=base, unit=unit)
        for share in (0.15, 0.35):
            for gap in (1e-4, 4e-4):
                d = {**tanh.values, "play_share": share, "play_gap": gap}
                starts.append(prob.to_u([d[k] for k in names]))
    elif kind == "eq11tanh":
        for share in (0.2, 0.5):
            for knee in (0.05, 0.3):
                d = {
                    **common,
                    "hysteretic_force": (1 - share) * f_h,
                    "viscous": c,
                    "tanh_force": share * f_h,
                    "tanh_velocity": knee * vmax,
                }
                starts.append(prob.to_u([d[k] for k in names]))
    else:
        for ratio in (3.0, 30.0):
            d = {**common, "hysteretic_force": f_h, "c0": max(c, 2.0), "c1": ratio * max(c, 2.0)}
            d |= {"k0": 0.0, "k1": 0.0}
            starts.append(prob.to_u([d[k] for k in names]))
    if warm is not None:
        starts.insert(0, _warm_start(prob, warm))
    return _refine(prob, starts, base.nfev, max_nfev=100 * len(names))


_LOG_IN_LEVEL = {"yield_displacement", "tanh_velocity", "c1", "play_gap"}
"""Parameters interpolated in level as their logarithm (they span decades)."""
MONOTONE_IN_LEVEL = {"hysteretic_force", "viscous", "tanh_force", "c0"}
"""Parameters the field can only raise (MR fluid's yield stress and plastic viscosity
grow with the coil's current, and so with its voltage): kept non-decreasing in level."""


def current_model(fits: list[DamperFit], degree: int = 2) -> dict[str, list[float]]:
    """The class's parameters as polynomials in the control level (least squares,
    degree <= levels - 1).

    Parameters of :data:`MONOTONE_IN_LEVEL` are kept non-decreasing over the
    identified range (a line, or the mean, where the quadratic is not).
    Returns coefficients, highest power first (``numpy.polyval``), of each
    identified parameter of the fits' class (:data:`CLASS_PARAMETERS`; the
    exponent n too when Eq. 11's was freed), of the logarithm for
    yield_displacement, tanh_velocity and c1 (:func:`model_at_level`
    evaluates them; :func:`vscreen.model.boucwen.model_at_current` does for
    Eq. 11).
    """
    i = np.array([f.current_a for f in fits])
    deg = min(degree, len(fits) - 1)
    kind = fits[0].model_class
    names = [*CLASS_PARAMETERS[kind], *(["n"] if all("n" in f.parameters for f in fits) else [])]
    grid = np.linspace(i.min(), i.max(), 101)
    out = {}
    for name in names:
        y = np.array([f.parameters[name].value for f in fits])
        if name in _LOG_IN_LEVEL:
            y = np.log(y)
        c = np.polyfit(i, y, deg)
        # a force that the field raises must not fall between identified levels:
        # the quadratic, else a line, else the mean
        for d in range(deg - 1, -1, -1):
            if name not in MONOTONE_IN_LEVEL or np.all(np.diff(np.polyval(c, grid)) >= 0):
                break
            c = np.polyfit(i, y, d)
        out[name] = np.asarray(c, float).tolist()
    return out


def model_at_level(kind: str, coeffs: dict[str, list[float]], level: float) -> DamperModel:
    """The level-dependent model of class ``kind`` at any level (:func:`current_model`).

    Each parameter is its polynomial at ``level``, kept within the fit's
    bounds (forces, dampings and stiffnesses nonnegative); those that grow with the
    damper's size (:func:`data_scales`) only from below.
    """
    d = {}
    for name, c in coeffs.items():
        value = float(np.polyval(c, level))
        value = math.exp(value) if name in _LOG_IN_LEVEL else value
        lo, hi = _bounds(kind, name)
        if name in _SCALED:
            lo, hi = (-math.inf if name == "force_offset" else lo), math.inf
        d[name] = min(max(value, lo), hi)
    return _build(kind, level, d)
