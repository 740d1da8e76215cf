"""Physics-free numerics on sampled signals: amplitude, frequency, envelope, spread.

Shared by the damper records, the screen runs and the screen estimator, so
that every stage measures a signal the same way.
"""

from __future__ import annotations

import numpy as np
from scipy.fft import next_fast_len
from scipy.signal import hilbert

__all__ = ["amplitude", "dominant_frequency", "envelope", "robust_std"]


def robust_std(x: np.ndarray) -> float:
    """Standard deviation from the median absolute deviation (x 1.4826, exact for
    Gaussian noise) [unit of x]: a few spikes (an impact on the deck) do not count. Of
    a sine of amplitude A it is 1.05 A."""
    x = np.asarray(x, float)
    return 1.4826 * float(np.median(np.abs(x - np.median(x))))


def amplitude(x: np.ndarray, period: int | None = None) -> float:
    """Robust amplitude of a periodic signal [unit of x].

    With ``period`` (samples): the median over whole periods of each period's
    half peak-to-peak range, so that a start-up transient or a drifting offset
    does not count. Without: half the 0.5-99.5 percentile range.
    """
    x = np.asarray(x, float)
    if period and x.size >= 2 * period:
        n = x.size // period
        cycles = x[: n * period].reshape(n, period)
        return 0.5 * float(np.median(np.ptp(cycles, axis=1)))
    lo, hi = np.percentile(x, [0.5, 99.5])
    return 0.5 * float(hi - lo)


def dominant_frequency(x: np.ndarray, fs: float) -> float:
    """Frequency of a near-sinusoidal signal [Hz].

    From the mean spacing of its rising zero crossings (linearly interpolated)
    when there are at least three; else the largest spectral peak,
    parabola-refined on the log spectrum.
    """
    x = np.asarray(x, float) - np.median(x)
    n = x.size
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    if up.size >= 3:
        tc = up + x[up] / (x[up] - x[up + 1])
        return float((up.size - 1) * fs / (tc[-1] - tc[0]))
    spec = np.abs(np.fft.rfft(x * np.hanning(n)))
    k = int(np.argmax(spec[1:])) + 1
    if 1 <= k < spec.size - 1:
        a, b, c = np.log(spec[k - 1 : k + 2] + 1e-300)
        k = k + 0.5 * (a - c) / (a - 2 * b + c)
    return float(k * fs / n)


def roughness(x: np.ndarray) -> float:
    """RMS of a signal's second difference over its RMS about its median [-].

    A sine's is (2 pi f / fs)^2. A damper's force follows the piston's velocity, sharply
    at the reversals, and is rougher than its displacement (4-80 times on the UTFSM
    records; a dashpot's force, as smooth as its stroke, ties with it). Non-finite
    samples are left out; NaN for a constant signal.
    """
    c = np.asarray(x, float)
    c = c[np.isfinite(c)]
    dev = float(np.sqrt(np.mean((c - np.median(c)) ** 2))) if c.size > 2 else 0.0
    return float(np.sqrt(np.mean(np.diff(c, 2) ** 2))) / dev if dev > 0 else float("nan")


def band_share(x: np.ndarray, fs: float, f0: float, rel: float = 0.15) -> float:
    """Share of a signal's power (about its mean, Hann-windowed) within ``f0`` ± ``rel``
    ``f0`` [-]: near 1 for one steady sine at ``f0``, small for a broadband motion.

    The band is at least the Hann window's main lobe (± 2 frequency bins), where a few
    periods' sine spreads its power."""
    x = np.asarray(x, float)
    x = x - x.mean()
    p = np.abs(np.fft.rfft(x * np.hanning(x.size))) ** 2
    f = np.fft.rfftfreq(x.size, 1.0 / fs)
    total = float(np.sum(p[1:]))
    if total <= 0.0 or not np.isfinite(f0):
        return 0.0
    near = np.abs(f - f0) <= max(rel * f0, 2.0 * fs / x.size)
    return float(np.sum(p[near]) / total)


def envelope(x: np.ndarray, fs: float, smooth_s: float = 0.05) -> np.ndarray:
    """Amplitude envelope: |analytic signal|, smoothed over ``smooth_s`` seconds.

    Along the last axis (each row of a 2-D array is one signal). The analytic
    signal is taken over the signal zero-padded to at least twice its length, at
    a fast FFT length: unpadded, the transform joins the signal's end to its
    start, and a log begun with the screen running put 1 % of its nominal
    amplitude into the free decay at its end, where the screen has come to rest
    (the Hilbert kernel falls off as 1 / time); and a length with a large prime
    factor made one transform four times slower. A complex
    ``x`` is taken as the analytic signal itself. The moving mean (``smooth_s *
    fs`` samples, zero beyond the ends) is centred as ``np.convolve(...,
    mode="same")`` centres it.
    """
    x = np.asarray(x)
    n_t = x.shape[-1]
    if np.iscomplexobj(x):
        env = np.abs(x)
    else:
        env = np.abs(hilbert(x.astype(float), N=next_fast_len(2 * n_t), axis=-1)[..., :n_t])
    n = max(int(smooth_s * fs), 1)
    pad = [(0, 0)] * (env.ndim - 1) + [(n // 2 + 1, (n - 1) // 2)]
    c = np.cumsum(np.pad(env, pad), axis=-1)
    return (c[..., n:] - c[..., :-n]) / n
