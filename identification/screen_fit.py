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

import dataclasses as dc
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import hilbert

from vscreen.identification.filters import FilterSettings, double_integrate
from vscreen.identification.kinematics import point_acceleration
from vscreen.identification.motor_fit import (
    exciter_speed,
    fit_motor_friction,
    match_exciter_phase,
    model_speed,
)
from vscreen.identification.params import ModelParams
from vscreen.identification.simulator import Scenario, simulate

__all__ = ["ScreenFit", "envelope", "fit_screen"]

NAMES = ("k_sx", "k_sz", "c_xs", "c_zs", "c_phi", "f_phi")


def envelope(x: np.ndarray, fs: float, smooth_s: float = 0.05) -> np.ndarray:
    """Amplitude envelope: |analytic signal|, smoothed over ``smooth_s`` seconds."""
    env = np.abs(hilbert(x))
    n = max(int(smooth_s * fs), 1)
    return np.convolve(env, np.ones(n) / n, mode="same")


def _simulated_run(params: ModelParams, t_on: float, t_off: float, t_end: float, positions):
    """Replay a run with the model through the measurement's conditioning.

    Returns the simulation, the exciter speed [Hz] as :func:`exciter_speed`
    estimates it, and for each (l, h) in ``positions`` the x and z
    displacements [m] by Eq. (8) with a 4 Hz high-pass.
    """
    res = simulate(params, Scenario.switched(t_on, t_off, t_end))
    f = model_speed(params, res)[2]
    fset = FilterSettings(highpass_hz=4.0)
    q = (res.qdd[:, 0], res.qdd[:, 1], res.X[:, 2], res.X[:, 6], res.qdd[:, 2])
    disp = []
    for l_j, h_j in positions:
        for a in point_acceleration(l_j, h_j, *q):
            disp.append(double_integrate(a, params.fs, fset)[2])
    return res, f, disp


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
    correlation: np.ndarray
    """Correlation matrix of the fitted parameters, in the order of ``values``."""
    rms_residual: float
    """RMS of the residual vector (normalised envelopes, speed in half-Hz) [-]."""
    t_on: float
    t_off: float
    params: ModelParams
    success: bool


def fit_screen(
    params: ModelParams,
    t: np.ndarray,
    ax: np.ndarray,
    az: np.ndarray,
    sensors,
    nominal: tuple[float, float],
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
        ``[(l, h, x, z), ...]``: each sensor's position on the riddle [m] and
        its displacements [m], Eq. (8) with a 4 Hz high-pass.
    nominal
        Start and end [s] of the nominal phase.
    """
    fs = params.fs
    f, ok = exciter_speed(ax, az, fs)
    mf = fit_motor_friction(params, t, f, ok, nominal)
    t_off = mf.t_off
    sel = (t > t_off) & (t < t_off + 7.0)
    spd = (t > t_off) & ok & (f > mf.window_hz[0]) & (f < mf.window_hz[1])
    positions = [(s[0], s[1]) for s in sensors]
    measured = [_normalised_envelope(t, d, fs, t_off)[sel] for s in sensors for d in s[2:4]]
    names = (*NAMES, "f_alpha_m")

    def with_u(u):
        v = np.exp(u)
        p = dc.replace(
            params, screen=dc.replace(params.screen, **dict(zip(NAMES, v[:-1], strict=True)))
        )
        return dc.replace(p, motor=dc.replace(p.motor, f_alpha_m=float(v[-1])))

    def residuals(u, t_on):
        res, f_sim, disp = _simulated_run(with_u(u), t_on, t_off, float(t[-1]), positions)
        parts = [
            np.interp(t[sel], res.t, _normalised_envelope(res.t, d, fs, t_off)) - m
            for d, m in zip(disp, measured, strict=True)
        ]
        f_sim = np.interp(t[spd] - t_off + res.t_off, res.t, f_sim)
        return np.concatenate([*parts, (f_sim - f[spd]) / 2.0])

    u0 = np.log([*(getattr(params.screen, n) for n in NAMES), mf.f_alpha_m])
    bounds = (u0 - math.log(3.0), u0 + math.log(3.0))
    u, t_on = u0, mf.t_on
    # the exciter phase at switch-off is matched with the model at hand; after
    # the first fit the model has changed, so match again and refit
    for _ in range(2):
        t_on = match_exciter_phase(with_u(u), t, ax, az, t_on, t_off, nominal)
        ls = least_squares(
            residuals,
            u,
            bounds=bounds,
            args=(t_on,),
            diff_step=1e-3,
            xtol=1e-8,
            ftol=1e-8,
            max_nfev=100,
        )
        u = ls.x
    vals = np.exp(ls.x)
    J = ls.jac / vals
    # envelopes smoothed over 50 ms and speed estimates are correlated over
    # about that: count 20 independent samples per second, and the 2 x n
    # sensor channels as three (the riddle's rigid-body degrees of freedom)
    n_eff = max((np.count_nonzero(sel) * 3 + np.count_nonzero(spd)) / fs * 20.0, len(names) + 1)
    s2 = float(np.sum(ls.fun**2)) / (n_eff - len(names))
    try:
        cov = np.linalg.inv(J.T @ J) * s2 * ls.fun.size / n_eff
        se = np.sqrt(np.clip(np.diag(cov), 0, None))
        corr = cov / np.outer(se, se)
    except np.linalg.LinAlgError:
        se = np.full(len(names), np.inf)
        corr = np.full((len(names), len(names)), np.nan)
    return ScreenFit(
        values=dict(zip(names, vals.tolist(), strict=True)),
        stderr=dict(zip(names, se.tolist(), strict=True)),
        correlation=corr,
        rms_residual=float(np.sqrt(np.mean(ls.fun**2))),
        t_on=t_on,
        t_off=t_off,
        params=with_u(ls.x),
        success=bool(ls.success),
    )
