"""Reference integration with scipy's ``solve_ivp``: slow, for validation only.

Here the Bouc-Wen states are ordinary ODE states (Eq. 11 as written) and the
whole model is one right-hand side ``y' = f(t, y)``, y = (X, p_0A[4], p_1A[4]).
The benchmark and the tests compare :func:`~vscreen.model.simulator.simulate`
against this with DOP853 at tight tolerances. Run under ``NUMBA_DISABLE_JIT=1``
the same right-hand side is plain Python.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from vscreen.model import screen as S
from vscreen.model._jit import njit
from vscreen.model.boucwen import bw_rate
from vscreen.model.motor import MOTOR_AUTO, MOTOR_OFF
from vscreen.model.params import ModelParams
from vscreen.model.simulator import CONTROL_MODES, N_DAMPER_STATES, Scenario, _damper_forces

__all__ = ["ode_rhs", "solve_reference"]


@njit
def ode_rhs(P, y, on, mode, dalpha, dy):
    """dy/dt of the full model with the Bouc-Wen states integrated as ODEs."""
    M = np.empty((4, 4))
    qdd = np.empty(4)
    fmr = np.zeros(4)
    falg = np.empty(4)
    flb = np.empty(4)
    fub = np.empty(4)
    X = y[:8]
    if mode != 0:
        # the simulator's damper states: Eq. (11)'s p, then the others' (Spencer's
        # internal displacements, the play's), which Eq. (11) models do not read
        ps = np.zeros(N_DAMPER_STATES)
        ps[:8] = y[8:16]
        _damper_forces(P, X, ps, mode, dalpha, fmr, falg, flb, fub)
    S.eom(P, X, fmr, MOTOR_AUTO if on else MOTOR_OFF, False, M, qdd)
    dy[:4] = y[4:8]
    dy[4:8] = qdd
    for j in range(4):
        if mode == 0:
            dy[8 + j] = 0.0
            dy[12 + j] = 0.0
            continue
        _, v = S.damper_kinematics(P, X, j)
        for k, b in ((8, S.BW_LB), (12, S.BW_UB)):
            dy[k + j] = bw_rate(
                y[k + j], v, P[b + S.BW_ALPHA], P[b + S.BW_BETA], P[b + S.BW_A], P[b + S.BW_N]
            )


def solve_reference(
    params: ModelParams,
    scenario: Scenario,
    t_end: float,
    method: str = "DOP853",
    rtol: float = 1e-10,
    atol: float = 1e-13,
    max_step: float = np.inf,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Integrate the ``full`` scenario with ``solve_ivp`` and sample it at ``params.fs``.

    The run is split at the motor switch times so no step straddles them.

    Returns
    -------
    t [s], y (n, 16), number of right-hand-side evaluations
    """
    if scenario.kind != "full":
        raise ValueError("solve_reference: only the 'full' scenario is supported")
    P = S.pack(params)
    fs = params.fs
    mode = CONTROL_MODES.index(scenario.control)
    t_on = round(scenario.t_rest * fs) / fs
    t_off = t_on + round((scenario.t_startup + scenario.t_nominal) * fs) / fs
    t_all = np.arange(int(round(t_end * fs)) + 1) / fs
    y = np.concatenate([S.static_equilibrium(params), np.zeros(8)])
    out = np.empty((t_all.size, 16))
    nfev = 0
    for t0, t1, on in ((0.0, t_on, False), (t_on, t_off, True), (t_off, t_end, False)):
        if t1 <= t0:
            continue
        sel = (t_all >= t0 - 1e-12) & (t_all <= t1 + 1e-12)

        def f(t, yy, on=on):
            dy = np.empty(16)
            ode_rhs(P, yy, on, mode, scenario.dalpha, dy)
            return dy

        sol = solve_ivp(
            f,
            (t0, t1),
            y,
            method=method,
            rtol=rtol,
            atol=atol,
            t_eval=t_all[sel],
            max_step=max_step,
        )
        if not sol.success:
            raise RuntimeError(f"solve_reference: {sol.message}")
        out[sel] = sol.y.T
        nfev += sol.nfev
        y = sol.y[:, -1]  # t1 is on the output grid, so this is the state at t1
    return t_all, out, nfev
