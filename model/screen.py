"""Equations of motion of the screen: Eq. (2)-(7) in the paper, from the Lagrangian.

Generalised coordinates ``q = (x_s, z_s, phi_s, alpha_e)`` and the state
``X = (q, q_dot)`` of Eq. (6). The kinetic and potential energies of Eq. (2)
give, by Lagrange's equations (equivalently Kane's form for this holonomic
system)::

    M(q) q_ddot = Q(q, q_dot) - m_e J_e(q)^T c_e(q, q_dot)          (Eq. 7 with alpha_e)

where ``J_e`` is the Jacobian of the unbalanced-mass position
``(x_er - r_e cos(theta), z_er + r_e sin(theta))``, theta = alpha_e + phi_s,
``c_e`` its velocity-product acceleration, and ``Q`` gathers gravity, the
springs (unstretched at the zero pose), viscous damping and dry friction of
the riddle, the motor torque ``M_e = p_e M_m`` acting on theta (Eq. 3) and the
damper forces at their attachment points. ``tests/test_derivation.py`` checks
``M`` and the right-hand side against a symbolic derivation of Eq. (2).

The mass matrix is solved numerically at every call, as the paper does for
Eq. (7), instead of expanding its inverse by hand.

All kernels take the parameters packed by :func:`pack` as one float64 array.
"""

from __future__ import annotations

import math

import numpy as np

from vscreen.model._jit import njit
from vscreen.model.motor import (
    MOTOR_AUTO,
    MOTOR_OFF,
    kloss_branch,
    kloss_branch_torque,
    smooth_sign,
)
from vscreen.model.params import (
    BoucWenParams,
    BoucWenPlayParams,
    BoucWenTanhParams,
    ModelParams,
    SpencerParams,
)

__all__ = [
    "DAMPER_NAMES",
    "NP",
    "damper_kinematics",
    "energy",
    "eom",
    "mass_matrix",
    "pack",
    "static_equilibrium",
]

# Layout of the packed parameter array (indices are code, not data).
M_S, I_S, L_ER, H_ER, L_SF, H_SF, L_SR, H_SR, K_SX, K_SZ, C_XS, C_ZS, C_PHI, F_PHI, G = range(15)
M_E, I_ER, R_E, P_E, W_M0, W_TH, M_A, M_K, S_K, F_AM = range(15, 25)
L_MRF, H_MRF, L_MRR, H_MRR = range(25, 29)
BW_LB = 29  # alpha, beta, A, gamma, c, n of the 0 A model
BW_UB = 35  # same for the 1 A model
BW_ALPHA, BW_BETA, BW_A, BW_GAMMA, BW_C, BW_N = range(6)  # offsets within a Bouc-Wen block
N_MRX, N_MRZ, EPS_PHI, EPS_MOTOR = range(41, 45)
DM_LB = 45  # damper class and its extra parameters, 0 A (lower-bound) model
DM_UB = 57  # same for the 1 A model
# offsets within a class block: class (0 Eq. 11, 1 Eq. 11 + tanh, 2 Spencer, 3 Eq. 11 +
# tanh + play), the tanh term's f_v and v_v, then Spencer's alpha, c0, k0, c1, k1, gamma,
# beta, A, n, or the play's share and half-width in the same slots
DM_KIND, DM_FV, DM_VV = range(3)
SP_ALPHA, SP_C0, SP_K0, SP_C1, SP_K1, SP_GAMMA, SP_BETA, SP_A, SP_N = range(3, 12)
PL_SHARE, PL_HALF = range(3, 5)
NP = 69
DAMPER_KINDS = {
    "BoucWenParams": 0,
    "BoucWenTanhParams": 1,
    "SpencerParams": 2,
    "BoucWenPlayParams": 3,
}

DAMPER_NAMES = ("front_horizontal", "front_vertical", "rear_horizontal", "rear_vertical")
"""Damper order used in every array: index j, axis j % 2 (0: x, 1: z), front if j < 2."""


def pack(params: ModelParams) -> np.ndarray:
    """Pack a :class:`ModelParams` into the float64 array the kernels read."""
    s, m, d, c, nu = params.screen, params.motor, params.damper, params.controller, params.numerics
    P = np.empty(NP)
    P[:15] = [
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
        s.c_xs,
        s.c_zs,
        s.c_phi,
        s.f_phi,
        s.g,
    ]
    P[15:25] = [
        m.m_e,
        m.I_er,
        m.r_e,
        m.p_e,
        2 * math.pi * m.f_m0,
        2 * math.pi * m.f_th,
        m.M_a,
        m.M_k,
        m.s_k,
        m.f_alpha_m,
    ]
    P[25:29] = [d.l_mrf, d.h_mrf, d.l_mrr, d.h_mrr]
    P[41:45] = [c.n_mr_x, c.n_mr_z, nu.eps_phi, nu.eps_motor]
    for base, dm, model in ((BW_LB, DM_LB, d.lb), (BW_UB, DM_UB, d.ub)):
        P[dm : dm + 12] = 0.0
        P[dm + DM_KIND] = DAMPER_KINDS[type(model).__name__]
        if isinstance(model, BoucWenPlayParams):
            P[dm + PL_SHARE], P[dm + PL_HALF] = model.share, model.gap / 2
            model = model.base
        bw = model.bw if isinstance(model, BoucWenTanhParams) else model
        if isinstance(model, SpencerParams):
            sp = model
            P[dm + SP_ALPHA : dm + SP_N + 1] = [
                sp.alpha, sp.c0, sp.k0, sp.c1, sp.k1, sp.gamma, sp.beta, sp.A, sp.n
            ]  # fmt: skip
            # the Eq. (11) block is unused by a Spencer model; kept finite
            bw = BoucWenParams(current=sp.current)
        if isinstance(model, BoucWenTanhParams):
            P[dm + DM_FV], P[dm + DM_VV] = model.f_v, model.v_v
        P[base + BW_ALPHA] = bw.alpha
        P[base + BW_BETA] = bw.beta
        P[base + BW_A] = bw.A
        P[base + BW_GAMMA] = bw.gamma
        P[base + BW_C] = bw.c
        P[base + BW_N] = bw.n
    return P


@njit
def damper_kinematics(P, X, j):
    """Piston displacement [m] and velocity [m/s] of damper j along its axis.

    Displacement is measured from the zero pose of the attachment point.
    """
    l = P[L_MRF] if j < 2 else P[L_MRR]
    h = P[H_MRF] if j < 2 else P[H_MRR]
    c = math.cos(X[2])
    s = math.sin(X[2])
    if j % 2 == 0:
        return X[0] + l * c + h * s - l, X[4] + X[6] * (h * c - l * s)
    return X[1] - l * s + h * c - h, X[5] - X[6] * (l * c + h * s)


@njit
def _mass_matrix(P, c, s, ct, st, M):
    """Fill M(q) from cos/sin of phi_s and theta; returns the exciter Jacobian entries.

    ``(jx2, jx3, jz2, jz3)`` are d(x_em, z_em)/d(phi_s, alpha_e); the x_s and
    z_s columns of that Jacobian are unit vectors.
    """
    me, r = P[M_E], P[R_E]
    jx3 = r * st
    jz3 = r * ct
    jx2 = -P[L_ER] * s + P[H_ER] * c + jx3
    jz2 = -P[L_ER] * c - P[H_ER] * s + jz3
    i_em = P[I_ER] - me * r * r  # inverted Steiner, Sec. 2.2
    mt = P[M_S] + me
    M[0, 0] = mt
    M[0, 1] = 0.0
    M[0, 2] = me * jx2
    M[0, 3] = me * jx3
    M[1, 1] = mt
    M[1, 2] = me * jz2
    M[1, 3] = me * jz3
    M[2, 2] = P[I_S] + me * (jx2 * jx2 + jz2 * jz2) + i_em
    M[2, 3] = me * (jx2 * jx3 + jz2 * jz3) + i_em
    M[3, 3] = P[I_ER]
    for a in range(4):
        for b in range(a):
            M[a, b] = M[b, a]
    return jx2, jx3, jz2, jz3


@njit
def mass_matrix(P, X, M):
    """Fill the 4x4 symmetric mass matrix M(q) of Eq. (7) (alpha_e row included)."""
    th = X[2] + X[3]
    _mass_matrix(P, math.cos(X[2]), math.sin(X[2]), math.cos(th), math.sin(th), M)


@njit
def _point_force(l, h, c, s, fx, fz):
    """Generalised force (x_s, z_s, phi_s) of a force (fx, fz) at riddle point (l, h).

    The phi_s part is the moment about the centre of mass, as M_s in Eq. (5).
    """
    return fx, fz, fx * (h * c - l * s) - fz * (l * c + h * s)


@njit
def _solve(M, f0, f1, f2, f3, qdd, prescribed):
    """Solve M q_ddot = f using the structure of M (M00 = M11, M01 = 0).

    x_s and z_s are eliminated first (Schur complement); what remains is 2x2,
    or 1x1 with the exciter speed prescribed (theta_ddot = 0, alpha_ddot = -phi_ddot).
    """
    mt = M[0, 0]
    a2, a3, c2, c3 = M[0, 2], M[0, 3], M[1, 2], M[1, 3]
    if prescribed:
        a2 -= a3
        c2 -= c3
        k22 = M[2, 2] - 2.0 * M[2, 3] + M[3, 3] - (a2 * a2 + c2 * c2) / mt
        phi = (f2 - f3 - (a2 * f0 + c2 * f1) / mt) / k22
        qdd[0] = (f0 - a2 * phi) / mt
        qdd[1] = (f1 - c2 * phi) / mt
        qdd[2] = phi
        qdd[3] = -phi
        return
    k22 = M[2, 2] - (a2 * a2 + c2 * c2) / mt
    k23 = M[2, 3] - (a2 * a3 + c2 * c3) / mt
    k33 = M[3, 3] - (a3 * a3 + c3 * c3) / mt
    r2 = f2 - (a2 * f0 + c2 * f1) / mt
    r3 = f3 - (a3 * f0 + c3 * f1) / mt
    det = k22 * k33 - k23 * k23
    phi = (r2 * k33 - k23 * r3) / det
    al = (k22 * r3 - k23 * r2) / det
    qdd[0] = (f0 - a2 * phi - a3 * al) / mt
    qdd[1] = (f1 - c2 * phi - c3 * al) / mt
    qdd[2] = phi
    qdd[3] = al


@njit(inline=True)
def eom(P, X, fmr, motor, prescribed, M, qdd):
    """Generalised accelerations q_ddot for state X (Eq. 4-7); returns the motor torques.

    Parameters
    ----------
    P : packed parameters (:func:`pack`)
    X : state (x_s, z_s, phi_s, alpha_e, and their rates) [m, rad, m/s, rad/s]
    fmr : forces of the four dampers on the riddle along their axes [N], order DAMPER_NAMES
    motor : MOTOR_OFF, MOTOR_STARTUP or MOTOR_RUNNING (that branch of Eq. 1 held,
        so an integrator can stop at the switch), or MOTOR_AUTO (branch by speed)
    prescribed : if True the exciter's absolute speed theta_dot is held constant
        (a speed-controlled drive, used for the frequency response of Sec. 3.4)
    M : 4x4 work array, left holding M(q)
    qdd : output, length 4 [m/s^2, rad/s^2]

    Returns
    -------
    (M_kloss, M_m) : electromagnetic and net motor torque [N m]; with
        ``prescribed``, (NaN, torque the drive applies to the exciter / p_e).
    """
    x, z, phi, al, dx, dz, dphi, dal = X[0], X[1], X[2], X[3], X[4], X[5], X[6], X[7]
    th = al + phi
    dth = dal + dphi
    c, s = math.cos(phi), math.sin(phi)
    ct, st = math.cos(th), math.sin(th)
    me, r, g = P[M_E], P[R_E], P[G]
    jx2, jx3, jz2, jz3 = _mass_matrix(P, c, s, ct, st, M)
    # Velocity-product (centripetal) acceleration of the unbalanced mass.
    cx = -dphi * dphi * (P[L_ER] * c + P[H_ER] * s) + r * ct * dth * dth
    cz = dphi * dphi * (P[L_ER] * s - P[H_ER] * c) - r * st * dth * dth
    f0 = -me * cx - P[C_XS] * dx
    f1 = -me * cz - (P[M_S] + me) * g - P[C_ZS] * dz
    f2 = (
        -me * (jx2 * cx + jz2 * cz)
        - me * g * jz2
        - P[C_PHI] * dphi
        - P[F_PHI] * smooth_sign(dphi, P[EPS_PHI])
    )
    f3 = -me * (jx3 * cx + jz3 * cz) - me * g * jz3
    for pt in range(2):
        l = P[L_SF] if pt == 0 else P[L_SR]
        h = P[H_SF] if pt == 0 else P[H_SR]
        q0, q1, q2 = _point_force(
            l, h, c, s, -P[K_SX] * (x + l * c + h * s - l), -P[K_SZ] * (z - l * s + h * c - h)
        )
        f0 += q0
        f1 += q1
        f2 += q2
    for j in range(4):
        if fmr[j] != 0.0:
            l = P[L_MRF] if j < 2 else P[L_MRR]
            h = P[H_MRF] if j < 2 else P[H_MRR]
            fx = fmr[j] if j % 2 == 0 else 0.0
            q0, q1, q2 = _point_force(l, h, c, s, fx, fmr[j] - fx)
            f0 += q0
            f1 += q1
            f2 += q2
    if prescribed:
        _solve(M, f0, f1, f2, f3, qdd, True)
        # Torque the speed-controlled drive applies to theta: the alpha_e row's residual.
        tau = M[3, 0] * qdd[0] + M[3, 1] * qdd[1] + (M[3, 2] - M[3, 3]) * qdd[2] - f3
        return math.nan, tau / P[P_E]
    speed_m = P[P_E] * dth
    mk = 0.0
    if motor != MOTOR_OFF:
        branch = kloss_branch(speed_m, P[W_TH]) if motor == MOTOR_AUTO else motor
        mk = kloss_branch_torque(speed_m, branch, P[W_M0], P[M_A], P[M_K], P[S_K])
    mm = mk - P[F_AM] * smooth_sign(speed_m, P[EPS_MOTOR])  # M_m of Sec. 2.1
    me_torque = P[P_E] * mm  # M_e = p_e M_m acts on theta: Q_phi and Q_alpha, Eq. (3)
    _solve(M, f0, f1, f2 + me_torque, f3 + me_torque, qdd, False)
    return mk, mm


@njit
def energy(P, X, M):
    """Mechanical energy T + V of Eq. (2) [J]; springs relaxed at the zero pose."""
    mass_matrix(P, X, M)
    t = 0.0
    for a in range(4):
        for b in range(4):
            t += 0.5 * X[4 + a] * M[a, b] * X[4 + b]
    x, z, phi = X[0], X[1], X[2]
    c, s = math.cos(phi), math.sin(phi)
    v = 0.0
    for pt in range(2):
        l = P[L_SF] if pt == 0 else P[L_SR]
        h = P[H_SF] if pt == 0 else P[H_SR]
        v += 0.5 * P[K_SX] * (x + l * c + h * s - l) ** 2
        v += 0.5 * P[K_SZ] * (z - l * s + h * c - h) ** 2
    z_em = z - P[L_ER] * s + P[H_ER] * c + P[R_E] * math.sin(X[3] + phi)
    v += P[G] * (P[M_S] * z + P[M_E] * z_em)
    return t + v


def static_equilibrium(params: ModelParams, theta: float = -0.5 * math.pi) -> np.ndarray:
    """State at rest under gravity, exciter mass hanging at absolute angle ``theta``.

    Newton iterations on the nonlinear static balance of (x_s, z_s, phi_s);
    theta = -pi/2 puts the unbalanced mass straight below its axis (stable).

    Returns
    -------
    X0 : state vector of length 8 [m, rad, m/s, rad/s]
    """
    P = pack(params)
    M = np.empty((4, 4))
    qdd = np.empty(4)
    fmr = np.zeros(4)

    def residual(q):
        X = np.array([q[0], q[1], q[2], theta - q[2], 0, 0, 0, 0], dtype=float)
        eom(P, X, fmr, MOTOR_OFF, True, M, qdd)
        return qdd[:3].copy()

    q = np.zeros(3)
    for _ in range(50):
        r = residual(q)
        Jm = np.empty((3, 3))
        for k in range(3):
            dq = np.zeros(3)
            dq[k] = 1e-7
            Jm[:, k] = (residual(q + dq) - r) / 1e-7
        step = np.linalg.solve(Jm, -r)
        q = q + step
        if np.max(np.abs(step)) < 1e-14:
            break
    return np.array([q[0], q[1], q[2], theta - q[2], 0, 0, 0, 0], dtype=float)
