"""The screen fit's numerics: its finite-difference Jacobian, conditioning of many
channels at once, the envelope, and its robust objective."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares
from scipy.signal import hilbert

from vscreen.identification.screen_fit import (
    DIFF_STEP,
    ROBUST_SCALE,
    _jacobian,
    _soft_l1_cost,
)
from vscreen.model.filters import FilterSettings, double_integrate
from vscreen.model.signals import envelope


def _fun(u):
    return np.array([np.sin(u[0]) * u[1], u[0] ** 3 + np.exp(u[1]), np.cos(u[0] * u[1])])


def _exact(u):
    a, b = u
    return np.array(
        [
            [np.cos(a) * b, np.sin(a)],
            [3 * a**2, np.exp(b)],
            [-b * np.sin(a * b), -a * np.sin(a * b)],
        ]
    )


@pytest.mark.parametrize("threads", [None, 2])
def test_central_jacobian_is_second_order(threads):
    u = np.array([0.7, -0.3])
    lo, hi = u - 1.0, u + 1.0
    with cf.ThreadPoolExecutor(2) if threads else contextlib.nullcontext() as pool:
        J = _jacobian(_fun, u, _fun(u), lo, hi, pool)
    h = DIFF_STEP * np.maximum(1.0, np.abs(u))
    assert np.abs(J - _exact(u)).max() < 10 * h.max() ** 2


def test_one_sided_inward_at_the_bounds_and_forward_differences():
    u = np.array([0.7, -0.3])
    exact = _exact(u)
    lo, hi = np.array([0.7, -5.0]), np.array([5.0, -0.3])

    def inside(x):  # a model that cannot be evaluated beyond its bounds
        assert np.all(x >= lo) and np.all(x <= hi), x
        return _fun(x)

    # at the lower bound of u0 and the upper of u1: second-order one-sided, inward
    J = _jacobian(inside, u, _fun(u), lo, hi, None)
    assert np.abs(J - exact).max() < 1e-5
    # forward differences: first order, backward at an upper bound
    Jf = _jacobian(inside, u, _fun(u), lo, hi, None, central=False)
    assert 1e-5 < np.abs(Jf - exact).max() < 5e-3


def test_soft_l1_cost_is_least_squares_own():
    f = np.random.default_rng(1).normal(0, 0.01, 200)
    ls = least_squares(lambda x: f + 0 * x, [0.0], loss="soft_l1", f_scale=ROBUST_SCALE)
    assert _soft_l1_cost(f) == pytest.approx(ls.cost, rel=1e-12)


@settings(max_examples=15, deadline=None)
@given(n=st.integers(200, 3000), rows=st.integers(1, 5), seed=st.integers(0, 10**6))
def test_many_channels_condition_as_each_alone(n, rows, seed):
    x = np.random.default_rng(seed).normal(size=(rows, n))
    fset = FilterSettings(highpass_hz=4.0)
    together = double_integrate(x, 1000.0, fset)
    for r in range(rows):
        alone = double_integrate(x[r], 1000.0, fset)
        for a, b in zip(together, alone, strict=True):
            np.testing.assert_allclose(a[r], b, rtol=1e-12, atol=1e-15)
    env = envelope(x, 1000.0)
    for r in range(rows):
        np.testing.assert_allclose(env[r], envelope(x[r], 1000.0), rtol=1e-12, atol=1e-13)


def test_envelope_is_the_smoothed_analytic_amplitude():
    fs, n = 1000.0, 2003  # a length with a large prime factor: padded for the FFT
    t = np.arange(n) / fs
    x = (1.0 + 0.3 * np.sin(2 * np.pi * 0.5 * t)) * np.sin(2 * np.pi * 19.0 * t)
    env = envelope(x, fs, smooth_s=0.05)
    m = 50
    ref = np.convolve(np.abs(hilbert(x)), np.ones(m) / m, mode="same")
    inner = slice(200, n - 200)  # the ends differ by the padding, as any window would
    np.testing.assert_allclose(env[inner], ref[inner], atol=2e-3)
    true = 1.0 + 0.3 * np.sin(2 * np.pi * 0.5 * t)
    assert np.abs(env[inner] - true[inner]).max() < 5e-3
