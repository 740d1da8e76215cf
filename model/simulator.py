"""Compiled simulator of the screen with its motor, MR dampers and controller.

Integrator: classical RK4 with a fixed step of ``1 / (fs * substeps)``
(4 kHz by default) and output at ``fs``. The fixed step bounds the step size,
so no half-cycle of the 19 Hz motion or of a damper loop is ever stepped over,
and motor switch times fall on the grid. The Bouc-Wen states are not
integrated by RK4: at every stage they are moved exactly from the start of the
step along the stage's piston path (:func:`~vscreen.model.boucwen.bw_path`),
which is what keeps the stiff 0 A model (yield displacement ~23 um) cheap and
exact. ``benchmarks/simulate.py`` measures accuracy against DOP853.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from vscreen.model import screen as S
from vscreen.model._jit import njit
from vscreen.model.boucwen import bw_force, bw_path
from vscreen.model.controller import (
    exciter_force,
    semi_active_force,
    virtual_exciter_force,
)
from vscreen.model.dampers import play_advance, play_force, spencer_force, spencer_stage
from vscreen.model.errors import ResourceError, SimulationError, available_memory
from vscreen.model.kinematics import point_acceleration, point_position
from vscreen.model.metrics import half_peak_to_peak, j_tl, semi_major_axis
from vscreen.model.modes import CONTROL_MODES, PASSIVE_MODES, SCENARIO_KINDS
from vscreen.model.motor import MOTOR_OFF, kloss_branch
from vscreen.model.params import ModelParams, ParameterError

__all__ = [
    "CONTROL_MODES",
    "PASSIVE_MODES",
    "SCENARIO_KINDS",
    "RunState",
    "Scenario",
    "SimulationResult",
    "SteadyState",
    "load_kernels",
    "simulate",
    "simulate_chunks",
    "simulate_prescribed",
    "steady_state",
]


N_DAMPER_STATES = 24
"""Damper states of a run: the hysteretic states (Eq. 11's p or Spencer's z) of the 0 A
then the 1 A models in [0:8], Spencer's internal displacements y or the play's outputs u
[m] likewise in [8:16], the play's delayed hysteretic states q in [16:24]."""


@njit
def _copy(src, dst):
    for k in range(src.size):
        dst[k] = src[k]


@njit(inline=True)
def _model_force(P, base, dm, p, y, q, u, v):
    """Force of one damper model (class per P[dm + DM_KIND]) at state (p or z, y, q) [N]."""
    kind = P[dm + S.DM_KIND]
    if kind == 3.0:
        share, gamma, c = P[dm + S.PL_SHARE], P[base + S.BW_GAMMA], P[base + S.BW_C]
        return play_force(p, q, v, share, gamma, c, P[dm + S.DM_FV], P[dm + S.DM_VV])
    if kind == 2.0:
        return spencer_force(
            p,
            y,
            u,
            v,
            P[dm + S.SP_ALPHA],
            P[dm + S.SP_C0],
            P[dm + S.SP_K0],
            P[dm + S.SP_C1],
            P[dm + S.SP_K1],
        )
    f = bw_force(p, v, P[base + S.BW_GAMMA], P[base + S.BW_C])
    if kind == 1.0:
        f -= P[dm + S.DM_FV] * math.tanh(v / P[dm + S.DM_VV])
    return f


@njit
def _damper_forces(P, X, ps, mode, dalpha, fmr, falg, flb, fub):
    """Forces of the four dampers for state X and damper states ps (:data:`N_DAMPER_STATES`)."""
    fe = exciter_force(P[S.M_E], P[S.R_E], X[6] + X[7])
    fax, faz = virtual_exciter_force(X[3], X[2], fe, dalpha, P[S.N_MRX], P[S.N_MRZ])
    for j in range(4):
        falg[j] = fax if j % 2 == 0 else faz
        if mode == 0:
            fmr[j] = 0.0
            flb[j] = math.nan
            fub[j] = math.nan
            continue
        u, v = S.damper_kinematics(P, X, j)
        flb[j] = _model_force(P, S.BW_LB, S.DM_LB, ps[j], ps[8 + j], ps[16 + j], u, v)
        fub[j] = _model_force(P, S.BW_UB, S.DM_UB, ps[4 + j], ps[12 + j], ps[20 + j], u, v)
        if mode == 1:
            fmr[j] = flb[j]
        elif mode == 2:
            fmr[j] = fub[j]
        elif mode == 3:
            fmr[j] = falg[j]
        else:
            fmr[j] = semi_active_force(falg[j], flb[j], fub[j])


@njit
def _bw_stage(P, X, p_n, u_n, v_n, tau, ps, mode, final):
    """Damper states at a stage reached after tau seconds from the step start.

    Eq. (11) states move exactly along the piston path (:func:`bw_path`);
    Spencer's (z, y) by a third-order rule along it at the step's end, more cheaply at an
    intermediate stage (:func:`~vscreen.model.dampers.spencer_stage`). Within a step
    (``final`` False) only the models the dynamics use are moved — 0 A for
    ``0A``, 1 A for ``1A``, both for ``semi``, none for ``active`` — the other's
    force at a stage is never used; at the step's end every state is.
    """
    for j in range(4):
        u, v = S.damper_kinematics(P, X, j)
        for k, base, dm in ((0, S.BW_LB, S.DM_LB), (4, S.BW_UB, S.DM_UB)):
            if not final and not (mode == 4 or mode == (1 if k == 0 else 2)):
                ps[k + j] = p_n[k + j]
                ps[8 + k + j] = p_n[8 + k + j]
                continue
            if P[dm + S.DM_KIND] == 2.0:
                ps[k + j], ps[8 + k + j] = spencer_stage(
                    p_n[k + j],
                    p_n[8 + k + j],
                    u_n[j],
                    u,
                    v_n[j],
                    v,
                    tau,
                    P[dm + S.SP_ALPHA],
                    P[dm + S.SP_C0],
                    P[dm + S.SP_K0],
                    P[dm + S.SP_C1],
                    P[dm + S.SP_GAMMA],
                    P[dm + S.SP_BETA],
                    P[dm + S.SP_A],
                    P[dm + S.SP_N],
                    final,
                )
                continue
            a, b = P[base + S.BW_ALPHA], P[base + S.BW_BETA]
            A, n = P[base + S.BW_A], P[base + S.BW_N]
            ps[k + j] = bw_path(p_n[k + j], u_n[j], u, v_n[j], v, tau, a, b, A, n)
            if P[dm + S.DM_KIND] == 3.0:
                ps[16 + k + j], ps[8 + k + j] = play_advance(
                    p_n[16 + k + j], p_n[8 + k + j], u_n[j], u, v_n[j], v, tau,
                    P[dm + S.PL_HALF], a, b, A, n,
                )  # fmt: skip
            else:
                # the play's q, unused by the other classes, is left as it is
                ps[8 + k + j] = p_n[8 + k + j]


@njit(inline=True)
def _deriv(
    P, X, p_n, u_n, v_n, tau, mode, dalpha, motor, prescribed, ps, fmr, falg, flb, fub, M, qdd, dX
):
    if mode != 0:
        if tau == 0.0:
            _copy(p_n, ps)
        else:
            _bw_stage(P, X, p_n, u_n, v_n, tau, ps, mode, False)
        _damper_forces(P, X, ps, mode, dalpha, fmr, falg, flb, fub)
    mk, mm = S.eom(P, X, fmr, motor, prescribed, M, qdd)
    for k in range(4):
        dX[k] = X[4 + k]
        dX[4 + k] = qdd[k]
    return mk, mm


def _work():
    """Work arrays of :func:`_rk4`: stage state, the four stage slopes (4, 8), stage
    damper states, piston displacement and velocity at the step start, damper forces
    (actual, desired, 0 A, 1 A), accelerations, a scratch slope."""
    return (
        np.zeros(8),
        np.zeros((4, 8)),
        np.zeros(N_DAMPER_STATES),
        np.zeros(4),
        np.zeros(4),
        np.zeros(4),
        np.zeros(4),
        np.zeros(4),
        np.zeros(4),
        np.zeros(4),
        np.zeros(8),
    )


@njit(inline=True)
def _rk4(P, X, p, h, mode, dalpha, motor, prescribed, W, M):
    """One RK4 step of X and the exact Bouc-Wen update of p, in place.

    W is a tuple of work arrays (see :func:`_work`); on return W[1][0] holds the
    slope at the step start. Returns the motor torques there.
    """
    Xs, K, ps, u_n, v_n, fmr, falg, flb, fub, qdd, _ = W
    if mode != 0:
        for j in range(4):
            u_n[j], v_n[j] = S.damper_kinematics(P, X, j)
    mk = mm = 0.0
    for s in range(4):
        c = 0.0 if s == 0 else (0.5 if s < 3 else 1.0)
        for k in range(8):
            Xs[k] = X[k] if s == 0 else X[k] + c * h * K[s - 1, k]
        a, b = _deriv(
            P,
            Xs,
            p,
            u_n,
            v_n,
            c * h,
            mode,
            dalpha,
            motor,
            prescribed,
            ps,
            fmr,
            falg,
            flb,
            fub,
            M,
            qdd,
            K[s],
        )
        if s == 0:
            mk, mm = a, b
    for k in range(8):
        X[k] += h * (K[0, k] + 2.0 * K[1, k] + 2.0 * K[2, k] + K[3, k]) / 6.0
    if mode != 0:
        _bw_stage(P, X, p, u_n, v_n, h, ps, mode, True)
        _copy(ps, p)
    return mk, mm


@njit
def _redo_split(P, X, p, h, mode, dalpha, branch, W, M, Xb, pb, g0, g1):
    """Redo a step from (Xb, pb) in two parts split where the speed crosses the threshold."""
    frac = min(max(g0 / (g0 - g1), 0.0), 1.0)
    _copy(Xb, X)
    _copy(pb, p)
    _rk4(P, X, p, frac * h, mode, dalpha, branch, False, W, M)
    _rk4(P, X, p, (1.0 - frac) * h, mode, dalpha, 3 - branch, False, W, M)


@njit(inline=True)
def _step(P, X, p, h, mode, dalpha, on, prescribed, W, M, Xb, pb, dX0):
    """Advance one step; with the motor on, stop at the branch switch of Eq. (1).

    The Kloss branch is held fixed within a step, so the right-hand side is
    smooth there; if the speed crosses the threshold, the step is redone in
    two parts split at the (linearly located) crossing (:func:`_redo_split`,
    kept out of line: it runs once per start-up). Leaves the slope at the step
    start in ``dX0`` and returns the motor torques there.
    """
    motor = MOTOR_OFF
    near = False
    w_th = P[S.W_TH]
    g0 = P[S.P_E] * (X[6] + X[7]) - w_th
    if on and not prescribed:
        motor = kloss_branch(g0 + w_th, w_th)
        near = abs(g0) <= 1.0  # rad/s: no single step moves the motor speed farther
        if near:
            _copy(X, Xb)
            _copy(p, pb)
    mk, mm = _rk4(P, X, p, h, mode, dalpha, motor, prescribed, W, M)
    for k in range(8):
        dX0[k] = W[1][0, k]
    if near:
        g1 = P[S.P_E] * (X[6] + X[7]) - w_th
        if kloss_branch(g1 + w_th, w_th) != motor:
            _redo_split(P, X, p, h, mode, dalpha, motor, W, M, Xb, pb, g0, g1)
    return mk, mm


@njit(nrt=False)
def _run(
    P,
    X,
    p,
    W,
    M,
    Xb,
    pb,
    dX,
    st,
    i_base,
    final,
    n_out,
    n_sub,
    dt_out,
    i_on,
    i_off,
    mode,
    dalpha,
    prescribed,
    stop_at_rest,
    w_stop,
    v_settle,
    n_hold,
    o_x,
    o_qdd,
    o_mot,
    o_f,
    o_pis,
    o_p,
):
    """Integrate from state X and damper states p (both advanced in place) and record
    n_out samples, the run's samples i_base on; returns the samples written (fewer
    when the run stops at rest). ``st`` carries (exciter stop index or -1, samples
    at rest so far) from one chunk to the next; ``final``: the run ends with this
    chunk.

    One compiled specialisation serves every damper mode and drive type (runtime
    values, not compile-time literals: a specialisation each cost ~45 s of
    compiling for no measurable speed). Compiled without reference counting
    (``nrt=False``; nothing is allocated inside, W, M, Xb, pb and dX are work
    arrays from :func:`_work`): the atomic increments numba otherwise emits for
    every array handed to a helper took 60 % of the run time. The accelerations
    and torques recorded at a sample are the first RK4 stage of the step that
    leaves it, so they cost no extra evaluation.
    """
    h = dt_out / n_sub
    fmr, falg, flb, fub = W[5], W[6], W[7], W[8]
    if i_base == 0:
        # Spencer's internal displacement y starts at the piston's: no k0 (x - y) pre-load;
        # so does the play's output
        for j in range(4):
            u0, _ = S.damper_kinematics(P, X, j)
            p[8 + j] = u0
            p[12 + j] = u0
    i_stop = st[0]
    quiet = st[1]
    n_done = n_out
    for i in range(n_out):
        gi = i_base + i
        on = i_on <= gi < i_off
        for k in range(8):
            o_x[i, k] = X[k]
        for k in range(N_DAMPER_STATES):
            o_p[i, k] = p[k]
        if mode != 0:  # without dampers the force arrays stay NaN
            _damper_forces(P, X, p, mode, dalpha, fmr, falg, flb, fub)
            for j in range(4):
                o_f[i, j, 0] = fmr[j]
                o_f[i, j, 1] = falg[j]
                o_f[i, j, 2] = flb[j]
                o_f[i, j, 3] = fub[j]
                u, v = S.damper_kinematics(P, X, j)
                o_pis[i, j, 0] = u
                o_pis[i, j, 1] = v
        if stop_at_rest and gi >= i_off:
            if i_stop < 0 and abs(X[6] + X[7]) < w_stop:
                i_stop = gi
            if i_stop >= 0:
                quiet = quiet + 1 if math.hypot(X[4], X[5]) < v_settle else 0
                if quiet >= n_hold:
                    n_done = i + 1
        if i == n_done - 1 and (final or n_done < n_out):
            # the run's last sample: its slope needs one evaluation of its own
            motor = MOTOR_OFF
            if on and not prescribed:
                motor = kloss_branch(P[S.P_E] * (X[6] + X[7]), P[S.W_TH])
            mk, mm = _deriv(
                P,
                X,
                p,
                p,
                p,
                0.0,
                mode,
                dalpha,
                motor,
                prescribed,
                pb,
                fmr,
                falg,
                flb,
                fub,
                M,
                W[9],
                dX,
            )
        else:
            for sub in range(n_sub):
                mks, mms = _step(P, X, p, h, mode, dalpha, on, prescribed, W, M, Xb, pb, W[10])
                if sub == 0:
                    mk, mm = mks, mms
                    _copy(W[10], dX)
        for k in range(4):
            o_qdd[i, k] = dX[4 + k]
        o_mot[i, 0] = mk
        o_mot[i, 1] = mm
        if i == n_done - 1:
            break
    st[0] = i_stop
    st[1] = quiet
    return n_done


@dataclass(frozen=True)
class Scenario:
    """What to simulate. Times in seconds.

    ``full``: rest ``t_rest``, motor on, start-up ``t_startup``, nominal
    ``t_nominal``, switch-off, run-down until the exciter stops and the riddle
    settles (at most ``t_rundown_max`` after switch-off). ``nominal``: starts
    in steady state (a start-up of ``t_preroll`` is simulated and discarded)
    and lasts ``t_nominal`` with the motor on. ``full`` with ``running``: the
    motor was switched on ``t_preroll`` before the first sample (that start-up
    simulated and discarded, as for ``nominal``), so the run begins in its
    nominal phase: a log begun after the start-up.
    """

    kind: str = "full"
    control: str = "none"
    dalpha: float = 0.0
    """Controller phase shift Delta alpha_alg of Eq. (12) [rad]."""
    t_rest: float = 0.5
    t_startup: float = 1.5
    t_nominal: float = 20.0
    t_rundown_max: float = 30.0
    t_preroll: float = 3.0
    running: bool = False
    """``full`` only: the motor on since ``t_preroll`` before the first sample."""
    w_stop: float = 2 * math.pi * 0.1
    """Exciter standstill: |alpha_dot_e + phi_dot_s| below this [rad/s]."""
    v_settle: float = 1e-4
    """Riddle settled: speed of its centre of mass below this [m/s] ..."""
    t_hold: float = 0.2
    """... continuously for this long [s]."""

    @property
    def nominal_end(self) -> float:
        """End of the nominal phase [s] from the first sample (switch-off for ``full``)."""
        if self.kind == "full":
            return self.t_rest + self.t_startup + self.t_nominal
        return self.t_nominal

    @classmethod
    def switched(cls, t_on: float, t_off: float, t_end: float, **kw) -> Scenario:
        """The ``full`` scenario with the motor switched at given times, to ``t_end`` [s].

        For replaying a measured run: rest until ``t_on``, motor on until ``t_off``
        (no separate start-up allowance), run-down to at least ``t_end``. A
        negative ``t_on`` is a switch-on before the first sample (``running``):
        the run begins with the motor on for ``-t_on`` seconds.
        """
        t_rest = max(t_on, 0.0)
        if t_on < 0:
            kw |= {"running": True, "t_preroll": -t_on}
        return cls(
            t_rest=t_rest,
            t_startup=0.0,
            t_nominal=t_off - t_rest,
            t_rundown_max=t_end - t_off + 0.5,
            **kw,
        )

    def __post_init__(self):
        if self.kind not in SCENARIO_KINDS:
            raise ParameterError(
                f"scenario: expected one of {', '.join(SCENARIO_KINDS)}, got {self.kind!r}"
            )
        if self.control not in CONTROL_MODES:
            raise ParameterError(
                f"control: expected one of {', '.join(CONTROL_MODES)}, got {self.control!r}"
            )
        for name in ("t_rest", "t_startup", "t_nominal", "t_rundown_max", "t_preroll"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"{name}: must be a finite time >= 0 s, got {v!r}")
        if not math.isfinite(self.dalpha):
            raise ParameterError(f"dalpha: must be finite, got {self.dalpha!r}")
        if self.running and (self.kind != "full" or self.t_rest > 0):
            raise ParameterError("running: only for a full scenario with t_rest = 0")


@dataclass(frozen=True)
class RunState:
    """A run's state at one of its samples, to resume it from there
    (:meth:`SimulationResult.state_at`)."""

    i: int
    """Sample index in the run (time i / fs [s])."""
    X: np.ndarray
    """States (x_s, z_s, phi_s, alpha_e, rates) [m, rad, m/s, rad/s], shape (8,)."""
    p: np.ndarray
    """Damper states (:data:`N_DAMPER_STATES`), shape (24,)."""
    rest: np.ndarray | None = None
    """The static equilibrium of the model the state comes from, shape (8,), for
    a caller that carries the state over to other parameters (or None)."""


@dataclass(frozen=True)
class SimulationResult:
    """Sampled output of :func:`simulate`, SI units.

    Attributes
    ----------
    t : time [s], from 0 at the first sample
    X : states (x_s, z_s, phi_s, alpha_e, rates) [m, rad, m/s, rad/s], shape (n, 8)
    qdd : generalised accelerations [m/s^2, rad/s^2], shape (n, 4)
    motor_torque : (electromagnetic, net) motor torque [N m], shape (n, 2)
    damper_force : per damper (DAMPER_NAMES) the actual F_mr, desired F_alg, and
        the 0 A and 1 A bounds [N], shape (n, 4, 4); bounds NaN without dampers
    piston : piston displacement [m] and velocity [m/s] per damper, shape (n, 4, 2)
    p_bw : hysteretic states (Eq. 11 p or Spencer z), 0 A then 1 A models, shape (n, 8)
    t_on, t_off : motor switch-on and switch-off times [s] (None when not in the run)
    t_stop : exciter standstill time [s] or None
    damper_states : every damper state (:data:`N_DAMPER_STATES`), shape (n, 24):
        what :meth:`state_at` needs to resume the run
    """

    t: np.ndarray
    X: np.ndarray
    qdd: np.ndarray
    motor_torque: np.ndarray
    damper_force: np.ndarray
    piston: np.ndarray
    p_bw: np.ndarray
    params: ModelParams
    scenario: Scenario
    t_on: float | None
    t_off: float | None
    t_stop: float | None
    warnings: tuple[str, ...] = field(default=())
    damper_states: np.ndarray | None = None

    def state_at(self, t: float) -> RunState:
        """The run's state at its sample nearest ``t`` [s], to resume it from there
        (:func:`simulate`'s ``start``)."""
        fs = self.params.fs
        i = min(max(int(round(t * fs)) - int(round(self.t[0] * fs)), 0), self.t.size - 1)
        return RunState(
            i=int(round(self.t[i] * fs)),
            X=self.X[i].copy(),
            p=self.damper_states[i].copy(),
        )

    @property
    def exciter_speed(self) -> np.ndarray:
        """Absolute exciter speed alpha_dot_e + phi_dot_s [rad/s]."""
        return self.X[:, 6] + self.X[:, 7]

    @property
    def motor_speed(self) -> np.ndarray:
        """Motor shaft speed alpha_dot_m = p_e (alpha_dot_e + phi_dot_s) [rad/s]."""
        return self.params.motor.p_e * self.exciter_speed

    def point_position(self, l: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Absolute position of riddle point (l, h) [m], Eq. (9) convention."""
        return point_position(l, h, self.X[:, 0], self.X[:, 1], self.X[:, 2])

    def point_acceleration(self, l: float, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Acceleration (horizontal, vertical) of riddle point (l, h) by Eq. (9) [m/s^2]."""
        return point_acceleration(
            l, h, self.qdd[:, 0], self.qdd[:, 1], self.X[:, 2], self.X[:, 6], self.qdd[:, 2]
        )

    def window(self, t0: float, t1: float) -> slice:
        """Sample slice of [t0, t1) [s] (also of a part that does not start at t = 0)."""
        fs = self.params.fs
        start = float(self.t[0]) if self.t.size else 0.0
        i0, i1 = int(round((t0 - start) * fs)), int(round((t1 - start) * fs))
        return slice(max(i0, 0), min(max(i1, 0), self.t.size))


_DOUBLES_PER_SAMPLE = 8 + 4 + 2 + 16 + 8 + N_DAMPER_STATES  # the arrays of _allocate, per sample


def _allocate(n):
    need = n * _DOUBLES_PER_SAMPLE * 8.0
    free = available_memory()
    if need > 0.5 * free:
        raise ResourceError(
            f"the simulation would hold {n:,} samples ({need / 1e9:.3g} GB), more than half "
            f"of the {free / 1e9:.3g} GB of free memory; shorten the scenario (t_nominal) or "
            "lower fs"
        )
    return (
        np.empty((n, 8)),
        np.empty((n, 4)),
        np.empty((n, 2)),
        np.full((n, 4, 4), np.nan),
        np.full((n, 4, 2), np.nan),
        np.empty((n, N_DAMPER_STATES)),
    )


def _chunks(
    P, X0, n, n_sub, dt, i_on, i_off, mode, dalpha, prescribed, stop, sc, chunk, start=None
):
    """Integrate n samples (fewer if the run stops at rest), ``chunk`` at a time,
    from the initial state X0 or from ``start`` (a :class:`RunState`).

    Yields (index of the chunk's first sample, its arrays, exciter stop index or
    -1 so far, whether it is the last). The arrays are reused from one chunk to
    the next: copy what you keep.
    """
    n_hold = max(int(round(sc.t_hold / dt)), 1)
    X, p, i_base = X0.copy(), np.zeros(N_DAMPER_STATES), 0
    if start is not None:
        X, p, i_base = start.X.copy(), start.p.copy(), start.i
    work = (_work(), np.empty((4, 4)), np.empty(8), np.empty(N_DAMPER_STATES), np.empty(8))
    st = np.array([-1, 0], dtype=np.int64)  # exciter stop index, samples at rest so far
    out = _allocate(min(chunk, max(n - i_base, 1)))
    while i_base < n:
        m = min(chunk, n - i_base)
        if m < out[0].shape[0]:
            out = tuple(a[:m] for a in out)
        final = i_base + m == n
        n_done = _run(
            P, X, p, *work, st, i_base, final, m, n_sub, dt, i_on, i_off, mode, dalpha,
            prescribed, stop, sc.w_stop, sc.v_settle, n_hold, *out,
        )  # fmt: skip
        states = out[0][:n_done]
        if not np.isfinite(states).all():
            k = i_base + int(np.argmax(~np.isfinite(states).all(axis=1)))
            raise SimulationError(
                f"the simulation diverged at t = {k * dt:.4g} s (a state became infinite or "
                "NaN): the parameters make the model too stiff for the step; check the "
                "masses, stiffnesses and damping, or raise numerics.substeps"
            )
        last = final or n_done < m
        yield i_base, tuple(a[:n_done] for a in out), int(st[0]), last
        if last:
            return
        i_base += m


def _integrate(
    P, X0, n, n_sub, dt, i_on, i_off, mode, dalpha, prescribed, stop, sc: Scenario, start=None
):
    """The whole run (from ``start`` on) in memory: (arrays, exciter stop index or -1)."""
    ((_, arrays, i_stop, _),) = _chunks(
        P, X0, n, n_sub, dt, i_on, i_off, mode, dalpha, prescribed, stop, sc, max(n, 1), start
    )
    return arrays, i_stop


COMPILE_S = 15
"""What compiling the simulator takes the first time on a machine [s], about
(12 s measured on two cores; ``benchmarks/e2e.py``)."""


def load_kernels(notify=None, after_s: float = 1.0) -> float:
    """Make the compiled simulator ready; returns the seconds it took.

    numba compiles the kernel on its first use and caches it on disk
    (``__pycache__`` beside the sources, or ``NUMBA_CACHE_DIR``): about
    :data:`COMPILE_S` seconds once, then a fraction of a second to load. A
    two-sample simulation does it here, so that a caller can say so:
    ``notify()`` is called from a timer thread if it is still at work after
    ``after_s`` seconds, i.e. when it compiles rather than loads.
    """
    t0 = time.perf_counter()
    timer = threading.Timer(after_s, notify) if notify else None
    if timer:
        timer.daemon = True
        timer.start()
    try:
        simulate(ModelParams(), Scenario(kind="nominal", t_nominal=0.002, t_preroll=0.002))
    finally:
        if timer:
            timer.cancel()
    return time.perf_counter() - t0


def _plan(params: ModelParams, sc: Scenario, start: RunState | None = None):
    """What :func:`simulate` integrates: the packed parameters, the initial state
    (after the pre-roll of a ``nominal`` scenario; ``start``'s when resumed, with
    neither the static equilibrium nor the pre-roll computed), the sample count,
    the motor's switch indices, and the warnings so far."""
    P = S.pack(params)
    fs = params.fs
    dt = 1.0 / fs
    n_sub = int(params.numerics.substeps)
    mode = CONTROL_MODES.index(sc.control)
    X0 = S.static_equilibrium(params) if start is None else start.X
    warnings: list[str] = []
    if (sc.kind == "nominal" or sc.running) and start is None:
        n_pre = int(round(sc.t_preroll * fs)) + 1
        (xs, *_), _ = _integrate(
            P, X0, n_pre, n_sub, dt, 0, n_pre + 1, mode, sc.dalpha, False, False, sc
        )
        X0 = xs[-1].copy()
        X0[3] = math.remainder(X0[3], 2 * math.pi)
        # mean speeds over the last two quarter seconds, from the exciter angle: the
        # speed ripples within each turn (the unbalanced mass's weight), by more
        # than a settled start-up still drifts
        h = max(int(round(0.25 * fs)), 1)
        turn = xs[:, 2] + xs[:, 3]
        drift = 0.0
        if turn.size > 2 * h:
            late, early = turn[-1] - turn[-1 - h], turn[-1 - h] - turn[-1 - 2 * h]
            drift = (late - early) / max(abs(late), 1e-12) * fs / h
        if abs(drift) > 1e-3:
            warnings.append(
                f"{sc.kind} scenario: exciter speed still drifting {drift:.2%} per "
                f"second after a {sc.t_preroll:g} s pre-roll; raise t_preroll"
            )
    if sc.kind == "nominal":
        n = int(round(sc.t_nominal * fs)) + 1
        i_on, i_off, stop = 0, n + 1, False
    else:
        i_on = int(round(sc.t_rest * fs))
        i_off = i_on + int(round((sc.t_startup + sc.t_nominal) * fs))
        n = i_off + int(round(sc.t_rundown_max * fs)) + 1
        stop = True
    return (P, X0, n, n_sub, dt, i_on, i_off, mode, sc.dalpha, False, stop, sc), warnings


def _result(params, sc, arrays, i_base, i_on, i_off, i_stop, warnings) -> SimulationResult:
    x, qdd, mot, f, pis, p = arrays
    dt = 1.0 / params.fs
    full = sc.kind == "full"
    return SimulationResult(
        t=(i_base + np.arange(x.shape[0])) * dt,
        X=x,
        qdd=qdd,
        motor_torque=mot,
        damper_force=f,
        piston=pis,
        p_bw=p[:, :8],
        damper_states=p,
        params=params,
        scenario=sc,
        t_on=i_on * dt - (sc.t_preroll if sc.running else 0.0) if full else None,
        t_off=i_off * dt if full else None,
        t_stop=i_stop * dt if full and i_stop >= 0 else None,
        warnings=tuple(warnings),
    )


def _rundown_warning(sc: Scenario, i_stop: int) -> list[str]:
    if sc.kind == "full" and i_stop < 0:
        return [f"run-down: exciter did not stop within {sc.t_rundown_max:g} s of switch-off"]
    return []


def simulate(
    params: ModelParams | None = None,
    scenario: Scenario | None = None,
    start: RunState | None = None,
) -> SimulationResult:
    """Simulate a scenario from the static equilibrium (Sec. 3.3, 4.1, 4.4).

    Parameters
    ----------
    params : model parameters; Table 1 when None
    scenario : what to run; the paper's 28-s start-up/nominal/run-down when None
    start : resume the scenario from this state, at its sample, instead of
        from its beginning (a state of another run, or of this one with other
        parameters, as :meth:`SimulationResult.state_at` gives it); the
        result's samples begin there. An exciter at rest before ``start`` is
        not seen by the run-down's stop test.

    Returns
    -------
    SimulationResult sampled at ``params.fs``.
    """
    params = params or ModelParams()
    sc = scenario or Scenario()
    args, warnings = _plan(params, sc, start)
    if start is not None and not 0 <= start.i < args[2]:
        raise ParameterError(f"start: sample {start.i} is outside the scenario's {args[2]} samples")
    arrays, i_stop = _integrate(*args, start)
    i_on, i_off = args[5], args[6]
    i_base = 0 if start is None else start.i
    return _result(
        params, sc, arrays, i_base, i_on, i_off, i_stop, warnings + _rundown_warning(sc, i_stop)
    )


def simulate_chunks(
    params: ModelParams | None = None, scenario: Scenario | None = None, chunk_s: float = 60.0
):
    """:func:`simulate`, delivered ``chunk_s`` seconds at a time, for runs too long to
    hold: memory stays that of one chunk (about 0.45 MB per second of chunk at 1 kHz).

    Yields :class:`SimulationResult` parts in order, their ``t`` continuing from
    the previous part's; a run that stops at rest ends early. The exciter's stop
    time and the run-down warning are known only in the last part. The parts'
    arrays are reused: copy what you keep past the next iteration. Identical,
    sample for sample, to :func:`simulate`.
    """
    params = params or ModelParams()
    sc = scenario or Scenario()
    args, warnings = _plan(params, sc)
    chunk = max(int(round(chunk_s * params.fs)), 1)
    i_on, i_off = args[5], args[6]
    for i_base, arrays, i_stop, last in _chunks(*args, chunk):
        w = warnings + _rundown_warning(sc, i_stop) if last else warnings
        yield _result(params, sc, arrays, i_base, i_on, i_off, i_stop if last else -1, w)


def simulate_prescribed(
    params: ModelParams,
    exciter_hz: float,
    duration: float,
    control: str = "none",
    P: np.ndarray | None = None,
    start: RunState | None = None,
) -> SimulationResult:
    """Riddle response with the exciter held at a constant speed (Sec. 3.4).

    Starts from the static equilibrium with the exciter already at speed, or
    continues from ``start`` (the last state of an earlier call at the same
    speed: ``result.state_at(result.t[-1])``) for ``duration`` more seconds.
    """
    P = S.pack(params) if P is None else P
    fs = params.fs
    X0 = S.static_equilibrium(params)
    X0[7] = 2 * math.pi * exciter_hz
    i0 = 0 if start is None else start.i
    n = i0 + int(round(duration * fs)) + 1
    sc = Scenario(kind="nominal", control=control, t_nominal=duration)
    arrays, _ = _integrate(
        P,
        X0,
        n,
        int(params.numerics.substeps),
        1.0 / fs,
        0,
        n + 1,
        CONTROL_MODES.index(control),
        0.0,
        True,
        False,
        sc,
        start,
    )
    return _result(params, sc, arrays, i0, 0, n + 1, -1, [])


@dataclass(frozen=True)
class SteadyState:
    """Nominal-phase steady state of a run (the ``--json`` record of ``vscreen simulate``).

    Amplitudes are half peak-to-peak of x_s, z_s and phi_s; the acceleration
    amplitude is the semi-major axis of the acceleration trajectory at the
    averaged sensor location (l_a, h_a) of Table 1.
    """

    t_window: tuple[float, float]
    exciter_frequency_hz: float
    amplitude_x_mm: float
    amplitude_z_mm: float
    amplitude_phi_deg: float
    acceleration_amplitude_ms2: float
    acceleration_amplitude_x_ms2: float
    acceleration_amplitude_z_ms2: float
    j_tl: float
    run_down_s: float | None


def steady_state(result: SimulationResult, window: float = 5.0) -> SteadyState:
    """Summarise the last ``window`` seconds (at most half) of the nominal phase."""
    sc = result.scenario
    t_end = result.t_off if result.t_off is not None else float(result.t[-1])
    w = min(window, 0.5 * sc.t_nominal)
    sl = result.window(t_end - w, t_end)
    if sl.stop - sl.start < 10:
        raise ParameterError(
            "nominal phase too short to summarise (at least 0.02 s, better several seconds)"
        )
    p = result.params
    f0 = float(np.mean(result.exciter_speed[sl])) / (2 * math.pi)
    ax, az = result.point_acceleration(p.l_a, p.h_a)
    x, z = result.X[sl, 0], result.X[sl, 1]
    run_down = None
    if result.t_stop is not None and result.t_off is not None:
        run_down = result.t_stop - result.t_off
    return SteadyState(
        t_window=(float(result.t[sl.start]), float(result.t[sl.stop - 1])),
        exciter_frequency_hz=f0,
        amplitude_x_mm=1e3 * half_peak_to_peak(x),
        amplitude_z_mm=1e3 * half_peak_to_peak(z),
        amplitude_phi_deg=math.degrees(half_peak_to_peak(result.X[sl, 2])),
        acceleration_amplitude_ms2=semi_major_axis(ax[sl], az[sl]),
        acceleration_amplitude_x_ms2=half_peak_to_peak(ax[sl]),
        acceleration_amplitude_z_ms2=half_peak_to_peak(az[sl]),
        j_tl=j_tl(x, z, p.fs, f0),
        run_down_s=run_down,
    )
