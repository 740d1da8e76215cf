"""Steady-state frequency response of the riddle (Sec. 3.4, Fig. 12)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vscreen.model import screen as S
from vscreen.model.modes import PASSIVE_MODES
from vscreen.model.params import ModelParams
from vscreen.model.records import JsonRecord
from vscreen.model.simulator import (
    Scenario,
    SteadyState,
    simulate,
    simulate_prescribed,
    steady_state,
)

__all__ = [
    "FrequencyResponse",
    "LinearMode",
    "default_frequencies",
    "frequency_response",
    "linear_model",
    "linear_modes",
    "natural_frequencies",
    "nominal_point",
]


@dataclass(frozen=True)
class FrequencyResponse:
    """RMS amplitudes of x_s, z_s, phi_s over exciter frequency, and normalised ones.

    Attributes
    ----------
    frequency_hz : exciter frequencies [Hz]
    rms : RMS of x_s [m], z_s [m], phi_s [rad] over five steady cycles, shape (3, n)
    rms_nominal : the same at ``f_nominal`` (A_n of Sec. 3.4)
    f_nominal : normalising frequency [Hz]
    resonance_hz : peak frequency of each curve, parabola-refined [Hz]
    """

    frequency_hz: np.ndarray
    rms: np.ndarray
    rms_nominal: np.ndarray
    f_nominal: float
    resonance_hz: dict[str, float]

    @property
    def normalised(self) -> np.ndarray:
        """A / A_n per degree of freedom (Fig. 12) [-], shape (3, n)."""
        return self.rms / self.rms_nominal[:, None]


def nominal_point(params: ModelParams | None = None) -> SteadyState:
    """The screen in nominal operation with no dampers: the exciter at the speed where the
    motor's torque (Eq. 1) meets its load, and the riddle's amplitudes there (the
    paper's 19.2 Hz and 1.8 mm for its screen; Table 1's model runs at 19.37 Hz).

    A 4-s nominal run from steady state (:class:`~vscreen.model.simulator.Scenario`),
    summarised over its last 2 s: tens of milliseconds once the simulator is compiled.
    """
    res = simulate(params or ModelParams(), Scenario(kind="nominal", control="none", t_nominal=4.0))
    return steady_state(res, window=2.0)


def default_frequencies(
    params: ModelParams | None = None, f_nominal: float | None = None
) -> np.ndarray:
    """Grid of Fig. 12 for a screen [Hz]: 0.05 Hz over its resonances (from 0.75 of its
    lowest to 1.25 of its highest natural frequency, :func:`natural_frequencies`: 2.85 to
    6.6 Hz for Table 1's), 0.25 Hz below, 0.5 Hz above to 25 Hz or 1.3 times the
    nominal frequency ``f_nominal``, whichever is higher."""
    fn = natural_frequencies(params)
    lo = max(math.floor(0.75 * fn[0] / 0.05) * 0.05, 0.5)
    hi = math.ceil(1.25 * fn[-1] / 0.05) * 0.05
    top = math.ceil(max(25.0, 1.3 * (f_nominal or 0.0)) / 0.5) * 0.5
    return np.unique(
        np.concatenate(
            [
                np.arange(min(1.0, lo), lo, 0.25),
                np.arange(lo, hi + 0.01, 0.05),
                np.arange(math.floor(hi / 0.5) * 0.5 + 0.5, top + 0.01, 0.5),
            ]
        ).round(4)
    )


def _peak(f: np.ndarray, a: np.ndarray) -> float:
    i = int(np.argmax(a))
    if 0 < i < a.size - 1 and f[i + 1] - f[i] == f[i] - f[i - 1]:
        den = a[i - 1] - 2 * a[i] + a[i + 1]
        if den != 0:
            return float(f[i] + 0.5 * (a[i - 1] - a[i + 1]) / den * (f[i + 1] - f[i]))
    return float(f[i])


SETTLE_TOL = 2e-5
"""Relative change of every RMS between two consecutive windows of ``n_cycles``
that ends the settling of a frequency response's point [-]."""


def _steady_rms(params, fk, n_cycles, t_settle, control, P, tol) -> np.ndarray:
    """RMS of x_s, z_s, phi_s over ``n_cycles`` cycles of the steady response at
    ``fk`` [Hz], from the static equilibrium: windows of ``n_cycles`` are
    simulated one after the other until the RMS changes by less than ``tol``
    (relative) from one window to the next, or ``t_settle`` [s] has passed."""
    fs = params.fs
    n_keep = int(round(n_cycles * fs / fk))
    state, prev, t = None, None, 0.0
    while True:
        res = simulate_prescribed(params, fk, n_keep / fs, control, P=P, start=state)
        tail = res.X[-n_keep:, :3]
        rms = np.sqrt(np.mean((tail - tail.mean(axis=0)) ** 2, axis=0))
        t += n_keep / fs
        # settled once the change between windows, a fraction of the transient
        # left, is under tol; 1 s at least, so a slow mode shows in the change
        if t >= t_settle or (
            t >= 1.0 and prev is not None and np.all(np.abs(rms - prev) <= tol * rms)
        ):
            return rms
        prev, state = rms, res.state_at(float(res.t[-1]))


def frequency_response(
    params: ModelParams | None = None,
    frequencies=None,
    f_nominal: float | None = None,
    n_cycles: int = 5,
    t_settle: float = 8.0,
    control: str = "none",
    progress=None,
    tol: float = SETTLE_TOL,
) -> FrequencyResponse:
    """Steady-state response to the exciter held at constant speeds (Sec. 3.4).

    Each point: the exciter at a constant speed from the static equilibrium,
    until the transient has died out, then the RMS over ``n_cycles`` cycles, as
    in the paper. Settled means the RMS over consecutive windows of ``n_cycles``
    changes by less than ``tol``, within at most ``t_settle`` seconds (the
    undamped screen's pitch mode, damped only ~3 %, needs about that; with
    dampers on, a second or two).

    Parameters
    ----------
    frequencies : exciter frequencies [Hz]; :func:`default_frequencies` when None
    f_nominal : frequency whose amplitude normalises the curves (A_n) [Hz]; when None
        the screen's own nominal speed, :func:`nominal_point` (the paper's 19.2 Hz
        is its screen's)
    t_settle : the longest settling per point [s]
    control : damper mode, 'none', '0A' or '1A'
    progress : optional callable(done, total)
    tol : relative RMS change between windows that ends a point's settling [-]
    """
    params = params or ModelParams()
    if control not in PASSIVE_MODES:
        raise ValueError(f"frequency_response: control must be one of {', '.join(PASSIVE_MODES)}")
    if f_nominal is None:
        f_nominal = nominal_point(params).exciter_frequency_hz
    if frequencies is None:
        frequencies = default_frequencies(params, f_nominal)
    f = np.asarray(frequencies, float)
    if f.size == 0 or np.any(~np.isfinite(f)) or np.any(f <= 0):
        raise ValueError("frequency_response: frequencies must be finite and > 0 Hz")
    P = S.pack(params)
    allf = np.append(f, f_nominal)
    rms = np.empty((3, allf.size))
    for k, fk in enumerate(allf):
        rms[:, k] = _steady_rms(params, fk, n_cycles, t_settle, control, P, tol)
        if progress is not None:
            progress(k + 1, allf.size)
    curves = rms[:, :-1]
    names = ("x", "z", "phi")
    return FrequencyResponse(
        frequency_hz=f,
        rms=curves,
        rms_nominal=rms[:, -1],
        f_nominal=f_nominal,
        resonance_hz={n: _peak(f, curves[i]) for i, n in enumerate(names)},
    )


def _reduced_dynamics(params: ModelParams):
    """Mass, stiffness and damping matrices of (x_s, z_s, phi_s) about the static equilibrium.

    Linearisation of Eq. (4)-(7) with the exciter's absolute angle theta held
    (S maps (x_s, z_s, phi_s) to q with alpha_e = theta - phi_s, M_r = S^T M S),
    K and C by central differences of the generalised force S^T Q in the
    displacements and the rates. Coulomb friction (f_phi_s) has no
    linearisation at rest and is left out; dampers are off.
    """
    P = S.pack(params)
    P[S.F_PHI] = 0.0
    X0 = S.static_equilibrium(params)
    Sm = np.zeros((4, 3))
    Sm[[0, 1, 2], [0, 1, 2]] = 1.0
    Sm[3, 2] = -1.0
    M = np.empty((4, 4))
    qdd = np.empty(4)
    fmr = np.zeros(4)

    def reduced_force(dq, dv):
        X = X0.copy()
        X[:4] += Sm @ dq
        X[4:] += Sm @ dv
        S.eom(P, X, fmr, 0, True, M, qdd)
        return Sm.T @ M @ Sm @ qdd[:3]

    S.mass_matrix(P, X0, M)
    Mr = Sm.T @ M @ Sm
    h, z = 1e-7, np.zeros(3)
    K = np.column_stack(
        [-(reduced_force(h * e, z) - reduced_force(-h * e, z)) / (2 * h) for e in np.eye(3)]
    )
    C = np.column_stack(
        [-(reduced_force(z, h * e) - reduced_force(z, -h * e)) / (2 * h) for e in np.eye(3)]
    )
    return Mr, K, C


def natural_frequencies(params: ModelParams | None = None) -> np.ndarray:
    """Undamped natural frequencies of x_s, z_s, phi_s with the exciter locked [Hz], ascending.

    From the linearisation M_r dq'' + K dq = 0 at the static equilibrium
    (:func:`_reduced_dynamics`).
    """
    Mr, K, _ = _reduced_dynamics(params or ModelParams())
    w2 = np.linalg.eigvals(np.linalg.solve(Mr, K))
    return np.sort(np.sqrt(np.abs(w2.real))) / (2 * math.pi)


def linear_model(params: ModelParams | None = None):
    """The suspension linearised about the static equilibrium, as a ``control.StateSpace``.

    States (dx_s, dz_s, dphi_s, and their rates) [m, rad, m/s, rad/s]; inputs
    the generalised forces on (x_s, z_s, phi_s) [N, N, N m]; outputs the three
    displacements. From the same equations of motion the simulator integrates
    (:func:`_reduced_dynamics`): M_r q'' + C q' + K q = u.
    """
    return _state_space(*_reduced_dynamics(params or ModelParams()))


def _state_space(Mr, K, C):
    import control

    Minv = np.linalg.inv(Mr)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ C]])
    B = np.vstack([np.zeros((3, 3)), Minv])
    Cout = np.hstack([np.eye(3), np.zeros((3, 3))])
    return control.ss(
        A,
        B,
        Cout,
        np.zeros((3, 3)),
        states=["x_s", "z_s", "phi_s", "x_s_dot", "z_s_dot", "phi_s_dot"],
        inputs=["Q_x", "Q_z", "Q_phi"],
        outputs=["x_s", "z_s", "phi_s"],
    )


@dataclass(frozen=True)
class LinearMode(JsonRecord):
    """One mode of :func:`linear_model` (``control.damp``)."""

    dof: str
    """The coordinate that dominates its mode shape: 'x', 'z' or 'phi'."""
    natural_frequency_hz: float
    """Undamped natural frequency omega_n / 2 pi [Hz]."""
    damping_ratio: float
    """zeta [-]."""
    damped_frequency_hz: float
    """omega_n sqrt(1 - zeta^2) / 2 pi, where a free vibration rings [Hz]."""
    unbalance_peak_hz: float
    """omega_n / sqrt(1 - 2 zeta^2) / 2 pi: the displacement peak under a rotating
    unbalance (force ~ omega^2), what :func:`frequency_response` finds [Hz]."""


def linear_modes(params: ModelParams | None = None) -> dict[str, LinearMode]:
    """Natural frequencies and damping ratios of the x, z and phi modes (``control.damp``).

    Each complex pole pair goes to one coordinate, by the largest total
    mass-weighted share of the eigenvectors (an assignment, so no two modes
    share a coordinate).
    """
    import control
    from scipy.optimize import linear_sum_assignment

    Mr, K, C = _reduced_dynamics(params or ModelParams())
    sys = _state_space(Mr, K, C)
    wn, zeta, poles = control.damp(sys, doprint=False)
    vals, vecs = np.linalg.eig(sys.A)
    upper = [k for k, p in enumerate(poles) if p.imag > 0]  # one of each conjugate pair
    # mass-weighted share of each coordinate in each mode; one coordinate per mode
    share = np.array(
        [
            np.abs(vecs[:3, int(np.argmin(np.abs(vals - poles[k])))]) ** 2 * np.diag(Mr)
            for k in upper
        ]
    )
    rows, cols = linear_sum_assignment(-share)
    out: dict[str, LinearMode] = {}
    for r, c in zip(rows, cols, strict=True):
        w, z, p = wn[upper[r]], zeta[upper[r]], poles[upper[r]]
        dof = ("x", "z", "phi")[c]
        out[dof] = LinearMode(
            dof=dof,
            natural_frequency_hz=float(w / (2 * math.pi)),
            damping_ratio=float(z),
            damped_frequency_hz=float(abs(p.imag) / (2 * math.pi)),
            unbalance_peak_hz=float(w / math.sqrt(max(1.0 - 2.0 * z * z, 1e-12)) / (2 * math.pi)),
        )
    return dict(sorted(out.items(), key=lambda kv: kv[1].natural_frequency_hz))
