"""Suspension stiffness and damping from the resonance passages (Sec. 2.4, 3.3).

Second part of the screen estimator. A time-domain fit of the 19 Hz oscillation
over 25 s fails on phase drift: a 0.1 % error in the exciter speed puts the
simulation half a cycle off within a few seconds. Envelopes carry no phase.
The start-up and run-down sweep the exciter frequency through the riddle's
resonances, so the displacement envelopes over time are, in effect, the
frequency response: the time of each peak tells the stiffness, its height and
width the damping, the nominal plateau the mass-to-eccentricity ratio.

So: the motor is identified first (:mod:`motor_fit`: switch times, and
f_alpha_m from the run-down speed); then for candidate (k_sx, k_sz, c_xs, c_zs,
f_alpha_m) the full scenario is simulated, its averaged-location displacements
go through the same Eq. (8) conditioning as the measurement, and the Hilbert
envelopes of x_a and z_a over the run-down — normalised by their nominal
plateau, so that sensor gain errors do not bias the damping — are matched to
the measured ones together with the run-down speed, by bounded least squares
in log parameters (:func:`fit_screen`).
"""

from __future__ import annotations

import dataclasses as dc
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import hilbert

from vscreen.identification.filters import FilterSettings, double_integrate
from vscreen.identification.kinematics import point_acceleration
from vscreen.identification.params import ModelParams
from vscreen.identification.simulator import Scenario, simulate

__all__ = ["ScreenFit", "envelope", "fit_screen"]

NAMES = ("k_sx", "k_sz", "c_xs", "c_zs")


def envelope(x: np.ndarray, fs: float, smooth_s: float = 0.05) -> np.ndarray:
    """Amplitude envelope: |analytic signal|, smoothed over ``smooth_s`` seconds."""
    env = np.abs(hilbert(x))
    n = max(int(smooth_s * fs), 1)
    return np.convolve(env, np.ones(n) / n, mode="same")


def _simulated_run(params: ModelParams, t_on: float, t_off: float, t_end: float):
    """Replay a run with the model; x_a, z_a through the measurement's Eq. (8) conditioning."""
    res = simulate(params, Scenario.switched(t_on, t_off, t_end))
    ax, az = point_acceleration(
        params.l_a,
        params.h_a,
        res.qdd[:, 0],
        res.qdd[:, 1],
        res.X[:, 2],
        res.X[:, 6],
        res.qdd[:, 2],
    )
    x = double_integrate(ax, params.fs, FilterSettings(highpass_hz=4.0))[2]
    z = double_integrate(az, params.fs, FilterSettings(highpass_hz=4.0))[2]
    return res, x, z


def _normalised_envelope(t: np.ndarray, x: np.ndarray, fs: float, t_off: float) -> np.ndarray:
    """Envelope relative to the nominal plateau (the 4.5 s before switch-off).

    A sensor's gain error (+-3 % with nominal sensitivities) would otherwise bias
    the damping that shapes the resonance peaks.
    """
    env = envelope(x, fs)
    return env / np.median(env[(t > t_off - 5.0) & (t < t_off - 0.5)])


@dataclass(frozen=True)
class ScreenFit:
    """Motor friction, switch times and suspension parameters of one run."""

    values: dict[str, float]
    stderr: dict[str, float]
    t_on: float
    t_off: float
    params: ModelParams
    success: bool


def fit_screen(
    params: ModelParams,
    t: np.ndarray,
    ax: np.ndarray,
    az: np.ndarray,
    x_meas: np.ndarray,
    z_meas: np.ndarray,
    nominal: tuple[float, float],
) -> ScreenFit:
    """Joint fit of f_alpha_m and (k_sx, k_sz, c_xs, c_zs) to speed and envelopes.

    The two parts are coupled: the run-down speed depends a little on the
    riddle's losses, the times of the resonance passages on the speed. Fitted
    one after the other from a structure 30 % off, f_alpha_m is biased by a few
    per cent and the stiffness absorbs the timing error; so both residuals —
    the run-down speed where it is reliable, and the normalised envelopes —
    go into one least-squares problem, started from the motor-only fit.
    """
    from vscreen.identification.motor_fit import exciter_speed, fit_motor_friction

    fs = params.fs
    f, ok = exciter_speed(ax, az, fs)
    mf = fit_motor_friction(params, t, f, ok, nominal)
    t_on, t_off = mf.t_on, mf.t_off
    sel = (t > t_off) & (t < t_off + 7.0)
    spd = (t > t_off) & ok & (f > mf.window_hz[0]) & (f < mf.window_hz[1])

    env_x = _normalised_envelope(t, x_meas, fs, t_off)
    env_z = _normalised_envelope(t, z_meas, fs, t_off)
    names = (*NAMES, "f_alpha_m")
    u0 = np.log([*(getattr(params.screen, n) for n in NAMES), mf.f_alpha_m])

    def with_u(u):
        v = np.exp(u)
        p = dc.replace(
            params, screen=dc.replace(params.screen, **dict(zip(NAMES, v[:4], strict=True)))
        )
        return dc.replace(p, motor=dc.replace(p.motor, f_alpha_m=float(v[4])))

    def residuals(u):
        res, xs, zs = _simulated_run(with_u(u), t_on, t_off, float(t[-1]))
        ex = np.interp(t[sel], res.t, _normalised_envelope(res.t, xs, fs, t_off))
        ez = np.interp(t[sel], res.t, _normalised_envelope(res.t, zs, fs, t_off))
        f_sim = np.interp(t[spd] - t_off + res.t_off, res.t, res.exciter_speed / (2 * math.pi))
        return np.concatenate([ex - env_x[sel], ez - env_z[sel], (f_sim - f[spd]) / 2.0])

    ls = least_squares(
        residuals,
        u0,
        bounds=(u0 - math.log(3.0), u0 + math.log(3.0)),
        diff_step=1e-3,
        xtol=1e-10,
        ftol=1e-10,
        max_nfev=200,
    )
    vals = np.exp(ls.x)
    J = ls.jac / vals
    n_eff = max((np.count_nonzero(sel) * 2 + np.count_nonzero(spd)) / fs * 20.0, len(names) + 1)
    s2 = float(np.sum(ls.fun**2)) / (n_eff - len(names))
    try:
        cov = np.linalg.inv(J.T @ J) * s2 * ls.fun.size / n_eff
        se = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        se = np.full(len(names), np.inf)
    return ScreenFit(
        values=dict(zip(names, vals.tolist(), strict=True)),
        stderr=dict(zip(names, se.tolist(), strict=True)),
        t_on=t_on,
        t_off=t_off,
        params=with_u(ls.x),
        success=bool(ls.success),
    )
