"""Signal conditioning of Sec. 3.2: Eq. (8) low-pass, double integration, high-pass.

Eq. (8): ``z(i) = H_b(z^-1) (T_s / (1 - z^-1))^2 a(i)`` with Butterworth
filters: low-pass 50 Hz on the acceleration; high-pass 4 Hz for displacements
used in time-domain analysis, 18 Hz for trajectory analysis. vscreen applies
the high-pass after each integration (velocity and displacement) and once to
the acceleration, so that neither an acceleration offset nor the integration
constant can grow into a ramp; zero-phase (forward-backward, ``sosfiltfilt``)
by default, which leaves the phase between channels intact — what J_TL and the
trajectories need. ``causal=True`` gives the one-pass form of Eq. (8) (with its
phase lag), for comparison with an online implementation.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.fft import ifft, irfft, next_fast_len, rfft
from scipy.signal import butter, sosfilt, sosfiltfilt, sosfreqz

__all__ = [
    "FilterSettings",
    "double_integrate",
    "double_integrate_fft",
    "highpass",
    "lowpass",
]


@dataclass(frozen=True)
class FilterSettings:
    """Eq. (8) filter choices; cut-offs in Hz, Butterworth orders."""

    lowpass_hz: float = 50.0
    lowpass_order: int = 4
    highpass_hz: float = 4.0
    highpass_order: int = 4
    causal: bool = False

    def describe(self) -> str:
        kind = "causal (one pass)" if self.causal else "zero-phase (forward-backward)"
        return (
            f"Butterworth low-pass {self.lowpass_hz:g} Hz order {self.lowpass_order}, "
            f"high-pass {self.highpass_hz:g} Hz order {self.highpass_order} after each "
            f"integration, {kind}"
        )


@lru_cache(maxsize=64)
def _design(order: int, fc: float, btype: str, fs: float) -> np.ndarray:
    # a design costs as much as filtering 20 000 samples; the fits reuse a few
    return butter(order, fc, btype, fs=fs, output="sos")


def _apply(sos, x, causal):
    """Filter along the last axis (each row of a 2-D array is one signal)."""
    sos = sos.copy()  # scipy wants a writable one; the cached design stays intact
    return sosfilt(sos, x, axis=-1) if causal else sosfiltfilt(sos, x, axis=-1)


def lowpass(x: np.ndarray, fs: float, fc: float, order: int = 4, causal: bool = False):
    """Butterworth low-pass along the last axis [unit of x]."""
    return _apply(_design(order, float(fc), "lowpass", float(fs)), x, causal)


def highpass(x: np.ndarray, fs: float, fc: float, order: int = 4, causal: bool = False):
    """Butterworth high-pass along the last axis [unit of x]."""
    return _apply(_design(order, float(fc), "highpass", float(fs)), x, causal)


def _cumtrapz(x: np.ndarray, dt: float) -> np.ndarray:
    out = np.empty_like(x)
    out[..., 0] = 0.0
    np.cumsum(0.5 * (x[..., 1:] + x[..., :-1]) * dt, axis=-1, out=out[..., 1:])
    return out


def double_integrate(a: np.ndarray, fs: float, settings: FilterSettings = FilterSettings()):
    """Velocity [m/s] and displacement [m] from acceleration [m/s^2] by Eq. (8).

    ``a`` is one signal or several, one per row (the last axis is time).

    Returns
    -------
    (a_filtered, v, x): the low-passed acceleration and the two integrals.
    """
    c = settings.causal
    dt = 1.0 / fs
    a = lowpass(np.asarray(a, float), fs, settings.lowpass_hz, settings.lowpass_order, c)
    hp = _design(settings.highpass_order, float(settings.highpass_hz), "highpass", float(fs))
    a_hp = _apply(hp, a, c)
    v = _apply(hp, _cumtrapz(a_hp, dt), c)
    x = _apply(hp, _cumtrapz(v, dt), c)
    return a, v, x


@lru_cache(maxsize=16)
def _displacement_response(n_fft: int, fs: float, settings: FilterSettings) -> np.ndarray:
    """Frequency response [s^2] at the ``rfft`` bins of ``n_fft`` samples of the
    zero-phase chain of :func:`double_integrate`, acceleration to displacement:
    |low-pass|^2 |high-pass|^6 and the trapezoidal rule twice,
    (T/2 (1 + z^-1) / (1 - z^-1))^2; zero at DC, where the high-passes are."""
    w = 2.0 * np.pi * np.arange(n_fft // 2 + 1) / n_fft
    lp = sosfreqz(_design(settings.lowpass_order, settings.lowpass_hz, "lowpass", fs), w)[1]
    hp = sosfreqz(_design(settings.highpass_order, settings.highpass_hz, "highpass", fs), w)[1]
    z = np.exp(-1j * w[1:])
    H = np.zeros(w.size, complex)
    H[1:] = np.abs(lp[1:]) ** 2 * np.abs(hp[1:]) ** 6 * (0.5 / fs * (1 + z) / (1 - z)) ** 2
    return H


def double_integrate_fft(
    a: np.ndarray,
    fs: float,
    settings: FilterSettings = FilterSettings(),
    pad_s: float = 2.0,
    analytic: bool = False,
    n_out: int | None = None,
) -> np.ndarray:
    """Displacement [m] from acceleration [m/s^2]: the zero-phase chain of
    :func:`double_integrate` applied as one frequency response, along the last
    axis, over the signal zero-padded by ``pad_s`` seconds [s].

    Away from the ends (a few times 1 / highpass_hz) it is the same linear
    operator as the forward-backward filters, for a fifth of their cost; at the
    ends it treats the signal as zero outside, so give it one that starts and
    ends at rest or tapered (the screen fit's replays). Zero-phase only.
    ``analytic``: return the analytic signal (complex; its real part is the
    displacement, its modulus the envelope), from the same transform.
    ``n_out``: samples to return (default: as many as ``a`` has); beyond the end
    of ``a``, the response to a signal at rest. A fixed ``n_out`` keeps the
    transform's length fixed for signals of varying length (the fit's replays,
    which stop when the screen has settled), so the result moves smoothly with
    them.
    """
    if settings.causal:
        raise ValueError("double_integrate_fft: zero-phase only (settings.causal is set)")
    a = np.asarray(a, float)
    n_t = max(a.shape[-1], n_out or 0)
    n_fft = next_fast_len(n_t + int(pad_s * fs), real=True)
    spec = rfft(a, n_fft, axis=-1) * _displacement_response(n_fft, float(fs), settings)
    if not analytic:
        return irfft(spec, n_fft, axis=-1)[..., :n_t]
    # one-sided spectrum, doubled but at DC and Nyquist: the analytic signal's
    spec[..., 1 : (n_fft + 1) // 2] *= 2.0
    return ifft(spec, n_fft, axis=-1)[..., :n_t]


def undo_first_order_lowpass(x: np.ndarray, fs: float, fc: float) -> np.ndarray:
    """Invert an analog first-order low-pass of corner fc: ``x + x_dot / (2 pi fc)``.

    The ADXL evaluation boards' 50 Hz RC anti-aliasing filter delays a 19 Hz
    vibration by 21 deg and attenuates it by 7 %: enough to spoil any comparison
    with the mechanics. The derivative is a central difference; apply the
    inverse to signals already low-passed well below fs/2 (its gain grows with
    frequency).
    """
    return x + np.gradient(x) * fs / (2.0 * np.pi * fc)
