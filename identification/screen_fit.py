"""Suspension stiffness and damping from the resonance passages (Sec. 2.4, 3.3).

Second part of the screen estimator. A time-domain fit of the 19 Hz oscillation
over 25 s fails on phase drift: a 0.1 % error in the exciter speed puts the
simulation half a cycle off within a few seconds. Envelopes carry no phase.
The run-down sweeps the exciter frequency through the riddle's resonances, so
the displacement envelopes over time are, in effect, the frequency response:
the time of each peak tells the stiffness, its height and width the damping.

So: the motor is identified first (:mod:`motor_fit`: switch times, f_alpha_m
from the run-down speed, the exciter phase); then for candidate (k_sx, k_sz,
c_xs, c_zs, c_phi, f_phi, f_alpha_m) the run is simulated, the displacements
at every sensor go through the same Eq. (8) conditioning as the measurement,
and the Hilbert envelopes over the run-down and the free decay are matched to
the measured ones, together with the run-down speed, by bounded least squares
in log parameters (:func:`fit_screen`).

Each channel's envelope is divided by its own nominal plateau, which removes
that sensor's gain error exactly. Averaging the sensors first would not: with
gains a few per cent apart, the average picks up a share of the pitch motion,
whose resonance peaks ten times above its plateau, and that biases c_xs by
tens of per cent. The pitch mode's passage (about 5 Hz) carries c_phi; the dry
friction f_phi shows mainly as the amplitude dependence of the pitch peak and
the linear (not exponential) end of the free decay, so it is the least
determined of the seven, and its standard error says so.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses as dc
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from vscreen.identification.fitrecord import (
    FitParameter,
    FitResult,
    covariance,
    fit_parameters,
    residual_statistics,
)
from vscreen.identification.motor_fit import (
    MotorFit,
    debiased_switch_off,
    exciter_speed,
    fit_motor_friction,
    locked_state,
    match_exciter_phase,
    ramp_switch_on,
    resolve_turn,
)
from vscreen.model.filters import FilterSettings, double_integrate_fft
from vscreen.model.frequency import linear_modes
from vscreen.model.host import usable_cpus
from vscreen.model.kinematics import point_acceleration
from vscreen.model.params import ModelParams, field_info
from vscreen.model.screen import static_equilibrium
from vscreen.model.signals import envelope
from vscreen.model.simulator import RunState, Scenario, simulate

__all__ = [
    "FITTED",
    "ScreenFit",
    "at_sensors",
    "combine_runs",
    "fit_screen",
    "rebias_switch_off",
    "fitted_unit",
    "fitted_value",
    "with_fitted",
]

FITTED = ("k_sx", "k_sz", "c_xs", "c_zs", "c_phi", "f_phi", "f_alpha_m")
"""The parameters the screen fit identifies: six of ``ModelParams.screen`` and the
motor's ``f_alpha_m``."""
_GROUP = {"f_alpha_m": "motor"}  # the others are fields of ModelParams.screen
BOUND_FACTOR = 3.0
"""Each fitted parameter is searched within [start / 3, start * 3], that box moved
to a parameter a pass ends at a bound of (:func:`_recentred`)."""
MAX_PASSES = 8
"""Least-squares passes of :func:`fit_screen` at most (each from the last one's end,
while the last lowered the objective by 1e-3 of it; one left as a crawl counts).
Most fits end after two or three; screen E of benchmarks/screens (seed 77, run 1
alone, from its passage start) took six, the first three ending at objectives 159,
158 and 97 with the stiffnesses 10-15 % off, the fourth at 10.7, in the truth's
basin."""
REBIAS_S = 0.002
"""A switch-off estimate that the kink's bias measured on the identified suspension
moves by more than this [s] is refitted at the moved one (:func:`rebias_switch_off`)."""

SWITCH_STEP_S = 0.005
"""Step [s] of the central difference in an estimated switch-off that its column in
the covariance is taken with (the envelopes are smoothed over 50 ms)."""

ROBUST_SCALE = 0.005
"""Residual [plateau, half-Hz] beyond which the fit's soft-L1 loss grows linearly.
A material impact on the deck rings for 10 ms and, double-integrated, lifts its
sensor's envelopes by up to 30 % for a few tenths of a second; with squares, one
such spike near a resonance peak moved c_xs by 10-20 %. The impacts ingest finds
are left out (:data:`IMPACT_WINDOW_S`); this bounds what they miss. Noise and
model error stay below it."""


def fitted_value(params: ModelParams, name: str) -> float:
    """Value of one of :data:`FITTED` in a parameter record (its field's unit)."""
    return getattr(getattr(params, _GROUP.get(name, "screen")), name)


def fitted_unit(name: str) -> str:
    """Unit of one of :data:`FITTED`, from the parameter record's field metadata."""
    return field_info(type(getattr(ModelParams(), _GROUP.get(name, "screen"))), name)["unit"]


def with_fitted(params: ModelParams, values: dict[str, float]) -> ModelParams:
    """``params`` with some of :data:`FITTED` replaced."""
    groups: dict[str, dict[str, float]] = {}
    for k, v in values.items():
        groups.setdefault(_GROUP.get(k, "screen"), {})[k] = float(v)
    return dc.replace(
        params, **{g: dc.replace(getattr(params, g), **kv) for g, kv in groups.items()}
    )


DAMPED_DOFS = {"x": "c_xs", "z": "c_zs", "phi": "c_phi"}
"""Each linear mode and the damping coefficient that mostly sets its damping ratio."""


def table1_suspension(params: ModelParams) -> ModelParams:
    """``params`` with Table 1's suspension as the start for a machine unlike Table 1's:
    its k_sx, k_sz, f_phi and f_alpha_m, and the c_xs, c_zs, c_phi that give this
    machine's linear modes Table 1's damping ratios (x 0.113, z 0.102, phi 0.040).

    Table 1's damping coefficients themselves damp a heavier or wider riddle's
    modes less: on 600 kg with springs 1.8 m apart (benchmarks/screens/g.toml) the
    pitch at 0.005 for a truth of 0.044, so the start's pitch passage dwarfed the
    measured one, and each run's fit from there ended in another minimum (one run
    alone: k_sz -82 %, c_phi -77 %, objective 18 against 0.11 at the truth). On
    Table 1's machine this is Table 1's suspension exactly.
    """
    table1 = ModelParams()
    p = with_fitted(params, {k: fitted_value(table1, k) for k in FITTED})
    target = linear_modes(table1)
    for _ in range(8):  # each c mostly sets one mode's ratio: a few rounds converge
        now = linear_modes(p)
        scale = {d: target[d].damping_ratio / now[d].damping_ratio for d in DAMPED_DOFS}
        if all(abs(v - 1.0) < 1e-3 for v in scale.values()):
            break
        p = with_fitted(
            p,
            {
                c: fitted_value(p, c) * float(np.clip(scale[d], 0.2, 5.0))
                for d, c in DAMPED_DOFS.items()
            },
        )
    return p


def at_sensors(params: ModelParams, sensors) -> ModelParams:
    """``params`` with the averaged location (l_a, h_a) at the mean of the sensors'
    positions ``[(l, h, ...), ...]`` [m], where the averaged accelerations that give
    the exciter's speed and phase are measured (Table 1's is its own sensors')."""
    pos = np.array([s[:2] for s in sensors], float)
    return dc.replace(params, l_a=float(pos[:, 0].mean()), h_a=float(pos[:, 1].mean()))


REPLAY_SUBSTEPS = 2.0
"""RK4 steps per sample in the fit's replays (2 kHz): the normalised envelopes stay
within 2e-4 of 4 kHz ones (screens A, B), far under the fit's noise, at half the
cost."""
CONDITION_MARGIN_S = 1.5
"""The replays start (from the phase-locked state) and are conditioned (Eq. 8,
as one frequency response: :func:`~vscreen.model.filters.double_integrate_fft`)
this long before the nominal plateau that normalises the envelopes, their
accelerations tapered in over the first two thirds of it, so that the transform
sees a signal that starts at rest: the normalised envelopes of the run-down are
then within 1e-4 of the whole run's conditioned with the forward-backward
filters (RMS 7e-6). The filters needed 3 s (their start transient); with the
transform 1.5 s did as well: the twin's values within 0.05 points of 3 s's,
screens A and B from all three starts within the tolerances with either (seed
47; seed 31 with 1.5 s), 15 % less time. A shorter plateau (3 s instead of
:data:`PLATEAU_S`'s 4.5) moved A's dampings 1-2 points further off."""


def _simulated_run(
    params: ModelParams,
    t_on: float,
    t_off: float,
    t_end: float,
    positions,
    t_from: float = 0.0,
    start: RunState | None = None,
):
    """Replay a run with the model through the measurement's conditioning.

    Returns the simulation, (times [s], exciter speed [Hz], its mask) as
    :func:`exciter_speed` estimates it (from half a second before switch-off when
    ``t_from`` > 0), the times [s] from ``t_from`` on and, for each (l, h) in
    ``positions``, the x and z displacements [m] there by Eq. (8) with a 4 Hz
    high-pass (conditioned from ``t_from``: the fit needs only the run-down), as
    the rows of one array, as analytic signals (complex: the real part is the
    displacement, the modulus its envelope), to ``t_end``. ``start``: resume the
    replay from this state (at or before ``t_from``) instead of simulating from
    rest.
    """
    rest = static_equilibrium(params)
    if start is not None and start.rest is not None:
        # the state carried over about this model's static equilibrium, not the
        # reference's: a stiffness 1 % off moves it by 1 % of the sag (0.1 mm),
        # an offset the suspension would otherwise ring out
        X0 = start.X.copy()
        X0[:3] += rest[:3] - start.rest[:3]
        start = dc.replace(start, X=X0)
    res = simulate(params, Scenario.switched(t_on, t_off, t_end), start)
    # the speed from half a second before switch-off: the fit compares the run-down
    j = int(np.searchsorted(res.t, t_off - 0.5)) if t_from > 0 else 0
    q = (res.qdd[j:, 0], res.qdd[j:, 1], res.X[j:, 2], res.X[j:, 6], res.qdd[j:, 2])
    speed = (res.t[j:], *exciter_speed(*point_acceleration(params.l_a, params.h_a, *q), params.fs))
    fset = FilterSettings(highpass_hz=4.0)
    i0 = int(np.searchsorted(res.t, t_from))
    # the rest level ingest removes (the static equilibrium's), then t_from on
    X = np.vstack([rest, res.X[i0:]])
    qdd = np.vstack([np.zeros(4), res.qdd[i0:]])
    phi = X[:, 2]
    q = (qdd[:, 0], qdd[:, 1], phi, X[:, 6], qdd[:, 2])
    c, s = np.cos(phi), np.sin(phi)
    g = params.screen.g
    # a fixed length to t_end, whenever the replay stops (the screen at rest
    # after): its transform, and so the envelopes, then move smoothly with the
    # parameters
    n_out = max(int(round((t_end - res.t[i0]) * params.fs)) + 1, res.t.size - i0)
    tw = res.t[i0] + np.arange(n_out) / params.fs
    taper = 1.0
    if t_from > 0:
        ramp = np.clip((res.t[i0:] - tw[0]) / (2.0 / 3.0 * CONDITION_MARGIN_S), 0.0, 1.0)
        taper = 0.5 - 0.5 * np.cos(np.pi * ramp)
    acc = np.array(
        [
            a
            for l_j, h_j in positions
            for a in sensor_frame(*point_acceleration(l_j, h_j, *q), c, s, g)
        ]
    )
    disp = double_integrate_fft(
        (acc[:, 1:] - acc[:, :1]) * taper, params.fs, fset, analytic=True, n_out=n_out
    )
    return res, speed, tw, disp


def sensor_frame(ax, az, c, s, g: float):
    """What ingest makes of a riddle point's acceleration (a_x, a_z) [m/s^2].

    The accelerometers are bolted to the riddle: they measure the specific
    force a - g along the riddle's axes, which turn with phi_s, e_l = (cos, -sin)
    and e_h = (sin, cos) (Eq. 9's convention); ingest turns them by the fixed
    mount angle only and removes the rest-window level. So gravity leaks
    -g sin(phi_s) into x (0.16 m/s^2 per degree of pitch, in the resonance
    passages) and the replay carries the same leak. ``c, s``: cos, sin of phi_s.
    """
    return ax * c - (az + g) * s, ax * s + (az + g) * c - g


RUNDOWN_S = 7.0
"""Shortest window after switch-off that the fit matches [s]: Table 1's run-down
(about 5 s, Sec. 3.4) and :data:`FREE_DECAY_S` of free decay."""
FREE_DECAY_S = 2.0
"""Free decay after the exciter stops that the window keeps [s]: a suspension mode
of 3 Hz damped at 4 % decays by e in 1.3 s."""


def rundown_span(motor: MotorFit) -> float:
    """Length of the window after switch-off [s] that the fit matches: the run-down
    of the motor-only fit's model and :data:`FREE_DECAY_S`, at least
    :data:`RUNDOWN_S`; unbounded (to the log's end) where the model still turns
    there.

    A heavier exciter, or less friction, runs down for longer than Table 1's 5 s
    and passes the suspension's modes later: 11 s after switch-off on a 29 Hz
    exciter of 0.3 kg m^2 (a window of 7 s left them out, and the stiffnesses came
    out 16-23 % high).
    """
    if motor.run_down_s is None:
        return math.inf
    return max(RUNDOWN_S, motor.run_down_s + FREE_DECAY_S)


def passage_times(disp, t_disp, t_off: float, fs: float, span: float = RUNDOWN_S) -> dict:
    """Times [s after switch-off] of the x and z resonance passages of the run-down.

    ``disp``: each sensor's x and z displacements, alternating, at the times
    ``t_disp`` [s]. The passage is the largest normalised envelope of the sensors'
    mean x (z) in the ``span`` [s] after switch-off; a signal without a clear passage
    (peak under 1.5 times its nominal plateau) is left out.
    """
    out = {}
    sel = (t_disp > t_off) & (t_disp < t_off + span)
    for k, dof in enumerate(("x", "z")):
        mean = np.mean(disp[k::2], axis=0)
        env = _normalised_envelope(t_disp, mean, fs, t_off)
        i = np.flatnonzero(sel)[int(np.argmax(env[sel]))]
        if env[i] > 1.5:
            out[dof] = float(t_disp[i] - t_off)
    return out


PASSAGE_REPLAYS = 3
"""Most replays :func:`passage_start` makes: one, unless a mode shows no clear
passage in the model's run-down and is first placed by the linear modes."""


def passage_start(
    params: ModelParams, t, sensors, t_on, t_off, span: float = RUNDOWN_S
) -> ModelParams:
    """``params`` with k_sx, k_sz scaled so that the model's x and z envelope peaks in
    the run-down come at the measured exciter speeds: a start for a machine
    unlike the parameter file's.

    A passage's speed is the model's exciter speed at the passage's time after
    switch-off, for the measured passage as for the model's: ``params`` carries the
    friction the run-down's speed was fitted with, and at a passage the speed
    estimate is the riddle's ringing, not the exciter's
    (:func:`vscreen.identification.motor_fit.reliable_floor`:
    on a 40 kg screen 0.27 Hz at its z passage, 9.3 Hz at its x passage). Both
    peaks are the same estimator's (:func:`passage_times`), so its lag in a
    sweeping run-down cancels to first order; a mode's frequency goes with
    sqrt(k), hence the square of the speed ratio (clipped to a factor 2.5 either
    way). Where the pitch passage dominates a mean (a pitch mode above the x
    mode), the scale is the pitch's; the joint fit then starts from there. Where
    the replay shows no clear passage of a mode the measurement has (Table 1's
    stiffness on a riddle of 240 kg: its modes at 2.6-3.7 Hz, under the 4 Hz
    high-pass), that mode's linear natural frequency stands in for it and the
    replay is repeated from the stiffness so scaled (the estimator's peak lies
    above the natural frequency: 6.2 Hz for a 4.2 Hz mode there, so this first
    scale overshoots and the next replay takes it back).
    """
    fs = params.fs
    disp = [d for s in sensors for d in s[2:4]]
    measured = passage_times(np.asarray(disp), t, t_off, fs, span)
    for _ in range(PASSAGE_REPLAYS):
        res, _, tw, dm = _simulated_run(params, t_on, t_off, float(t[-1]), [s[:2] for s in sensors])
        model = passage_times(dm, tw, res.t_off, fs, span)
        speed = np.abs(res.X[:, 7]) / (2 * math.pi)
        after = {dof: np.interp(res.t_off + v, res.t, speed) for dof, v in measured.items()}
        missing = [dof for dof in measured if dof not in model]
        passed = {dof: np.interp(res.t_off + v, res.t, speed) for dof, v in model.items()}
        if missing:
            modes = linear_modes(params)
            passed |= {dof: modes[dof].natural_frequency_hz for dof in missing}
        scale = {dof: float(np.clip((after[dof] / passed[dof]) ** 2, 0.4, 2.5)) for dof in measured}
        params = with_fitted(
            params,
            {
                "k_sx": fitted_value(params, "k_sx") * scale.get("x", 1.0),
                "k_sz": fitted_value(params, "k_sz") * scale.get("z", 1.0),
            },
        )
        if not missing:
            break
    return params


PLATEAU_S = (5.0, 0.5)
"""The nominal plateau that normalises each envelope: from 5 s to 0.5 s before
switch-off."""


def _normalised_envelope(t: np.ndarray, x: np.ndarray, fs: float, t_off: float) -> np.ndarray:
    """Envelope relative to the nominal plateau (the 4.5 s before switch-off), along
    the last axis of ``x`` (a signal, or its analytic signal: complex).

    A sensor's gain error (+-3 % with nominal sensitivities) would otherwise bias
    the damping that shapes the resonance peaks.
    """
    env = envelope(x, fs)
    plateau = (t > t_off - PLATEAU_S[0]) & (t < t_off - PLATEAU_S[1])
    return env / np.median(env[..., plateau], axis=-1, keepdims=True)


IMPACT_WINDOW_S = (0.25, 0.5)
"""Envelope samples left out before and after an impulsive event [s]: the 4 Hz
high-pass, run forwards and backwards on the double integral, spreads a 10-ms
impact over about this."""


def _clear_of(t: np.ndarray, events) -> np.ndarray:
    """Mask of the times ``t`` [s] outside :data:`IMPACT_WINDOW_S` of every event."""
    ok = np.ones(t.size, bool)
    for e in events:
        ok &= (t < e - IMPACT_WINDOW_S[0]) | (t > e + IMPACT_WINDOW_S[1])
    return ok


FTOL = 1e-5
"""Relative objective change that ends a pass. The objective is soft-L1 over
correlated samples: one standard error of the best-determined combination is
worth about cost / n_eff (n_eff ~ 500), and the trust region's last steps shrink
geometrically (ratio ~0.8); stopping at 1e-5 leaves under 0.2 standard errors
(on the twin the values agree with 1e-8's to 0.01 standard errors)."""
COARSE_SUBSTEPS = 1.0
"""RK4 steps per sample in a coarse fit's replays (1 kHz)."""
COARSE_FTOL = 1e-2
"""Relative objective change that ends a coarse fit's pass."""


def _soft_l1_cost(f: np.ndarray) -> float:
    """The objective ``least_squares`` minimises with ``loss="soft_l1"`` and
    ``f_scale=ROBUST_SCALE``, for residuals ``f``."""
    z = (f / ROBUST_SCALE) ** 2
    return float(ROBUST_SCALE**2 * np.sum(np.sqrt(1.0 + z) - 1.0))


DIFF_STEP = 1e-3
"""Relative step of the central differences: h = DIFF_STEP * max(1, |u|) in the log
parameters u (scipy's ``diff_step`` convention)."""


def _jacobian(fun, u, f0, lower, upper, pool, central: bool = True) -> np.ndarray:
    """Finite-difference Jacobian of ``fun`` at ``u`` (f0 = fun(u)); the evaluations
    run concurrently on ``pool`` (a thread pool: the simulator and the filters
    release the GIL) or one after another (None).

    ``central``: second order, 2n evaluations. The damping parameters trade along
    a curved, narrow valley where forward differences stall the trust region
    10-30 % short of the minimum (screen A, benchmarks/screens); where a central
    step would leave the bounds, the one-sided second-order formula inward.
    Otherwise forward differences (n evaluations, backward at the upper bound).
    """
    h = DIFF_STEP * np.maximum(1.0, np.abs(u))
    plan = []  # per column: offsets, their weights, the weight of f0, the divisor
    for i in range(u.size):
        if not central:
            d = h[i] if u[i] + h[i] <= upper[i] else -h[i]
            plan.append(((d,), (1.0,), -1.0, d))
        elif u[i] - h[i] < lower[i] or u[i] + h[i] > upper[i]:
            d = h[i] if u[i] - h[i] < lower[i] else -h[i]  # inward
            plan.append(((d, 2 * d), (4.0, -1.0), -3.0, 2 * d))
        else:
            plan.append(((-h[i], h[i]), (-1.0, 1.0), 0.0, 2 * h[i]))
    points = []
    for i, (offsets, *_) in enumerate(plan):
        for d in offsets:
            x = u.copy()
            x[i] += d
            points.append(x)
    values = iter(list(pool.map(fun, points)) if pool is not None else [fun(x) for x in points])
    J = np.empty((f0.size, u.size))
    for i, (_, weights, w0, divisor) in enumerate(plan):
        J[:, i] = (w0 * f0 + sum(w * next(values) for w in weights)) / divisor
    return J


CRAWL_STEPS = 3
"""Consecutive step-length ratios that, alike, make a pass's steps a crawl
(:class:`_CrawlWatch`)."""
CRAWL_RATIO = (0.6, 0.92)
"""Step-length ratio [-] of a crawl: below, the pass converges on its own within a
few steps; above, the limit the geometric series extrapolates to is too uncertain."""
CRAWL_LEFT = 6
"""Steps a crawl must have left before its pass's ``ftol`` ends it (its objective's
drops shrinking by their own ratio) to be left for its limit: the passes after the
limit of the twin's run-3 refit took three Jacobians."""


class _Crawl(Exception):
    """Raised from the Jacobian's call to leave a pass that crawls: ``x`` is where
    the pass has got to, ``cost`` its objective there, ``limit`` where its steps
    lead."""

    def __init__(self, x: np.ndarray, cost: float, limit: np.ndarray):
        super().__init__()
        self.x, self.cost, self.limit = x, cost, limit


class _CrawlWatch:
    """Watches the points a pass asks the Jacobian at (its accepted iterates).

    Where the objective's valley is much flatter along one direction than the
    Gauss-Newton model has it (the pitch's dry friction, f_phi, against the
    dampings: on the twin's run 3 the steps kept one direction to a cosine of
    0.99 and each was 0.83-0.87 of the one before), each step covers a small share
    of the way, and the pass crawls to ``FTOL`` (43 Jacobians, 10 s, on that
    run). Steps in one direction with lengths in a constant ratio ``r`` form a
    geometric series whose limit is the last point plus ``r / (1 - r)`` times the
    last step: after :data:`CRAWL_STEPS` such ratios, with :data:`CRAWL_LEFT`
    steps or more still to go before ``ftol`` ends the pass, :class:`_Crawl` is
    raised with it, once per pass.
    """

    def __init__(self, bounds: tuple[np.ndarray, np.ndarray], ftol: float, active: bool):
        self.points: list[np.ndarray] = []
        self.costs: list[float] = []
        self.bounds, self.ftol, self.active = bounds, ftol, active

    def __call__(self, x: np.ndarray, cost: float) -> None:
        """``x``: a point the pass asks the Jacobian at; ``cost``: its objective."""
        if not self.active:
            return
        if not self.points or np.any(x != self.points[-1]):
            self.points.append(x.copy())
            self.costs.append(cost)
        steps = np.diff(self.points[-(CRAWL_STEPS + 2) :], axis=0)
        if len(steps) < CRAWL_STEPS + 1:
            return
        norms = np.linalg.norm(steps, axis=1)
        ratios = norms[1:] / norms[:-1]
        cosines = np.sum(steps[1:] * steps[:-1], axis=1) / (norms[1:] * norms[:-1])
        r = float(np.median(ratios))
        drops = -np.diff(self.costs[-(CRAWL_STEPS + 2) :])
        if np.any(drops <= 0.0):  # accepted steps lower it; not a pass's points
            return
        q, end = float(np.median(drops[1:] / drops[:-1])), self.ftol * cost
        left = math.inf if q >= 1.0 else math.log(end / drops[-1]) / math.log(q)
        if (
            CRAWL_RATIO[0] <= r <= CRAWL_RATIO[1]
            and np.ptp(ratios) < 0.1
            and np.all(cosines > 0.98)
            and left >= CRAWL_LEFT
        ):
            self.active = False
            limit = np.clip(x + steps[-1] * r / (1.0 - r), *self.bounds)
            raise _Crawl(x.copy(), cost, limit)


@dataclass(frozen=True, kw_only=True)
class ScreenFit(FitResult):
    """Motor friction, switch times and suspension parameters of one run.

    The residuals are the normalised envelopes [-] and the exciter speed in
    half-Hz, so ``rms`` and ``chi2`` are in those units.
    """

    t_on: float
    """Motor switch-on time the model replays [s]: before the log's first sample
    for a log begun after the start-up (placed by the exciter phase alone, and a
    warning says so)."""
    t_off: float
    """Motor switch-off time [s]."""
    t_off_stderr: float | None = None
    """Standard error [s] of a switch-off estimated from the speed (None: declared) as
    the envelopes determine it; held fixed in the fit, and taken into the parameters'
    standard errors."""
    params: ModelParams
    """The model with the identified values."""
    cost: float
    """The minimised soft-L1 objective (:data:`ROBUST_SCALE`) [-]: what tells two
    fits of one run apart."""
    motor: MotorFit | None = field(default=None, metadata={"json": False})
    """The motor-only fit the joint fit started from (not stored)."""


def _recentred(u: np.ndarray, bounds: tuple[np.ndarray, np.ndarray]):
    """The search box (log values), each parameter at a bound re-centred on it,
    :data:`BOUND_FACTOR` either way."""
    lower, upper = (b.copy() for b in bounds)
    edge = np.isclose(u, lower, rtol=0.0, atol=1e-6) | np.isclose(u, upper, rtol=0.0, atol=1e-6)
    lower[edge] = u[edge] - math.log(BOUND_FACTOR)
    upper[edge] = u[edge] + math.log(BOUND_FACTOR)
    return lower, upper


def _minimise(residuals, jacobian, u, bounds, ftol: float, lock, passes: int = MAX_PASSES):
    """Least-squares passes of the soft-L1 objective from ``u``, each from the last
    one's end, while the last lowered the objective by 1e-3 of it.

    From 30 % off, a first pass can stall in the damping valley (c_zs -26 %, f_phi
    -25 % on screen A) and a fresh trust region (and a fresh phase lock) leaves
    it. A pass that crawls (:class:`_CrawlWatch`) is left for the next from its
    steps' limit, where that is lower; the last pass always ends on its own, so
    the result's Jacobian and residuals are a pass's.

    Parameters
    ----------
    residuals
        ``residuals(u, state)``: the residual vector at ``u`` with the pass's state.
    jacobian
        ``jacobian(u, state, bounds)``: its Jacobian, within the box ``bounds``.
    u, bounds
        Start and box (lower, upper arrays).
    ftol
        Relative objective change that ends a pass.
    lock
        ``lock(u)``: the state a pass started at ``u`` evaluates with (the replays'
        phase-locked start).
    passes
        Passes at most.

    Returns
    -------
    the last pass's ``OptimizeResult``, the best objective, the state it was
    reached with, the residual evaluations in all, and the box.
    """
    calls = [0]

    def counted(x, state):
        calls[0] += 1
        return residuals(x, state)

    ls, ls_state, cost, resumed = None, None, math.inf, False
    for k in range(passes):
        state = lock(u)
        watch = _CrawlWatch(bounds, ftol, active=k < passes - 1)

        def jac(x, state, box=bounds, watch=watch):
            watch(x, _soft_l1_cost(residuals(x, state)))
            return jacobian(x, state, box)

        try:
            trial = least_squares(
                counted,
                u,
                jac=jac,
                bounds=bounds,
                args=(state,),
                loss="soft_l1",
                f_scale=ROBUST_SCALE,
                xtol=1e-8,
                ftol=ftol,
                max_nfev=100,
            )
        except _Crawl as crawl:
            at_limit = _soft_l1_cost(counted(crawl.limit, state))
            u = crawl.limit if at_limit < crawl.cost else crawl.x
            cost, resumed = min(crawl.cost, at_limit, cost), True
            continue
        improved = trial.cost < cost * (1 - 1e-3)
        # a pass resumed from a crawl's end is the fit from there on, whatever its
        # own phase lock makes of the objective
        if ls is None or resumed or trial.cost < cost:
            ls, u, cost, ls_state = trial, trial.x, trial.cost, state
        resumed = False
        if k >= 1 and not improved:
            break
        # a start unlike the screen can put its truth outside the box about it
        # (Table 1's c_phi 31 on a screen of 8 N m s/rad: the box ends at 10.3): a
        # parameter the pass left at a bound has the box moved to it for the next
        bounds = _recentred(u, bounds)
    return ls, cost, ls_state, calls[0], bounds


def fit_screen(
    params: ModelParams,
    t: np.ndarray,
    ax: np.ndarray,
    az: np.ndarray,
    sensors,
    nominal: tuple[float, float],
    switch: tuple[float | None, float | None] = (None, None),
    restart: bool = False,
    threads: int | None = None,
    coarse: bool = False,
    motor: MotorFit | None = None,
    rebias: bool = True,
) -> ScreenFit:
    """Joint fit of f_alpha_m and the suspension to speed and envelopes.

    The parts are coupled: the run-down speed depends a little on the riddle's
    losses, the times of the resonance passages on the speed. Fitted one after
    the other from a structure 30 % off, f_alpha_m is biased by a few per cent
    and the stiffness absorbs the timing error; so all residuals — the
    run-down speed where it is reliable, and the normalised envelopes — go
    into one least-squares problem, started from the motor-only fit.

    Parameters
    ----------
    params
        Fixed parameters and the starting values of the fitted ones.
    t, ax, az
        Sample times [s] and averaged accelerations [m/s^2] (exciter speed and
        phase).
    sensors
        ``[(l, h, x, z[, events]), ...]``: each sensor's position on the riddle
        [m], its displacements [m] (Eq. 8 with a 4 Hz high-pass) and, optionally,
        the times [s] of impulsive events ingest found in it, whose
        :data:`IMPACT_WINDOW_S` the envelope match leaves out.
    nominal
        Start and end [s] of the nominal phase.
    switch
        Motor switch-on and switch-off times [s] the campaign declares (None:
        estimated from the speed). A declared switch-on time is replayed as it
        is; an estimated one is matched to the measured exciter phase and its
        turn resolved (one turn is ~50 ms, which the speed alone cannot tell).
    restart
        Start from ``params``'s values of :data:`FITTED` as they are (no
        stiffness start from the passages, f_alpha_m not from the motor-only
        fit): a refit from the other runs' result
        (:func:`vscreen.pipeline.identify.identify_screen` does that).
    threads
        Threads for the Jacobian's replays (default: the CPUs this process may use).
    coarse
        Only find the basin: replays at :data:`COARSE_SUBSTEPS`, forward
        differences, passes ended at :data:`COARSE_FTOL`, for a start that a full
        fit then finishes. Its ``cost`` is still measured with fine replays (and a
        fresh phase lock), so it compares with a full fit's; its standard errors
        are rough.
    motor
        The run's motor-only fit (switch times, the start of f_alpha_m) from an
        earlier fit of it (``ScreenFit.motor``), instead of fitting it again.
    rebias
        Finish with :func:`rebias_switch_off` (not for a coarse fit).
    """
    params = at_sensors(params, sensors)
    fs = params.fs
    f, ok = exciter_speed(ax, az, fs)
    fine = min(params.numerics.substeps, REPLAY_SUBSTEPS)
    if motor is None:
        replay = dc.replace(params, numerics=dc.replace(params.numerics, substeps=fine))
        motor = fit_motor_friction(replay, t, f, ok, nominal, acc=(ax, az))
    mf = motor
    t_off = mf.t_off if switch[1] is None else switch[1]
    span = rundown_span(mf)
    sel = (t > t_off) & (t < t_off + span)
    spd = (t > t_off) & ok & (f > mf.window_hz[0]) & (f < mf.window_hz[1])
    positions = [(s[0], s[1]) for s in sensors]
    # a material impact, double-integrated, lifts its sensor's envelopes for a few
    # tenths of a second (the high-pass runs both ways): those samples are left out
    channels = [(d, s[4] if len(s) > 4 else ()) for s in sensors for d in s[2:4]]
    keep = [_clear_of(t[sel], events) for _, events in channels]
    t_kept = [t[sel][k] for k in keep]
    measured = [
        _normalised_envelope(t, d, fs, t_off)[sel][k]
        for (d, _), k in zip(channels, keep, strict=True)
    ]
    t_on = mf.t_on if switch[0] is None else switch[0]
    if not restart:
        # the run-down the passages are timed on is the fitted friction's
        params = with_fitted(params, {"f_alpha_m": mf.f_alpha_m})
        params = passage_start(params, t, sensors, t_on, t_off, span)

    def with_u(u):
        return with_fitted(params, dict(zip(FITTED, np.exp(u), strict=True)))

    search = min(fine, COARSE_SUBSTEPS) if coarse else fine
    t_from = t_off - PLATEAU_S[0] - CONDITION_MARGIN_S
    if t_from < t[0]:
        raise ValueError(
            f"the log begins {t_off - t[0]:.1f} s before the switch-off; the fit normalises "
            f"by the {PLATEAU_S[0]:g} s before it and needs {PLATEAU_S[0] + CONDITION_MARGIN_S:g} s"
        )
    t_end = float(t[-1])

    def at(u, substeps):
        return dc.replace(with_u(u), numerics=dc.replace(params.numerics, substeps=substeps))

    def replay_start(u, substeps):
        # every replay of a pass resumes from its start's state at t_from, in
        # phase with the measurement
        return locked_state(at(u, substeps), t, ax, az, t_on, t_off, t_from)

    last: list = [None, None, None]

    def residuals(u, start):
        # least_squares asks for the Jacobian where it has just evaluated, so the
        # Jacobian's f0 comes from here; copies, since least_squares scales what
        # it gets in place for the robust loss
        if last[0] != u.tobytes() or last[1] is not start:
            last[:] = u.tobytes(), start, _residuals(u, start)
        return last[2].copy()

    def _residuals(u, start, substeps=search, off=None):
        # off: the model's switch-off moved from t_off, for its column in the
        # covariance; the replay switches off at a sample, up to half a sample from
        # `off`, and its envelopes' times are moved by that so they move smoothly
        p = at(u, substeps)
        res, (ts, f_sim, _), tw, disp = _simulated_run(
            p, t_on, t_off if off is None else off, t_end, positions, t_from, start
        )
        q = 0.0 if off is None else res.t_off - off
        envs = _normalised_envelope(tw, disp, fs, t_off)
        parts = [
            np.interp(tk + q, tw, e) - m for e, m, tk in zip(envs, measured, t_kept, strict=True)
        ]
        f_sim = np.interp(t[spd] - t_off + res.t_off, ts, f_sim)
        return np.concatenate([*parts, (f_sim - f[spd]) / 2.0])

    start = {k: fitted_value(params, k) for k in FITTED}
    u0 = np.log([start[k] for k in FITTED])
    bounds = (u0 - math.log(BOUND_FACTOR), u0 + math.log(BOUND_FACTOR))
    n_threads = threads or usable_cpus()
    pool_cm = cf.ThreadPoolExecutor(n_threads) if n_threads > 1 else contextlib.nullcontext()
    with pool_cm as pool:
        ls, cost, ls_start, nfev, bounds = _minimise(
            residuals,
            lambda x, state, box: _jacobian(
                lambda v: _residuals(v, state), x, residuals(x, state), *box, pool, not coarse
            ),
            u0,
            bounds,
            COARSE_FTOL if coarse else FTOL,
            # each pass resumes its replays from the state at t_from of its starting
            # point, locked to the measured exciter phase
            lambda x: replay_start(x, search),
        )
    if coarse:  # its objective as a fine one measures it: comparable with a refit's
        cost = _soft_l1_cost(_residuals(ls.x, replay_start(ls.x, fine), fine))
    if switch[0] is None:
        # the replays are phase-locked before switch-off and do not depend on
        # t_on; the identified model's replay from rest (the report's) does
        if mf.partial_ramp:
            # placed through the model's ramp below the log's first speed: again
            # with the identified suspension, which the ramp passes the resonances of
            t_on = ramp_switch_on(with_u(ls.x), t, f, ok, nominal)
        t_on = match_exciter_phase(with_u(ls.x), t, ax, az, t_on, t_off, nominal)
        if mf.startup_in_log:
            t_on = resolve_turn(with_u(ls.x), t, f, ok, t_on, t_off, nominal)
    vals = np.exp(ls.x)
    # envelopes smoothed over 50 ms and speed estimates are correlated over
    # about that: count 20 independent samples per second, and the 2 x n
    # sensor channels as three (the riddle's rigid-body degrees of freedom)
    k = len(FITTED)
    n_eff = max((np.count_nonzero(sel) * 3 + np.count_nonzero(spd)) / fs * 20.0, k + 1)
    # weights of the soft-L1 loss (those of ls.jac): a spike's residuals count less
    w = (1.0 + (ls.fun / ROBUST_SCALE) ** 2) ** -0.5
    s2 = float(np.sum(w * ls.fun**2)) / (n_eff - k)
    jac = ls.jac / vals
    if switch[1] is None:
        # an estimated switch-off is held where the speed's kink put it, which can
        # be biased (screen G's run 3: 16 ms early, f_alpha_m -1.2 % at 3.3 of its
        # standard errors without this): its column (the model's switch-off moved
        # by SWITCH_STEP_S either way, the measured windows kept; robust weights as
        # in ls.jac) takes into the standard errors what the envelopes leave free
        r = [_residuals(ls.x, ls_start, search, t_off + d) for d in (SWITCH_STEP_S, -SWITCH_STEP_S)]
        jac = np.column_stack([jac, (r[0] - r[1]) / (2 * SWITCH_STEP_S) * w**1.5])
    _, se, corr = covariance(jac, s2, ls.fun.size, n_eff)
    t_off_se = float(se[k]) if switch[1] is None else None
    lower, upper = np.exp(bounds[0]), np.exp(bounds[1])
    fitted, warnings = fit_parameters(
        FITTED,
        vals,
        se,
        units=[fitted_unit(n) for n in FITTED],
        lower=lower,
        upper=upper,
        initial=np.exp(u0),
    )
    if not ls.success:
        warnings.append(f"least squares did not converge ({ls.message})")
    if not mf.startup_in_log and switch[0] is None:
        warnings.append(
            "its log begins after the start-up: the model is switched on "
            f"{t[0] - t_on:.2f} s before the log's first sample (placed by the exciter "
            "phase, not measured); the fit uses the run-down and free decay as for any run"
        )
    if mf.partial_ramp and switch[0] is None:
        warnings.append(
            "its log begins partway up the start-up: the switch-on is placed "
            f"{t[0] - t_on:.2f} s before the log's first sample by the identified model's "
            "start-up speed through the ramp's end (as good as the model's ramp below it)"
        )
    target = np.concatenate([*measured, f[spd] / 2.0])
    fit = ScreenFit(
        parameters=fitted,
        correlation=corr,
        **residual_statistics(ls.fun, ls.fun, target, n_eff, k),
        success=bool(ls.success),
        message=str(ls.message),
        nfev=int(nfev),
        warnings=tuple(warnings),
        t_on=t_on,
        t_off=t_off,
        t_off_stderr=t_off_se,
        params=with_u(ls.x),
        cost=cost,
        motor=mf,
    )
    if rebias and not coarse:
        return rebias_switch_off(fit, t, ax, az, sensors, nominal, switch, threads)
    return fit


def rebias_switch_off(
    fit: ScreenFit,
    t,
    ax,
    az,
    sensors,
    nominal,
    switch,
    threads: int | None = None,
    refit: Callable[..., ScreenFit] | None = None,
) -> ScreenFit:
    """``fit`` with its estimated switch-off's bias measured again on its own replay.

    The speed kink's bias is measured on the replay of the start's suspension
    (:func:`fit_motor_friction`), and a start unlike the screen biases it: screen G's
    run 3 alone (seed 9) came back 16.4 ms early, 2.1 ms when measured on the
    identified suspension's replay (the twin's run 3 moves 0.5 ms). Where that
    moves the switch-off by more than :data:`REBIAS_S`, the fit is finished from its
    end at the moved one. Arguments as :func:`fit_screen`'s; a declared switch-off
    is returned as it is. ``refit(start, **options)`` finishes the fit where given
    (a caller that counts its fits); :func:`fit_screen` on these data otherwise.
    """
    if fit.motor is None or switch[1] is not None:
        return fit
    p = fit.params
    replay = dc.replace(
        p, numerics=dc.replace(p.numerics, substeps=min(p.numerics.substeps, REPLAY_SUBSTEPS))
    )
    moved = debiased_switch_off(replay, fit.motor, fit.t_on, float(t[-1]), nominal)
    if abs(moved - fit.t_off) <= REBIAS_S:
        return fit
    options = dict(restart=True, motor=dc.replace(fit.motor, t_off=moved), rebias=False)
    if refit is None:
        out = fit_screen(p, t, ax, az, sensors, nominal, switch, threads=threads, **options)
    else:
        out = refit(p, **options)
    note = (
        "its switch-off (estimated from the speed) moved "
        f"{1000 * (moved - fit.t_off):+.1f} ms when its bias was measured on the identified "
        "suspension's replay instead of the start's; the fit was finished there"
    )
    return dc.replace(out, warnings=out.warnings + (note,))


def combine_runs(fits: dict[str, ScreenFit]) -> tuple[dict[str, FitParameter], list[str]]:
    """Inverse-variance combination of the runs' parameters.

    The standard error is the larger of the combined one and the runs' scatter
    (standard error of their mean), since runs share the sensors' systematic
    errors. Bounds: the widest of the runs'; at a bound when any run is.
    """
    values, errors, lower, upper, initial, stuck = [], [], [], [], [], {}
    for key in FITTED:
        ps = [f.parameters[key] for f in fits.values()]
        v = np.array([p.value for p in ps])
        se = np.array([p.stderr for p in ps])
        w = 1.0 / np.maximum(se, 1e-12 * np.abs(v)) ** 2
        err = float(1.0 / np.sqrt(np.sum(w)))
        if v.size > 1:
            err = max(err, float(np.std(v, ddof=1) / np.sqrt(v.size)))
        values.append(float(np.sum(w * v) / np.sum(w)))
        errors.append(err)
        lower.append(min(p.lower for p in ps))
        upper.append(max(p.upper for p in ps))
        initial.append(float(np.mean([p.initial for p in ps])))
        stuck[key] = any(p.at_bound for p in ps)
    combined, warnings = fit_parameters(
        FITTED,
        values,
        errors,
        units=[fitted_unit(n) for n in FITTED],
        lower=lower,
        upper=upper,
        initial=initial,
        label="combined runs: ",
    )
    for key, at in stuck.items():
        if at and not combined[key].at_bound:
            combined[key] = dc.replace(combined[key], at_bound=True, determined=False)
            warnings.append(f"combined runs: {key} is at its bound in at least one run")
    return combined, warnings
