"""Induction motor: switchable Kloss characteristic, Eq. (1) in the paper."""

from __future__ import annotations

import math

import numpy as np

from vscreen.model._jit import njit
from vscreen.model.params import MotorParams

__all__ = [
    "MOTOR_AUTO",
    "MOTOR_OFF",
    "MOTOR_RUNNING",
    "MOTOR_STARTUP",
    "kloss_branch",
    "kloss_branch_torque",
    "kloss_torque",
    "motor_torque",
    "motor_torque_curve",
    "smooth_sign",
]


@njit
def smooth_sign(v: float, eps: float) -> float:
    """sign(v) smoothed over |v| ~ eps: tanh(v / eps) [-]."""
    return math.tanh(v / eps)


MOTOR_OFF, MOTOR_STARTUP, MOTOR_RUNNING, MOTOR_AUTO = 0, 1, 2, 3
"""Motor states for :func:`~vscreen.model.screen.eom`: off, on with the
start-up or running branch of Eq. (1) held fixed, or on with the branch chosen
from the speed."""


@njit
def kloss_branch(speed_m: float, omega_th: float) -> int:
    """Branch of Eq. (1) at motor speed ``speed_m``: MOTOR_STARTUP or MOTOR_RUNNING."""
    return MOTOR_STARTUP if speed_m < omega_th else MOTOR_RUNNING


@njit
def kloss_branch_torque(
    speed_m: float, branch: int, omega_m0: float, M_a: float, M_k: float, s_k: float
) -> float:
    """Torque of one branch of Eq. (1) [N m] (start-up: Kloss with M_a at s = 1)."""
    s = 1.0 - speed_m / omega_m0
    if branch == MOTOR_STARTUP:
        return 2.0 * M_a * s / (s * s + 1.0)
    return 2.0 * M_k * s * s_k / (s * s + s_k * s_k)


@njit
def kloss_torque(
    speed_m: float, omega_m0: float, omega_th: float, M_a: float, M_k: float, s_k: float
) -> float:
    """Electromagnetic torque of the switchable Kloss model, Eq. (1) [N m].

    Parameters
    ----------
    speed_m : motor shaft speed alpha_dot_m [rad/s]
    omega_m0 : synchronous speed [rad/s]
    omega_th : branch threshold alpha_dot_m,th [rad/s]
    M_a, M_k : starting and breakdown torque [N m]
    s_k : slip at M_k [-]

    Notes
    -----
    Written as ``2 M s s_k / (s^2 + s_k^2)``, algebraically Eq. (1) but finite
    at s = 0 (zero torque at synchronous speed, negative above it: generator).
    The start-up branch is the Kloss curve with its maximum M_a at s = 1.
    Table 1's threshold is used as given; the branches do not meet exactly
    there, so the torque jumps (by ~0.9 N m with Table 1's values).
    """
    return kloss_branch_torque(speed_m, kloss_branch(speed_m, omega_th), omega_m0, M_a, M_k, s_k)


@njit
def motor_torque(
    speed_m: float,
    on: bool,
    omega_m0: float,
    omega_th: float,
    M_a: float,
    M_k: float,
    s_k: float,
    f_alpha_m: float,
    eps: float,
) -> float:
    """Net motor torque M_m = M_kloss - f_alpha_m sign(speed) (Sec. 2.1) [N m].

    With the motor switched off only the rotary dry friction remains.
    """
    m = kloss_torque(speed_m, omega_m0, omega_th, M_a, M_k, s_k) if on else 0.0
    return m - f_alpha_m * smooth_sign(speed_m, eps)


def motor_torque_curve(motor: MotorParams, speed_hz: np.ndarray) -> np.ndarray:
    """Electromagnetic torque (Eq. 1) over motor speeds given in Hz (Fig. 4) [N m]."""
    w0, wth = 2 * math.pi * motor.f_m0, 2 * math.pi * motor.f_th
    return np.array(
        [
            kloss_torque(2 * math.pi * f, w0, wth, motor.M_a, motor.M_k, motor.s_k)
            for f in np.asarray(speed_hz, dtype=float)
        ]
    )
