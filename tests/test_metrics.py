"""Quality indices on signals with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vscreen.model.metrics import (
    j_ft,
    j_tl,
    mse_ft,
    mse_ft_max,
    phase_lag,
    trajectory_ellipse,
)

FS, F0 = 1000.0, 19.2
T = np.arange(5000) / FS


@pytest.mark.parametrize("shift", [0.0, 0.3, math.pi / 4, 1.0, math.pi / 2, 2.5, math.pi])
def test_j_tl_of_known_phase(shift):
    x = np.sin(2 * math.pi * F0 * T)
    z = 0.7 * np.sin(2 * math.pi * F0 * T - shift)
    assert j_tl(x, z, FS, F0) == pytest.approx(abs(math.cos(shift)), abs=2e-3)


def test_phase_lag_resolves_below_one_sample():
    x = np.sin(2 * math.pi * F0 * T)
    z = np.sin(2 * math.pi * F0 * T - 0.05)  # 0.4 samples
    assert phase_lag(x, z, FS, F0) == pytest.approx(0.05, abs=3e-3)


def test_trajectory_ellipse():
    w = 2 * math.pi * F0 * T
    x = 2.0 * np.cos(w) * math.cos(0.3) - 0.5 * np.sin(w) * math.sin(0.3)
    z = 2.0 * np.cos(w) * math.sin(0.3) + 0.5 * np.sin(w) * math.cos(0.3)
    a, b, ang = trajectory_ellipse(x, z)
    assert (a, b, ang) == pytest.approx((2.0, 0.5, 0.3), rel=1e-3)


def test_j_ft():
    f = np.sin(np.linspace(0, 20, 1000))
    assert mse_ft(f, f) == 0.0
    assert j_ft(f, f, 1.0) == 1.0
    assert mse_ft(np.zeros_like(f), f) == pytest.approx(1.0)
    lo, hi = -0.5 * np.ones_like(f), 0.5 * np.ones_like(f)
    worst = mse_ft_max(f, lo, hi, period=50)
    assert 0 < worst < 1
    assert j_ft(np.clip(f, lo, hi), f, worst) >= 0
