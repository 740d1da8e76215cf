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
in log parameters (:func:`fit_screen`). :func:`fit_structure` is the
envelope-only fit with the motor held fixed.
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

__all__ = ["ScreenFit", "StructureFit", "envelope", "fit_screen", "fit_structure"]

NAMES = ("k_sx", "k_sz", "c_xs", "c_zs")
UNITS = {"k_sx": "N/m", "k_sz": "N/m", "c_xs": "N s/m", "c_zs": "N s/m"}


def envelope(x: np.ndarray, fs: float, smooth_s: float = 0.05) -> np.ndarray:
    """Amplitude envelope: |analytic signal|, smoothed over ``smooth_s`` seconds."""
    env = np.abs(hilbert(x))
    n = max(int(smooth_s * fs), 1)
    return np.convolve(env, np.ones(n) / n, mode="same")


@dataclass(frozen=True)
class StructureFit:
    """Identified suspension parameters with standard errors and correlation."""

    values: dict[str, float]
    stderr: dict[str, float]
    correlation: np.ndarray
    rms_envelope_error_m: float
    params: ModelParams
    success: bool


def _simulated_xz(params: ModelParams, t_on: float, t_off: float, t_end: float):
    sc = Scenario(
        t_rest=max(t_on, 0.0),
        t_startup=0.0,
        t_nominal=t_off - max(t_on, 0.0),
        t_rundown_max=t_end - t_off + 0.5,
    )
    res = simulate(params, sc)
    ax, az = point_acceleration(
        params.l_a,
        params.h_a,
        res.qdd[:, 0],
        res.qdd[:, 1],
        res.X[:, 2],
        res.X[:, 6],
        res.qdd[:, 2],
    )
    fs = params.fs
    # The same conditioning as the measurement (Eq. 8, 4 Hz): compare like with like.
    x = double_integrate(ax, fs, FilterSettings(highpass_hz=4.0))[2]
    z = double_integrate(az, fs, FilterSettings(highpass_hz=4.0))[2]
    return res.t, x, z


def fit_structure(
    params: ModelParams,
    t: np.ndarray,
    x_meas: np.ndarray,
    z_meas: np.ndarray,
    t_on: float,
    t_off: float,
    start: ModelParams | None = None,
) -> StructureFit:
    """Fit (k_sx, k_sz, c_xs, c_zs) to measured averaged-location displacements.

    Parameters
    ----------
    params : everything else (masses, geometry, the identified motor)
    t, x_meas, z_meas : the run's time [s] and conditioned x_a, z_a [m] (4 Hz)
    t_on, t_off : identified motor switch times [s]
    start : starting values (``params`` when None)
    """
    fs = params.fs
    start = start or params

    def normalised(tt, x):
        # Relative to the nominal plateau: a sensor's gain error (+-3 % with nominal
        # sensitivities) would otherwise bias the damping that shapes the peaks.
        env = envelope(x, fs)
        return env / np.median(env[(tt > t_off - 5.0) & (tt < t_off - 0.5)])

    env_x, env_z = normalised(t, x_meas), normalised(t, z_meas)
    # The run-down, through the resonances until the riddle is quiet. (The start-up
    # passage is left out: the identified switch-on time is only good to ~0.1 s.)
    sel = (t > t_off) & (t < t_off + 7.0)
    scale = 1.0
    u0 = np.log([getattr(start.screen, n) for n in NAMES])

    def with_u(u):
        return dc.replace(
            params, screen=dc.replace(params.screen, **dict(zip(NAMES, np.exp(u), strict=True)))
        )

    def residuals(u):
        ts, xs, zs = _simulated_xz(with_u(u), t_on, t_off, float(t[-1]))
        ex = np.interp(t[sel], ts, normalised(ts, xs))
        ez = np.interp(t[sel], ts, normalised(ts, zs))
        return np.concatenate([ex - env_x[sel], ez - env_z[sel]]) / scale

    lo = u0 - math.log(3.0)
    hi = u0 + math.log(3.0)
    ls = least_squares(
        residuals,
        u0,
        bounds=(lo, hi),
        diff_step=1e-3,
        x_scale=1.0,
        xtol=1e-10,
        ftol=1e-10,
        max_nfev=200,
    )
    vals = np.exp(ls.x)
    J = ls.jac / vals  # d r / d p
    # The envelope is smooth over ~0.05 s: about 20 independent values per second.
    n = ls.fun.size
    n_eff = max(np.count_nonzero(sel) / fs * 20.0 * 2, len(NAMES) + 1)
    s2 = float(np.sum(ls.fun**2)) / n * n / (n_eff - len(NAMES))
    try:
        cov = np.linalg.inv(J.T @ J) * s2 * n / n_eff
        se = np.sqrt(np.clip(np.diag(cov), 0, None))
        corr = cov / np.outer(se, se)
    except np.linalg.LinAlgError:
        se = np.full(len(NAMES), np.inf)
        corr = np.full((len(NAMES), len(NAMES)), np.nan)
    fitted = with_u(ls.x)
    return StructureFit(
        values=dict(zip(NAMES, vals.tolist(), strict=True)),
        stderr=dict(zip(NAMES, se.tolist(), strict=True)),
        correlation=corr,
        rms_envelope_error_m=float(np.sqrt(np.mean((ls.fun * scale) ** 2))),
        params=fitted,
        success=bool(ls.success),
    )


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

    def normalised(tt, x):
        env = envelope(x, fs)
        return env / np.median(env[(tt > t_off - 5.0) & (tt < t_off - 0.5)])

    env_x, env_z = normalised(t, x_meas), normalised(t, z_meas)
    names = (*NAMES, "f_alpha_m")
    u0 = np.log([*(getattr(params.screen, n) for n in NAMES), mf.f_alpha_m])

    def with_u(u):
        v = np.exp(u)
        p = dc.replace(
            params, screen=dc.replace(params.screen, **dict(zip(NAMES, v[:4], strict=True)))
        )
        return dc.replace(p, motor=dc.replace(p.motor, f_alpha_m=float(v[4])))

    def residuals(u):
        p = with_u(u)
        sc = Scenario(
            t_rest=max(t_on, 0.0),
            t_startup=0.0,
            t_nominal=t_off - max(t_on, 0.0),
            t_rundown_max=float(t[-1]) - t_off + 0.5,
        )
        res = simulate(p, sc)
        axs, azs = point_acceleration(
            p.l_a, p.h_a, res.qdd[:, 0], res.qdd[:, 1], res.X[:, 2], res.X[:, 6], res.qdd[:, 2]
        )
        xs = double_integrate(axs, fs, FilterSettings(highpass_hz=4.0))[2]
        zs = double_integrate(azs, fs, FilterSettings(highpass_hz=4.0))[2]
        ex = np.interp(t[sel], res.t, normalised(res.t, xs))
        ez = np.interp(t[sel], res.t, normalised(res.t, zs))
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
