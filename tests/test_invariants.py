"""Tier 3: invariants and properties of the model functions."""

from __future__ import annotations

import dataclasses as dc
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp, trapezoid

from vscreen.model import screen as S
from vscreen.model.boucwen import bw_advance, bw_path, bw_rate, bw_response
from vscreen.model.controller import (
    exciter_force,
    semi_active_force,
    virtual_exciter_force,
)
from vscreen.model.kinematics import point_acceleration, point_position
from vscreen.model.motor import kloss_torque
from vscreen.model.params import (
    BoucWenParams,
    ModelParams,
    MotorParams,
    ScreenParams,
)
from vscreen.model.simulator import simulate_prescribed

TABLE1 = ModelParams()
LB, UB = TABLE1.damper.lb, TABLE1.damper.ub


def _motor_args(m: MotorParams):
    return 2 * math.pi * m.f_m0, 2 * math.pi * m.f_th, m.M_a, m.M_k, m.s_k


def test_energy_conserved_without_losses():
    """No damping, no friction, motor off: T + V stays put (Eq. 2), drift <= 1e-6."""
    s = dc.replace(TABLE1.screen, c_xs=0.0, c_zs=0.0, c_phi=0.0, f_phi=0.0)
    m = dc.replace(TABLE1.motor, f_alpha_m=0.0)
    p = dc.replace(TABLE1, screen=s, motor=m)
    P = S.pack(p)
    from vscreen.model.simulator import Scenario, _integrate

    X0 = S.static_equilibrium(p)
    X0[0] += 2e-3
    X0[2] += 2e-3
    X0[7] = 60.0  # exciter spinning freely at ~10 Hz
    n = 10001
    (x, *_), _ = _integrate(P, X0, n, 4, 1e-3, n + 1, n + 1, 0, 0.0, False, False, Scenario())
    M = np.empty((4, 4))
    e = np.array([S.energy(P, x[i], M) for i in range(0, n, 10)])
    e_eq = S.energy(P, S.static_equilibrium(p), M)
    drift = np.max(np.abs(e - e[0])) / (e[0] - e_eq)
    assert drift <= 1e-6


def test_losses_only_remove_energy():
    """With damping and friction and the motor off, T + V never increases."""
    P = S.pack(TABLE1)
    from vscreen.model.simulator import Scenario, _integrate

    X0 = S.static_equilibrium(TABLE1)
    X0[1] += 3e-3
    X0[7] = 50.0
    n = 3001
    (x, *_), _ = _integrate(P, X0, n, 4, 1e-3, n + 1, n + 1, 0, 0.0, False, False, Scenario())
    M = np.empty((4, 4))
    e = np.array([S.energy(P, xi, M) for xi in x])
    assert np.all(np.diff(e) <= 1e-9 * abs(e[0]))


@pytest.mark.parametrize("bw", [LB, UB], ids=["0A", "1A"])
@pytest.mark.parametrize(("f", "a"), [(1.5, 0.015), (6.0, 0.005), (20.0, 0.002), (18.85, 0.0018)])
def test_bouc_wen_loop_dissipates(bw, f, a):
    """The work of the damper force on the piston over a steady cycle is negative."""
    fs = 20000.0
    t = np.arange(int(3 * fs / f)) / fs
    w = 2 * math.pi * f
    x, v = a * np.sin(w * t), a * w * np.cos(w * t)
    force, _ = bw_response(bw, x, v, 1 / fs)
    last = t >= t[-1] - 1 / f
    work = trapezoid(force[last] * v[last], t[last])
    assert work < 0
    hyst = trapezoid(-(force[last] + bw.c * v[last]) * v[last], t[last])
    assert hyst > 0  # the hysteretic part dissipates on its own


def test_motor_torque_zero_at_synchronous_speed():
    args = _motor_args(TABLE1.motor)
    w0 = args[0]
    assert kloss_torque(w0, *args) == 0.0
    assert kloss_torque(0.99 * w0, *args) > 0
    assert kloss_torque(1.01 * w0, *args) < 0


def test_kloss_characteristic_points():
    m = TABLE1.motor
    args = _motor_args(m)
    w0 = args[0]
    assert kloss_torque(0.0, *args) == pytest.approx(m.M_a)  # starting torque, Eq. (1)
    assert kloss_torque(w0 * (1 - m.s_k), *args) == pytest.approx(m.M_k)
    # Table 1: M_n = 5.12 N m at s_n = 0.067
    assert kloss_torque(w0 * (1 - 0.067), *args) == pytest.approx(m.M_n, rel=0.01)


@given(
    alpha=st.floats(-10, 10),
    phi=st.floats(-0.1, 0.1),
    dth=st.floats(0, 200),
    dalpha=st.floats(-4, 4),
)
def test_virtual_exciter_force_magnitude(alpha, phi, dth, dalpha):
    """|F_alg| = F_e / N for each damper pair, Eq. (12)."""
    fe = exciter_force(TABLE1.motor.m_e, TABLE1.motor.r_e, dth)
    fx, fz = virtual_exciter_force(alpha, phi, fe, dalpha, 2.0, 2.0)
    assert math.hypot(fx, fz) == pytest.approx(fe / 2.0, rel=1e-12, abs=1e-12)


@given(f=st.floats(-1e4, 1e4), a=st.floats(-1e4, 1e4), b=st.floats(-1e4, 1e4))
def test_semi_active_inside_bounds(f, a, b):
    out = semi_active_force(f, a, b)
    assert min(a, b) <= out <= max(a, b)
    if min(a, b) <= f <= max(a, b):
        assert out == f


def test_semi_active_simulation_stays_in_bounds(sim):
    r, _ = sim(kind="nominal", control="semi", dalpha=-0.75 * math.pi, t_nominal=6.0)
    f = r.damper_force
    lo = np.minimum(f[..., 2], f[..., 3])
    hi = np.maximum(f[..., 2], f[..., 3])
    assert np.all(f[..., 0] >= lo - 1e-9) and np.all(f[..., 0] <= hi + 1e-9)


def _bw_ode(bw, p0, du, v=1.0):
    """Reference: Eq. (11) integrated in time at constant piston velocity v over |du|."""
    T = abs(du / v)
    sol = solve_ivp(
        lambda t, p: [bw_rate(p[0], v, bw.alpha, bw.beta, bw.A, bw.n)],
        (0, T),
        [p0],
        method="LSODA",
        rtol=1e-11,
        atol=1e-14,
    )
    return sol.y[0, -1]


@pytest.mark.parametrize("bw", [LB, UB], ids=["0A", "1A"])
@pytest.mark.parametrize("p0", [-1.2, -0.9, -0.3, 0.0, 0.4, 0.99, 1.1])
@pytest.mark.parametrize("du", [1e-6, 3e-5, 4e-4, 3e-3])
def test_bw_exact_step_matches_ode(bw, p0, du):
    psat = math.sqrt(bw.A / (bw.alpha + bw.beta))
    p = p0 * psat
    assert bw_advance(p, du, bw.alpha, bw.beta, bw.A, bw.n) == pytest.approx(
        _bw_ode(bw, p, du), rel=1e-7, abs=1e-9 * psat
    )
    # and downward, by the model's odd symmetry
    assert bw_advance(p, -du, bw.alpha, bw.beta, bw.A, bw.n) == pytest.approx(
        _bw_ode(bw, p, du, v=-1.0), rel=1e-7, abs=1e-9 * psat
    )


def test_bw_general_n_branch_agrees_with_closed_form():
    """n = 2 through the numerical branch (n = 2 + 1e-12) matches the closed form.

    The long strokes saturate: the branch stops stepping at the fixed point.
    """
    for bw in (LB, UB):
        for p0 in (-0.5, 0.0, 0.7):
            for du in (1e-5, 1e-3, 3e-2):
                exact = bw_advance(p0, du, bw.alpha, bw.beta, bw.A, 2.0)
                num = bw_advance(p0, du, bw.alpha, bw.beta, bw.A, 2.0 + 1e-12)
                assert num == pytest.approx(exact, rel=1e-6, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(p=st.floats(-1.0, 1.0), a=st.floats(0, 2e-3), b=st.floats(0, 2e-3), up=st.booleans())
def test_bw_steps_compose(p, a, b, up):
    """Rate independence: two monotonic steps equal one step of their sum."""
    s = 1.0 if up else -1.0
    for bw in (LB, UB):
        one = bw_advance(p, s * (a + b), bw.alpha, bw.beta, bw.A, bw.n)
        two = bw_advance(
            bw_advance(p, s * a, bw.alpha, bw.beta, bw.A, bw.n),
            s * b,
            bw.alpha,
            bw.beta,
            bw.A,
            bw.n,
        )
        assert two == pytest.approx(one, rel=1e-9, abs=1e-12)


def test_bw_path_splits_at_reversal():
    """Across a velocity reversal the path goes to the turning point and back."""
    bw = UB
    dt = 1e-3
    # x(t) = 1e-3 * (1 - (t - 0.5 dt)^2 / (0.5 dt)^2): turning point at mid-step
    u0 = u1 = 0.0
    v0, v1 = 4e-3 / dt, -4e-3 / dt
    p_path = bw_path(0.0, u0, u1, v0, v1, dt, bw.alpha, bw.beta, bw.A, bw.n)
    up = bw_advance(0.0, 1e-3, bw.alpha, bw.beta, bw.A, bw.n)
    expect = bw_advance(up, -1e-3, bw.alpha, bw.beta, bw.A, bw.n)
    assert p_path == pytest.approx(expect, rel=1e-12)
    assert p_path != 0.0


def test_point_acceleration_is_second_derivative(paper_run):
    """Eq. (9) agrees with twice differentiating the point position of Eq. (9)'s frame."""
    r, _ = paper_run
    l, h = 0.559, -0.035
    sl = r.window(10.0, 10.5)
    x, z = point_position(l, h, r.X[sl, 0], r.X[sl, 1], r.X[sl, 2])
    ax, az = point_acceleration(
        l, h, r.qdd[sl, 0], r.qdd[sl, 1], r.X[sl, 2], r.X[sl, 6], r.qdd[sl, 2]
    )
    dt = 1.0 / r.params.fs
    num_x = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
    num_z = (z[2:] - 2 * z[1:-1] + z[:-2]) / dt**2
    scale = np.abs(ax).max()
    assert np.max(np.abs(num_x - ax[1:-1])) < 0.01 * scale
    assert np.max(np.abs(num_z - az[1:-1])) < 0.01 * scale


def test_prescribed_speed_holds_exciter_speed():
    r = simulate_prescribed(TABLE1, 5.0, 1.0)
    assert np.allclose(r.exciter_speed, 2 * math.pi * 5.0, rtol=1e-10)


def test_static_equilibrium_is_at_rest():
    X0 = S.static_equilibrium(TABLE1)
    P = S.pack(TABLE1)
    M = np.empty((4, 4))
    qdd = np.empty(4)
    S.eom(P, X0, np.zeros(4), 0, True, M, qdd)
    assert np.max(np.abs(qdd[:3])) < 1e-10
    # the suspension carries the weight: 2 k_sz dz = (m_s + m_e) g, to first order
    s, m = TABLE1.screen, TABLE1.motor
    assert -X0[1] == pytest.approx((s.m_s + m.m_e) * s.g / (2 * s.k_sz), rel=0.02)


def test_parameters_are_used_not_cached_constants():
    """A changed stiffness changes the compiled result (parameters travel as arrays)."""
    from vscreen.model.frequency import natural_frequencies

    f1 = natural_frequencies(TABLE1)
    stiff = dc.replace(TABLE1, screen=dc.replace(TABLE1.screen, k_sz=4 * TABLE1.screen.k_sz))
    f2 = natural_frequencies(stiff)
    assert f2[1] == pytest.approx(2 * f1[1], rel=0.05)
    assert ScreenParams().k_sz == 57094.0 and isinstance(BoucWenParams().n, float)


def test_linear_modes_match_the_nonlinear_frequency_response():
    """python-control's modes of the linearised suspension (Table 1) against the peaks of
    the nonlinear steady-state response: within 0.1 Hz (issue 12)."""
    import control

    from vscreen.model.frequency import frequency_response, linear_model, linear_modes

    sys = linear_model(TABLE1)
    assert isinstance(sys, control.StateSpace) and sys.nstates == 6
    modes = linear_modes(TABLE1)
    assert list(modes) == ["x", "z", "phi"]  # ascending, as in Fig. 12
    fr = frequency_response(TABLE1, frequencies=np.arange(3.5, 5.6, 0.05))
    for dof, m in modes.items():
        assert m.unbalance_peak_hz == pytest.approx(fr.resonance_hz[dof], abs=0.1), dof
        assert 0.0 < m.damping_ratio < 0.2


def test_undamped_linear_modes_are_the_natural_frequencies():
    from vscreen.model.frequency import linear_modes, natural_frequencies

    free = dc.replace(TABLE1, screen=dc.replace(TABLE1.screen, c_xs=0.0, c_zs=0.0, c_phi=0.0))
    modes = linear_modes(free)
    assert all(abs(m.damping_ratio) < 1e-6 for m in modes.values())
    assert [m.natural_frequency_hz for m in modes.values()] == pytest.approx(
        list(natural_frequencies(free)), rel=1e-6
    )
