"""Exciter speed from measured accelerations, motor switch times and motor friction.

The first part of the screen estimator (Sec. 2.4, 3.3): a 25-s time-domain fit
of a 19 Hz oscillation fails on phase drift, so the motor is identified from
the exciter *speed profile* instead, which carries no phase:

1. speed: the averaged acceleration of a single-exciter screen rotates with
   the exciter (circular trajectory), so the unwrapped angle of (a_x, a_z)
   differentiated (Savitzky-Golay) is the exciter speed, wherever the
   vibration is well above noise and away from the resonance passages (where
   the riddle rings at its own frequencies);
2. switch times: the speed profile is flat in the nominal phase and falls
   linearly after switch-off (only friction acts): the kink of a hinge fit is
   t_off; t_on is the start-up ramp extrapolated back to zero speed. Both
   estimators are biased (the ramp is not linear, the run-down bends): the
   bias is measured on the model's replay of the run and removed. A log
   begun after the start-up has no t_on to measure: the model is switched on
   :data:`LATE_START_S` before the log's first sample, which only the exciter
   phase (4.) then places;
3. motor friction f_alpha_m: the simulated run-down (the model with this
   f_alpha_m, switched off at t_off) is matched to the measured speed where it
   is reliable (from 7 Hz, or above the speed where the riddle's ringing after a
   mode's passage takes over the estimate: :func:`reliable_floor`, to 1 Hz below
   nominal), by a bounded scalar search. The
   model's speed goes through the same estimator (1.) as the measurement's,
   so that the estimator's errors near the resonances cancel;
4. exciter phase: the run-down through the resonances depends on the
   exciter's angle at switch-off (the unbalanced mass's weight brakes and
   drives it within each turn at low speed), so the model's switch-on time is
   shifted, by less than half a turn, until its acceleration vector turns in
   phase with the measured one early in the nominal phase
   (:func:`match_exciter_phase`); a switch-on time the manifest declares is
   used as it is (:func:`vscreen.identification.screen_fit.fit_screen`).
"""

from __future__ import annotations

import dataclasses as dc
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.signal import savgol_filter

from vscreen.model.params import ModelParams
from vscreen.model.screen import static_equilibrium
from vscreen.model.simulator import RunState, Scenario, SimulationResult, simulate

__all__ = [
    "MotorFit",
    "exciter_speed",
    "debiased_switch_off",
    "fit_motor_friction",
    "locked_state",
    "match_exciter_phase",
    "model_speed",
    "reliable_floor",
    "resolve_turn",
    "switch_times",
]


def exciter_speed(
    ax: np.ndarray, az: np.ndarray, fs: float, min_acc: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Exciter frequency [Hz] from the rotation of the acceleration vector.

    Returns
    -------
    frequency [Hz] (absolute value), and a mask where the acceleration exceeds
    ``min_acc`` [m/s^2] (elsewhere the estimate is noise).
    """
    ang = np.unwrap(np.arctan2(az, ax))
    w = savgol_filter(ang, max(int(0.1 * fs) | 1, 5), 2, deriv=1, delta=1.0 / fs)
    return np.abs(w) / (2 * math.pi), np.hypot(ax, az) > min_acc


def model_speed(
    params: ModelParams, res: SimulationResult
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the measurement chain reports for a simulated run.

    Returns
    -------
    a_x, a_z at the averaged location (l_a, h_a) [m/s^2], and the exciter
    frequency [Hz] with its mask, estimated from them by :func:`exciter_speed`.
    """
    ax, az = res.point_acceleration(params.l_a, params.h_a)
    return ax, az, *exciter_speed(ax, az, params.fs)


LATE_SHARE = 0.9
"""A log whose first speed estimate is above this share of nominal begins after the
start-up (its switch-on placed, not measured); between 40 % and this, partway up the
ramp (its switch-on fitted to the ramp's end: :func:`ramp_switch_on`) [-]."""

LATE_START_S = 8.0
"""A log begun after the start-up: its model is switched on this long before the
log's first sample [s]. Table 1's exciter speed settles within 0.03 % per second
3 s after switch-on; the margin is for a heavier exciter or a weaker motor."""


RUNDOWN_LINE_HZ = 6.0
"""How far below nominal the line that times the switch-off reaches at most [Hz]."""


def switch_times(
    t: np.ndarray,
    f: np.ndarray,
    ok: np.ndarray,
    nominal: tuple[float, float],
    floor: float | None = None,
) -> tuple[float | None, float, float]:
    """Motor switch-on and switch-off times [s] and the nominal frequency [Hz].

    ``nominal``: a window [s] inside the steady nominal phase. The switch-off time
    is where a line through the early run-down, from 1 Hz below nominal down to
    :data:`RUNDOWN_LINE_HZ` below it or to ``floor`` [Hz] if that is higher (where
    the estimate stops being the exciter's: :func:`reliable_floor`), meets it. The switch-on time
    is None for a log begun after the start-up (its first speed estimate, within
    half a second of the first sample, above :data:`LATE_SHARE` of nominal), NaN for
    one begun partway up the start-up ramp (above the 40 % where the line back to
    zero speed begins: :func:`ramp_switch_on` places it).
    """
    sel = (t >= nominal[0]) & (t <= nominal[1]) & ok
    f_n = float(np.median(f[sel]))
    # switch-off: a line through the early run-down meets f_n
    lowest = f_n - RUNDOWN_LINE_HZ if floor is None else max(f_n - RUNDOWN_LINE_HZ, floor)
    after = (t > nominal[1]) & ok & (f < f_n - 1.0) & (f > lowest)
    first = np.flatnonzero(after)
    if first.size < 10:
        raise ValueError("no run-down found after the nominal window")
    run = first[first < first[0] + int(3 * (1 / np.median(np.diff(t))))]
    slope, icpt = np.polyfit(t[run], f[run], 1)
    t_off = (f_n - icpt) / slope
    valid = np.flatnonzero(ok)
    if valid.size and t[valid[0]] < t[0] + 0.5 and f[valid[0]] > 0.4 * f_n:
        return (None if f[valid[0]] > LATE_SHARE * f_n else math.nan), float(t_off), f_n
    # switch-on: the ramp between 40 % and 70 % of nominal, back to zero speed
    before = (t < nominal[0]) & ok & (f > 0.4 * f_n) & (f < 0.7 * f_n)
    if np.count_nonzero(before) < 10:
        raise ValueError("no start-up found before the nominal window")
    s_on, i_on = np.polyfit(t[before], f[before], 1)
    return float(-i_on / s_on), float(t_off), f_n


@dataclass(frozen=True)
class MotorFit:
    """Identified motor friction and switch times."""

    f_alpha_m: float
    """Rotary dry friction at the motor [N m]."""
    f_alpha_m_stderr: float
    t_on: float
    """Switch-on [s]; before the log's first sample where ``startup_in_log`` is
    False (placed, not measured)."""
    t_off: float
    nominal_frequency_hz: float
    rms_speed_error_hz: float
    window_hz: tuple[float, float]
    """The measured speeds [Hz] the run-down is matched over: from
    :func:`reliable_floor` to 1 Hz below nominal."""
    startup_in_log: bool = True
    partial_ramp: bool = False
    """The log begins partway up the start-up ramp (:func:`switch_times`)."""
    run_down_s: float | None = None
    """The model's run-down, switch-off to standstill [s], with the first search's
    friction (the replay that measures the switch times' bias, not the second
    search's); None: still turning at the log's end."""
    kink_off: float | None = None
    """The switch-off the speed's kink gives before its bias is removed [s]
    (:func:`switch_times`; None where not kept)."""
    line_floor: float | None = None
    """The speed [Hz] the switch-off line stops at (``switch_times``' ``floor``)."""


RAMP_SPAN_S = 3.0
"""Longest time from switch-on to a log's first sample partway up the ramp [s] (the
start-up reaches 70 % of nominal in about a second)."""

FLOOR_HZ = 7.0
"""Lowest exciter speed [Hz] the run-down's speed is matched at (Table 1's modes
lie at 4.2-5 Hz, under it)."""
RING_BACKOFF_S = 0.2
"""The run-down's speed is trusted to this long [s] before the estimate first breaks
from a steady fall (:func:`reliable_floor`) ..."""
RING_TRANSIENT_S = 0.15
"""A break in the run-down's estimate that is back on its line this long after [s]
is a transient (a material impact), not the ringing (:func:`reliable_floor`)."""
RING_MARGIN = 1.1
"""... and above this many times the speed there [-]: a model whose modes lie 20 %
stiffer than the screen's rings at 10 % higher speeds."""


def reliable_floor(t: np.ndarray, f: np.ndarray, ok: np.ndarray, t_off: float) -> float:
    """Lowest measured speed [Hz] at which the run-down's estimate is the exciter's.

    The rotation rate of the acceleration vector is the exciter's while the forced
    vibration dominates. Once the exciter has run down through a mode, the riddle
    rings at the mode's own frequency, as strongly as it is forced on a light screen
    (40 kg, a 1 mm unbalance at 10 Hz): the estimate then jumps about (10.2, 9.3, 3.6,
    6.9 Hz within 0.15 s) where the exciter's speed falls steadily. The estimate is
    trusted to :data:`RING_BACKOFF_S` before it first rises by more than 0.25 Hz +
    2 % above its running minimum or falls ten times faster than it did in the first
    second after switch-off, and stays off the line of its last half second after
    that (a material impact disturbs it for its smoothing's 0.1 s, then it is back:
    -0.6 / +0.6 Hz for a 10 g impact at 12 Hz), above :data:`RING_MARGIN` times the
    speed there, and never below :data:`FLOOR_HZ` (where Table 1's run-down meets
    its modes: 5.2 Hz).
    """
    sel = (t > t_off + 0.2) & ok
    ts, fv = t[sel], f[sel]
    if ts.size < 3:
        return FLOOR_HZ
    fall = -np.gradient(fv, ts)
    first = ts < t_off + 1.0
    typical = max(float(np.median(fall[first] if first.any() else fall)), 0.1)

    def off_line(i: int) -> bool:
        before = (ts > ts[i] - 0.5) & (ts < ts[i] - 0.05)
        after = (ts > ts[i] + RING_TRANSIENT_S) & (ts < ts[i] + 0.4)
        if np.count_nonzero(before) < 10 or np.count_nonzero(after) < 10:
            return True
        line = np.polyfit(ts[before], fv[before], 1)
        miss = float(np.median(np.abs(fv[after] - np.polyval(line, ts[after]))))
        return miss > 0.25 + 0.02 * fv[i]

    start = 0
    while start < ts.size:
        low = np.minimum.accumulate(fv[start:])
        rest = fv[start:]
        broken = np.flatnonzero((rest > low + 0.25 + 0.02 * low) | (fall[start:] > 10.0 * typical))
        if not broken.size:
            return FLOOR_HZ
        i = start + int(broken[0])
        if off_line(i):
            trusted = float(np.interp(ts[i] - RING_BACKOFF_S, ts, fv))
            return max(FLOOR_HZ, RING_MARGIN * trusted)
        start = int(np.searchsorted(ts, ts[i] + RING_TRANSIENT_S))
    return FLOOR_HZ


FRICTION_GRID = 9
"""Frictions of the grid, geometric over the search's bounds, that brackets each
search of :func:`fit_motor_friction` [-] (0.2-10 N m: 1.63 apart)."""

RESUME_S = 3.0
"""A phase-locked run-down replay of the motor fit resumes this long before
switch-off [s]: the motor settles to a new friction's slip within a few tenths
of a second."""


def fit_motor_friction(
    params: ModelParams,
    t: np.ndarray,
    f: np.ndarray,
    ok: np.ndarray,
    nominal: tuple[float, float],
    bounds=(0.2, 10.0),
    acc: tuple[np.ndarray, np.ndarray] | None = None,
) -> MotorFit:
    """Fit f_alpha_m by matching the simulated run-down speed to the measured one.

    The switch times come from :func:`switch_times`, corrected by the bias that
    the same estimator shows on the model's replay of the run. With the
    measured averaged accelerations ``acc = (ax, az)`` [m/s^2], each search's
    replays resume :data:`RESUME_S` before switch-off from a state locked to the
    measured exciter phase (:func:`locked_state`, of the search's starting
    friction): a smoother objective, at a third of the cost of replays from rest.
    """
    t_on0, t_off0, f_n = switch_times(t, f, ok, nominal)
    lo, hi = reliable_floor(t, f, ok, t_off0), f_n - 1.0
    # A screen slow for its modes (12 Hz, a pitch mode at 7.6 Hz: floor 8.7-9.6 Hz)
    # rings within the line's 6 Hz: the line bends there, and the bias the model's
    # replay measures of it depends on the start's suspension (one run's switch-off
    # came back 22 to 145 ms off with two starts). The line then stops at the floor.
    line_floor = lo if lo > f_n - RUNDOWN_LINE_HZ else None
    if line_floor is not None:
        t_on0, t_off0, f_n = switch_times(t, f, ok, nominal, line_floor)
    late = t_on0 is None
    partial = not late and math.isnan(t_on0)
    if late:
        t_on0 = float(t[0]) - LATE_START_S
    elif partial:
        t_on0 = ramp_switch_on(params, t, f, ok, nominal)
    sel = (t > t_off0) & ok & (f > lo) & (f < hi)
    t_sel, f_sel = t[sel], f[sel]

    def with_fam(fam: float) -> ModelParams:
        return dc.replace(params, motor=dc.replace(params.motor, f_alpha_m=float(fam)))

    def speed_rms(fam: float, t_on: float, t_off: float, start) -> tuple[float, np.ndarray]:
        res = simulate(with_fam(fam), Scenario.switched(t_on, t_off, float(t[-1])), start)
        # align on the switch-off: compare the run-down shapes, not the times
        f_sim = np.interp(t_sel - t_off + res.t_off, res.t, model_speed(params, res)[2])
        return float(np.sqrt(np.mean((f_sim - f_sel) ** 2))), f_sim

    def best(fam0: float, t_on: float, t_off: float) -> tuple[float, RunState | None]:
        start = None
        if acc is not None:
            start = locked_state(with_fam(fam0), t, *acc, t_on, t_off, t_off - RESUME_S)

        def rms(v: float) -> float:
            return speed_rms(v, t_on, t_off, start)[0]

        # a grid first: a friction that stops the model early makes it ring in the
        # window too, and the objective has local minima there (a 40 kg screen: 8.1 Hz
        # RMS at 1.65 N m, where 0.5 N m gives 0.002), in which a search begun in the
        # middle of the bounds ended
        grid = np.geomspace(*bounds, FRICTION_GRID)
        k = int(np.argmin([rms(v) for v in grid]))
        opt = minimize_scalar(
            rms,
            bounds=(grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]),
            method="bounded",
            options={"xatol": 1e-4},
        )
        return float(opt.x), start

    fam, _ = best(params.motor.f_alpha_m, t_on0, t_off0)
    res, b_on, b_off = _replayed_switch_times(
        with_fam(fam), t_on0, t_off0, float(t[-1]), nominal, line_floor
    )
    run_down = None if res.t_stop is None else res.t_stop - res.t_off
    t_off = 2 * t_off0 - b_off  # the estimator's bias on the model's replay, removed
    if late:
        t_on = t_on0
    elif partial:
        t_on = ramp_switch_on(with_fam(fam), t, f, ok, nominal)
    else:
        t_on = 2 * t_on0 - b_on
    fam, start = best(fam, t_on, t_off)
    # standard error from the curvature of the sum of squares (n_eff: the speed is
    # smoothed over 0.1 s, so about 10 independent values per second)
    h = 0.01 * fam
    r0, f0 = speed_rms(fam, t_on, t_off, start)
    _, fp = speed_rms(fam + h, t_on, t_off, start)
    jac = (fp - f0) / h
    n_eff = max((t_sel[-1] - t_sel[0]) * 10.0, 1.0)
    sigma2 = r0**2 * f_sel.size / max(n_eff - 1, 1)
    se = math.sqrt(sigma2 / max(float(np.dot(jac, jac)) * n_eff / f_sel.size, 1e-300))
    return MotorFit(
        f_alpha_m=fam,
        f_alpha_m_stderr=se,
        t_on=t_on,
        t_off=t_off,
        nominal_frequency_hz=f_n,
        rms_speed_error_hz=r0,
        window_hz=(lo, hi),
        startup_in_log=not late,
        partial_ramp=partial,
        run_down_s=run_down,
        kink_off=t_off0,
        line_floor=line_floor,
    )


def _replayed_switch_times(
    params: ModelParams, t_on: float, t_off: float, t_end: float, nominal, floor
) -> tuple[SimulationResult, float | None, float]:
    """The model's replay switched at ``t_on``, ``t_off`` to ``t_end`` [s], and the
    switch-on and switch-off times [s] :func:`switch_times` gives of its speed (line
    ``floor`` [Hz]): what the estimator's bias is measured on."""
    res = simulate(params, Scenario.switched(t_on, t_off, t_end))
    _, _, fm, okm = model_speed(params, res)
    b_on, b_off, _ = switch_times(res.t, fm, okm, nominal, floor)
    return res, b_on, b_off


def debiased_switch_off(
    params: ModelParams, motor: MotorFit, t_on: float, t_end: float, nominal: tuple[float, float]
) -> float:
    """The switch-off [s] the speed's kink gives (``motor.kink_off``), its bias measured
    on the replay of ``params`` (switched on at ``t_on``, to ``t_end`` [s]) as
    :func:`fit_motor_friction` measures it on its start's: the bias of a line that
    bends in a passage depends on the suspension replayed."""
    _, _, b_off = _replayed_switch_times(
        params, t_on, motor.kink_off, t_end, nominal, motor.line_floor
    )
    return 2 * motor.kink_off - b_off


def ramp_switch_on(
    params: ModelParams, t: np.ndarray, f: np.ndarray, ok: np.ndarray, nominal: tuple[float, float]
) -> float:
    """Switch-on time [s] of a log begun partway up the start-up ramp: the model's
    start-up speed fitted to the measured one over the ramp's part in the log.

    :func:`switch_times`' line through 40-70 % of nominal cannot place it from the
    ramp's end (twin run 1 begun 0.8 s after switch-on: 155 ms late, and no switch-on
    of the model gives the same line). The time from switch-on to the log's first
    speed is the model's, through the suspension's resonances: as good as ``params``.
    """
    first = float(t[np.flatnonzero(ok)[0]])
    window = ok & (t < nominal[0])
    t_end = float(nominal[0]) + 0.5

    def rms(t_on: float) -> float:
        res = simulate(params, Scenario.switched(t_on, t_end, t_end))
        _, _, fm, okm = model_speed(params, res)
        both = window & (np.interp(t, res.t, okm.astype(float)) > 0.5)
        if np.count_nonzero(both) < 10:
            return math.inf
        return float(np.sqrt(np.mean((np.interp(t[both], res.t, fm) - f[both]) ** 2)))

    opt = minimize_scalar(
        rms, bounds=(first - RAMP_SPAN_S, first - 0.05), method="bounded", options={"xatol": 1e-4}
    )
    return float(opt.x)


def _phase_lead(params, res: SimulationResult, t, ax, az, sel) -> tuple[float, float]:
    """Phase [rad] by which the measured averaged acceleration vector (``ax, az``
    at times ``t``) leads the model's (``res`` at (l_a, h_a)) over the samples
    ``sel``, within half a turn, and the model's signed angular speed there
    [rad/s]. Model and measurement share the lag between exciter and
    acceleration, so this is the exciters' phase difference."""
    ang_meas = np.unwrap(np.arctan2(az[sel], ax[sel]))
    axs, azs = res.point_acceleration(params.l_a, params.h_a)
    ang_sim = np.interp(t[sel], res.t, np.unwrap(np.arctan2(azs, axs)))
    d = float(np.angle(np.mean(np.exp(1j * (ang_meas - ang_sim)))))
    return d, float((ang_sim[-1] - ang_sim[0]) / (t[sel][-1] - t[sel][0]))


def match_exciter_phase(
    params: ModelParams,
    t: np.ndarray,
    ax: np.ndarray,
    az: np.ndarray,
    t_on: float,
    t_off: float,
    nominal: tuple[float, float],
    iterations: int = 3,
) -> float:
    """Switch-on time [s] that puts the model's exciter in phase with the measurement.

    Compares the angle of the averaged acceleration vector, measured and
    simulated, over the first 2 s of the nominal window (model and measurement
    share the lag between exciter and acceleration) and shifts ``t_on`` by the
    phase difference over the signed nominal angular speed. The result is
    within half an exciter turn of the input: only the phase is observable.
    The first seconds, not the last: the model's phase there has integrated its
    speed error over 3 s, not 20 (a 1 % error in f_alpha_m moves the match by
    2-4 ms there, 5-10 ms at the end of a 20-s nominal phase).
    """
    sel = (t > nominal[0]) & (t < nominal[0] + 2.0)
    t_start = t_on
    for _ in range(iterations):
        res = simulate(params, Scenario.switched(t_on, t_off, float(t[-1])))
        d, w = _phase_lead(params, res, t, ax, az, sel)
        t_on -= d / w
        if abs(d) < 1e-3:
            break
    # shifting the whole run by one turn changes nothing: stay near the input
    turn = 2 * math.pi / abs(w)
    return float(t_start + (t_on - t_start + turn / 2) % turn - turn / 2)


LOCK_S = (2.5, 0.5)
"""The window of the nominal phase, from and to [s] before switch-off, whose
measured exciter phase a run-down replay is locked to (:func:`locked_state`)."""


def locked_state(
    params: ModelParams,
    t: np.ndarray,
    ax: np.ndarray,
    az: np.ndarray,
    t_on: float,
    t_off: float,
    t_state: float,
) -> RunState:
    """The model's state at ``t_state`` [s] of the nominal phase, its exciter
    shifted along the steady cycle into phase with the measured averaged
    accelerations ``ax, az`` [m/s^2] over :data:`LOCK_S` before ``t_off``.

    A replay resumed from it (``simulate(..., start=)``) switches off with the
    measured exciter angle, which the run-down is sensitive to: on Table 1's
    model, 1 ms (7 deg) at switch-off moves the normalised envelopes of the
    run-down by 2e-3 RMS and its speed above 7 Hz by 0.03 Hz RMS, through the
    unbalanced mass's gravity torque at low speed. A replay from rest reaches
    switch-off with the phase its speed error has integrated over the whole
    nominal phase (0.7 rad for parameters 1 % off, over 13 s), which made the
    fit's objective ripple with the parameters. The model's nominal phase is
    simulated from ``t_on`` to switch-off; it is steady, so its state at any time
    of the cycle is valid at any other: the shift is a whole number of samples
    along it and a first-order Taylor step for the remainder (at most half a
    sample).
    """
    res = simulate(params, Scenario.switched(t_on, t_off, t_off - 0.5))
    d, w = _phase_lead(params, res, t, ax, az, (t > t_off - LOCK_S[0]) & (t < t_off - LOCK_S[1]))
    fs = params.fs
    # the measured angle at t is the model's at t + d / w
    target = (t_state + d / w - res.t[0]) * fs
    j = int(round(target))
    r = (target - j) / fs
    slope = np.concatenate([res.X[j, 4:], res.qdd[j]])
    return RunState(
        i=int(round(t_state * fs)),
        X=res.X[j] + r * slope,
        p=res.damper_states[j].copy(),
        rest=static_equilibrium(params),  # not X[0]: a log begun running starts moving
    )


def resolve_turn(
    params: ModelParams,
    t: np.ndarray,
    f: np.ndarray,
    ok: np.ndarray,
    t_on: float,
    t_off: float,
    nominal: tuple[float, float],
    turns: int = 2,
) -> float:
    """The switch-on time among ``t_on + k`` exciter turns (|k| <= ``turns``) whose
    simulated start-up speed matches the measured one best [s].

    The phase match fixes the switch-on time only modulo one turn (~50 ms at
    19 Hz); the start-up ramp's estimate (:func:`switch_times`) can be off by
    more than half of that. Shifting the start by a turn shifts the whole
    ramp, which the measured speed during start-up does see.
    """
    turn = 1.0 / max(float(np.median(f[ok & (t > nominal[0]) & (t < nominal[1])])), 1e-9)
    window = ok & (t > t_on - turns * turn) & (t < nominal[0])
    if np.count_nonzero(window) < 10:
        return t_on
    best, best_rms = t_on, math.inf
    for k in range(-turns, turns + 1):
        cand = t_on + k * turn
        res = simulate(params, Scenario.switched(cand, t_off, float(t[-1])))
        _, _, fm, okm = model_speed(params, res)
        both = window & (np.interp(t, res.t, okm.astype(float)) > 0.5)
        if np.count_nonzero(both) < 10:
            continue
        rms = float(np.sqrt(np.mean((np.interp(t[both], res.t, fm) - f[both]) ** 2)))
        if rms < best_rms:
            best, best_rms = cand, rms
    return best
