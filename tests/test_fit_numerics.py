"""The screen fit's numerics: its finite-difference Jacobian, conditioning of many
channels at once, the envelope, and its robust objective."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares
from scipy.signal import hilbert

from vscreen.identification.motor_fit import locked_state
from vscreen.identification.screen_fit import (
    DIFF_STEP,
    ROBUST_SCALE,
    _Crawl,
    _CrawlWatch,
    _jacobian,
    _minimise,
    _soft_l1_cost,
)
from vscreen.model.filters import FilterSettings, double_integrate, double_integrate_fft
from vscreen.model.frequency import frequency_response
from vscreen.model.params import ModelParams
from vscreen.model.signals import envelope
from vscreen.model.simulator import Scenario, simulate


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


def _crawl(watch, ratios, turn=0.0, drop=0.85):
    """Feeds ``watch`` the points of steps in ``ratios`` (turning by ``turn`` rad per
    step) and objectives whose drops shrink by ``drop``."""
    x, step = np.zeros(2), 0.1
    for i, r in enumerate([1.0, *ratios]):
        watch(x, 1.0 + drop**i)
        watch(x, 1.0 + drop**i)  # asked again at one point: not a step
        step *= r
        x = x + step * np.array([np.cos(turn * i), np.sin(turn * i)])
    watch(x, 1.0 + drop ** (len(ratios) + 1))


def test_a_crawl_is_its_steps_geometric_limit():
    box = (np.full(2, -10.0), np.full(2, 10.0))
    watch = _CrawlWatch(box, 1e-5, active=True)
    with pytest.raises(_Crawl) as crawl:
        _crawl(watch, [0.85] * 4)
    limit = 0.1 / (1 - 0.85)  # the series 0.1 (1 + 0.85 + 0.85^2 + ...)
    np.testing.assert_allclose(crawl.value.limit, [limit, 0.0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(crawl.value.x, [0.1 * (1 - 0.85**4) / 0.15, 0.0], rtol=1e-12)
    watch(np.ones(2), 0.5)  # once per pass
    # clipped to the box
    narrow = _CrawlWatch((box[0], np.full(2, 0.5)), 1e-5, active=True)
    with pytest.raises(_Crawl) as crawl:
        _crawl(narrow, [0.85] * 4)
    assert crawl.value.limit[0] == 0.5
    _crawl(_CrawlWatch(box, 1e-5, active=False), [0.85] * 4)  # the last pass's


@pytest.mark.parametrize(
    "ratios, turn, ftol",
    [
        ([0.97] * 4, 0.0, 1e-5),  # too slow to extrapolate
        ([0.3] * 4, 0.0, 1e-5),  # converges on its own
        ([0.85, 0.6, 0.85, 0.85], 0.0, 1e-5),  # not one ratio
        ([0.85] * 4, 0.5, 1e-5),  # turning [rad per step]
        ([0.85] * 4, 0.0, 0.05),  # near its pass's end: fewer than CRAWL_LEFT steps to go
    ],
)
def test_no_crawl_where_steps_are_not_one_geometric_series(ratios, turn, ftol):
    box = (np.full(2, -10.0), np.full(2, 10.0))
    _crawl(_CrawlWatch(box, ftol, active=True), ratios, turn)


def test_passes_leave_a_crawl_for_its_limit():
    # a Jacobian 6.7 times too steep in one direction (as the screen fit's finite
    # differences can be in f_phi): each Gauss-Newton step covers 15 % of the way
    # there, and one pass takes 30 evaluations to ftol
    rng = np.random.default_rng(5)
    A = rng.normal(size=(40, 3))
    truth = np.array([0.2, -0.1, 0.3])
    noise = rng.normal(0, 1e-3, 40)
    scale = np.array([1.0, 6.7, 1.0])
    locks = []

    def residuals(u, state):
        return 1e-2 * (A @ (u - truth)) + noise

    def jacobian(u, state, box):
        return 1e-2 * A * scale

    def lock(u):
        locks.append(u.copy())
        return len(locks)

    box = (np.full(3, -1.0), np.full(3, 1.0))
    exact = least_squares(
        lambda u: residuals(u, 0), np.zeros(3), loss="soft_l1", f_scale=ROBUST_SCALE, xtol=1e-12
    )
    one = _minimise(residuals, jacobian, np.zeros(3), box, 1e-5, lock, passes=1)
    ls, cost, state, nfev, _ = _minimise(residuals, jacobian, np.zeros(3), box, 1e-5, lock)
    assert one[3] > 25 and nfev < one[3] / 2  # evaluations
    assert cost == pytest.approx(ls.cost) and state == len(locks)
    for got in (one[0].x, ls.x):  # within a tenth of what the noise moves the minimum
        assert np.abs(got - exact.x).max() < 0.1 * np.abs(exact.x - truth).max()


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


def test_fft_conditioning_is_the_filters_chain_away_from_the_ends():
    fs, n = 1000.0, 12_000
    t = np.arange(n) / fs
    rng = np.random.default_rng(3)
    taper = np.clip(t / 2.0, 0, 1) * np.clip((t[-1] - t) / 2.0, 0, 1)
    a = taper * (np.sin(2 * np.pi * 19.2 * t) * 25 + rng.normal(0, 1, n))
    a = np.vstack([a, 0.5 * a[::-1]])
    fset = FilterSettings(highpass_hz=4.0)
    ref = double_integrate(a, fs, fset)[2]
    got = double_integrate_fft(a, fs, fset)
    mid = slice(3000, n - 3000)
    assert np.abs(got - ref)[:, mid].max() < 1e-6 * np.abs(ref[:, mid]).max()
    z = double_integrate_fft(a, fs, fset, analytic=True, n_out=n + 500)
    assert z.shape == (2, n + 500) and np.iscomplexobj(z)
    assert np.allclose(z.real[:, :n], got, atol=1e-9 * np.abs(got).max())
    # the modulus is the envelope: the analytic signal of the same displacement
    ana = hilbert(got, axis=-1)
    assert np.allclose(np.abs(z[:, mid]), np.abs(ana[:, mid]), rtol=1e-3)
    with pytest.raises(ValueError, match="zero-phase"):
        double_integrate_fft(a, fs, FilterSettings(causal=True))


def test_locked_state_puts_the_replay_in_phase_with_a_shifted_run():
    """A "measured" run switched on a fraction of a turn later: the state locked
    to its phase is its own state, from the model's unshifted run."""
    p = ModelParams()
    t_on, t_off, shift = 0.5, 6.0, 0.0173  # a third of a turn
    meas = simulate(p, Scenario.switched(t_on + shift, t_off, t_off))
    ax, az = meas.point_acceleration(p.l_a, p.h_a)
    state = locked_state(p, meas.t, ax, az, t_on, t_off, 4.0)
    truth = meas.state_at(4.0)
    assert state.i == truth.i
    dx = state.X - truth.X
    dx[3] = math.remainder(dx[3], 2 * math.pi)
    scale = np.abs(meas.X[3000:4000]).max(axis=0) - np.abs(meas.X[3000:4000]).min(axis=0)
    assert abs(dx[3]) < 2e-4  # the exciter angle [rad]; 3e-5 measured
    rest = [0, 1, 2, 4, 5, 6, 7]
    assert np.all(np.abs(dx[rest]) < 1e-3 * scale[rest])  # 2e-5 of each swing measured
    # from rest, unlocked, the state is a third of a turn off
    plain = simulate(p, Scenario.switched(t_on, t_off, t_off)).state_at(4.0)
    assert abs(math.remainder(plain.X[3] - truth.X[3], 2 * math.pi)) > 1.0


def test_frequency_response_settles_to_the_long_runs_value():
    f = np.array([3.8, 4.7, 5.2, 12.0])
    for control in ("none", "0A"):
        fast = frequency_response(frequencies=f, control=control)
        full = frequency_response(frequencies=f, control=control, tol=0.0)
        assert np.allclose(fast.normalised, full.normalised, rtol=2e-3)


def test_a_run_switched_on_before_its_first_sample_is_the_later_part_of_one_from_rest():
    """``Scenario.switched`` with a negative switch-on (a log begun running): the
    motor's start-up is simulated before the first sample, so the run is, sample
    for sample, the same run from rest from its switch-on + |t_on| on."""
    p = ModelParams()
    late = simulate(p, Scenario.switched(-3.0, 4.0, 11.0))
    rest = simulate(p, Scenario.switched(0.5, 7.5, 14.5))
    assert late.t_on == -3.0 and late.t_off == 4.0
    assert late.t_stop == pytest.approx(rest.t_stop - 3.5, abs=1e-9)
    n = min(late.t.size, rest.t.size - 3500)
    d = late.X[:n] - rest.X[3500 : 3500 + n]
    d[:, 3] = np.remainder(d[:, 3] + math.pi, 2 * math.pi) - math.pi
    assert np.abs(d).max() < 1e-9
    assert not [w for w in late.warnings if "drifting" in w]


def test_the_preroll_drift_test_sees_the_mean_speed_not_its_ripple():
    """Within each turn the unbalanced mass's weight makes the exciter speed ripple
    by more than a settled start-up still drifts: the default 3-s pre-roll of
    Table 1's nominal scenario warned of a 0.36 %/s drift that its mean speed
    does not have (0.03 %/s); one too short for the start-up still warns."""
    p = ModelParams()
    assert not simulate(p, Scenario(kind="nominal", t_nominal=0.2)).warnings
    short = simulate(p, Scenario(kind="nominal", t_nominal=0.2, t_preroll=1.5)).warnings
    assert any("drifting" in w for w in short)


def test_the_envelope_of_a_log_begun_running_is_right_at_its_end():
    """Unpadded, the analytic signal joins a record's end to its start: a record
    begun at full amplitude put a share of it into the small envelope at its end."""
    fs = 1000.0
    t = np.arange(int(20 * fs)) / fs
    amp = np.where(t < 12.0, 1.0, np.exp(-(t - 12.0) / 1.5))
    x = amp * np.sin(2 * np.pi * 19.0 * t)
    env = envelope(x, fs, smooth_s=0.05)
    tail = (t > 17.0) & (t < 19.9)
    assert np.abs(env[tail] / amp[tail] - 1).max() < 0.03
