"""The equations of motion against a symbolic derivation from Eq. (2).

sympy builds T and V of Eq. (2) with the conventions of docs/model.md, applies
Lagrange's equations with the generalised forces of Eq. (3) (and the damper
forces at their points), and the result must equal ``screen.eom`` at random
states and parameters to round-off.
"""

from __future__ import annotations

import dataclasses as dc
import functools

import numpy as np
import pytest
import sympy as sp

from vscreen.model import screen as S
from vscreen.model.params import ModelParams


@functools.lru_cache(maxsize=1)
def lagrangian_model():
    t = sp.symbols("t")
    names = "m_s I_s l_er h_er l_sf h_sf l_sr h_sr k_sx k_sz m_e I_er r_e g l_mf h_mf l_mr h_mr"
    par = sp.symbols(names)
    (
        m_s,
        I_s,
        l_er,
        h_er,
        l_sf,
        h_sf,
        l_sr,
        h_sr,
        k_sx,
        k_sz,
        m_e,
        I_er,
        r_e,
        g,
        l_mf,
        h_mf,
        l_mr,
        h_mr,
    ) = par
    x, z, ph, al = (sp.Function(n)(t) for n in ("x", "z", "phi", "alpha"))
    q = [x, z, ph, al]

    def point(l, h):  # Eq. (9) convention
        return x + l * sp.cos(ph) + h * sp.sin(ph), z - l * sp.sin(ph) + h * sp.cos(ph)

    th = al + ph
    x_er, z_er = point(l_er, h_er)
    x_em, z_em = x_er - r_e * sp.cos(th), z_er + r_e * sp.sin(th)
    I_em = I_er - m_e * r_e**2
    T = (
        m_s * (x.diff(t) ** 2 + z.diff(t) ** 2) / 2
        + I_s * ph.diff(t) ** 2 / 2
        + m_e * (x_em.diff(t) ** 2 + z_em.diff(t) ** 2) / 2
        + I_em * th.diff(t) ** 2 / 2
    )
    V = m_s * g * z + m_e * g * z_em
    for l, h in ((l_sf, h_sf), (l_sr, h_sr)):
        xp, zp = point(l, h)
        V += k_sx * (xp - l) ** 2 / 2 + k_sz * (zp - h) ** 2 / 2
    L = T - V
    # Non-conservative generalised forces: viscous/dry terms and the motor enter as
    # given numbers (cx, cz, cphi: forces/torques on x, z, phi; me: M_e on theta),
    # dampers as forces at their attachment points, by virtual work.
    cx, cz, cphi, me = sp.symbols("cx cz cphi me")
    F = sp.symbols("F0:4")
    Q = [cx, cz, cphi + me, me]
    for j, (l, h) in enumerate(((l_mf, h_mf), (l_mf, h_mf), (l_mr, h_mr), (l_mr, h_mr))):
        xp, zp = point(l, h)
        fx, fz = (F[j], 0) if j % 2 == 0 else (0, F[j])
        for k, qk in enumerate(q):
            Q[k] += fx * sp.diff(xp, qk) + fz * sp.diff(zp, qk)
    eqs = [sp.diff(L.diff(qk.diff(t)), t) - L.diff(qk) - Q[k] for k, qk in enumerate(q)]
    acc = [qk.diff(t, 2) for qk in q]
    Mmat = sp.Matrix([[sp.diff(e, a) for a in acc] for e in eqs])
    rest = sp.Matrix([e.subs({a: 0 for a in acc}) for e in eqs])
    state = sp.symbols("X0:8")
    subs = {}
    for k, qk in enumerate(q):
        subs[qk.diff(t, 2)] = 0
        subs[qk.diff(t)] = state[4 + k]
    for k, qk in enumerate(q):
        subs[qk] = state[k]
    Mmat = Mmat.subs(subs)
    rest = rest.subs(subs)
    args = (*par, *state, cx, cz, cphi, me, *F)
    return sp.lambdify(args, Mmat, "numpy"), sp.lambdify(args, rest, "numpy")


def _random_params(rng):
    p = ModelParams()
    s = dc.replace(
        p.screen,
        **{
            k: getattr(p.screen, k) * rng.uniform(0.7, 1.3)
            for k in (
                "m_s",
                "I_s",
                "l_er",
                "h_er",
                "k_sx",
                "k_sz",
                "c_xs",
                "c_zs",
                "c_phi",
                "f_phi",
            )
        },
    )
    m = dc.replace(
        p.motor, m_e=p.motor.m_e * rng.uniform(0.7, 1.3), r_e=p.motor.r_e * rng.uniform(0.7, 1.3)
    )
    return dc.replace(p, screen=s, motor=m)


@pytest.mark.parametrize("seed", range(6))
def test_eom_matches_lagrange(seed):
    rng = np.random.default_rng(seed)
    p = _random_params(rng)
    P = S.pack(p)
    X = np.concatenate(
        [rng.normal(0, [3e-3, 3e-3, 0.3, 10.0]), rng.normal(0, [0.3, 0.3, 2.0, 120.0])]
    )
    fmr = rng.normal(0, 800, 4)
    M = np.empty((4, 4))
    qdd = np.empty(4)
    motor = 3 if seed % 2 else 0  # MOTOR_AUTO or MOTOR_OFF
    _, mm = S.eom(P, X, fmr, motor, False, M, qdd)
    s, m, d = p.screen, p.motor, p.damper
    me_torque = m.p_e * mm
    cx, cz = -s.c_xs * X[4], -s.c_zs * X[5]
    cphi = -s.c_phi * X[6] - s.f_phi * np.tanh(X[6] / p.numerics.eps_phi)
    Mf, rf = lagrangian_model()
    args = (
        s.m_s,
        s.I_s,
        s.l_er,
        s.h_er,
        s.l_sf,
        s.h_sf,
        s.l_sr,
        s.h_sr,
        s.k_sx,
        s.k_sz,
        m.m_e,
        m.I_er,
        m.r_e,
        s.g,
        d.l_mrf,
        d.h_mrf,
        d.l_mrr,
        d.h_mrr,
        *X,
        cx,
        cz,
        cphi,
        me_torque,
        *fmr,
    )
    Ms = np.array(Mf(*args), dtype=float)
    rs = np.array(rf(*args), dtype=float).ravel()
    expect = np.linalg.solve(Ms, -rs)
    S.mass_matrix(P, X, M)
    np.testing.assert_allclose(M, Ms, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(qdd, expect, rtol=1e-9, atol=1e-9 * np.abs(expect).max())


def test_prescribed_speed_is_the_constrained_lagrangian():
    """With theta_dot held, q_ddot satisfies the first three equations and theta_ddot = 0."""
    rng = np.random.default_rng(7)
    p = ModelParams()
    P = S.pack(p)
    X = np.concatenate([rng.normal(0, [3e-3, 3e-3, 0.1, 5.0]), [0.1, -0.2, 0.5, 100.0]])
    M = np.empty((4, 4))
    qdd = np.empty(4)
    fmr = np.zeros(4)
    S.eom(P, X, fmr, 0, True, M, qdd)
    assert qdd[2] + qdd[3] == 0.0
    free = np.empty(4)
    _, _ = S.eom(P, X, fmr, 0, False, M, free)
    # the difference is produced by a pure torque on theta: M (qdd - free) ~ (0, 0, tau, tau)
    S.mass_matrix(P, X, M)
    r = M @ (qdd - free)
    assert abs(r[0]) < 1e-9 * abs(r[3]) and abs(r[1]) < 1e-9 * abs(r[3])
    assert r[2] == pytest.approx(r[3], rel=1e-9)
