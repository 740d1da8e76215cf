"""Quality indices and steady-state summaries: J_TL (Eq. 14), J_FT (Eq. 15)."""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "half_peak_to_peak",
    "j_ft",
    "j_tl",
    "mse_ft",
    "mse_ft_max",
    "phase_lag",
    "semi_major_axis",
    "trajectory_ellipse",
]


def half_peak_to_peak(x: np.ndarray) -> float:
    """Amplitude as half the peak-to-peak range (same unit as x)."""
    x = np.asarray(x, dtype=float)
    return 0.5 * float(np.max(x) - np.min(x))


def trajectory_ellipse(x: np.ndarray, z: np.ndarray) -> tuple[float, float, float]:
    """Semi-axes and inclination of a harmonic trajectory (x, z).

    From the covariance: an ellipse traced uniformly in phase has semi-axes
    sqrt(2 lambda) for the eigenvalues lambda; robust to noise, unlike extrema
    of the radius.

    Returns
    -------
    semi-major, semi-minor (unit of x), angle of the major axis from the
    horizontal [rad], in (-pi/2, pi/2]
    """
    w, v = np.linalg.eigh(np.cov(np.vstack([x, z])))
    angle = math.atan2(v[1, 1], v[0, 1])
    if angle <= -math.pi / 2:
        angle += math.pi
    elif angle > math.pi / 2:
        angle -= math.pi
    return math.sqrt(2.0 * max(w[1], 0.0)), math.sqrt(2.0 * max(w[0], 0.0)), angle


def semi_major_axis(x: np.ndarray, z: np.ndarray) -> float:
    """Semi-major axis of a harmonic trajectory (x, z), see :func:`trajectory_ellipse`."""
    return trajectory_ellipse(x, z)[0]


def phase_lag(x: np.ndarray, z: np.ndarray, fs: float, f0: float) -> float:
    """Phase shift between x and z from the lag of the cross-correlation maximum [rad].

    The maximum of R_xz is searched within +-half a period of f0 and refined by
    a parabola through the three samples around it, since one sample at 1 kHz
    is already 0.12 rad at 19 Hz.
    """
    x = np.asarray(x, float) - np.mean(x)
    z = np.asarray(z, float) - np.mean(z)
    n = x.size
    half = max(int(math.ceil(0.5 * fs / f0)), 1)
    if n <= 2 * half + 2:
        raise ValueError("phase_lag: window shorter than one period")
    lags = np.arange(-half, half + 1)
    r = np.array(
        [
            np.dot(x[max(0, -k) : n - max(0, k)], z[max(0, k) : n - max(0, -k)]) / (n - abs(k))
            for k in lags
        ]
    )
    i = int(np.argmax(r))
    shift = 0.0
    if 0 < i < r.size - 1:
        den = r[i - 1] - 2.0 * r[i] + r[i + 1]
        if den != 0.0:
            shift = 0.5 * (r[i - 1] - r[i + 1]) / den
    return 2.0 * math.pi * f0 * (lags[i] + shift) / fs


def j_tl(x: np.ndarray, z: np.ndarray, fs: float, f0: float) -> float:
    """Trajectory-linearity index J_TL = |cos(Delta beta_xz)|, Eq. (14) [-].

    Parameters
    ----------
    x, z : steady-state horizontal and vertical displacement, same sampling
    fs : sampling frequency [Hz]
    f0 : vibration (exciter) frequency [Hz]
    """
    return abs(math.cos(phase_lag(x, z, fs, f0)))


def mse_ft(f_mr: np.ndarray, f_alg: np.ndarray) -> float:
    """Relative force-tracking error MSE_FT of Eq. (15) [-]."""
    f_alg = np.asarray(f_alg, float)
    return float(np.sum((np.asarray(f_mr, float) - f_alg) ** 2) / np.sum(f_alg**2))


def mse_ft_max(f_alg: np.ndarray, f_lb: np.ndarray, f_ub: np.ndarray, period: int) -> float:
    """Worst-case MSE_FT for one damper and run (the normalisation of Eq. 15).

    As the paper describes: the desired force is shifted in time against the
    bounds, by every lag within one period (``period`` samples), and clipped
    to them; the largest tracking error of those shifted estimates is returned.
    Eq. (15) then divides by the maximum of this over all configurations and
    dampers considered together.
    """
    f_alg = np.asarray(f_alg, float)
    lo = np.minimum(f_lb, f_ub)
    hi = np.maximum(f_lb, f_ub)
    worst = 0.0
    for k in range(max(int(period), 1)):
        shifted = np.roll(f_alg, k)
        worst = max(worst, mse_ft(np.clip(shifted, lo, hi), shifted))
    return worst


def j_ft(f_mr: np.ndarray, f_alg: np.ndarray, mse_max: float) -> float:
    """Force-tracking index J_FT = 1 - MSE_FT / MSE_FT,max, Eq. (15) [-]."""
    return 1.0 - mse_ft(f_mr, f_alg) / mse_max
