"""Riddle-point kinematics, Eq. (9) in the paper.

Convention (docs/model.md): a riddle point (l, h) is at
``x = x_s + l cos(phi) + h sin(phi)``, ``z = z_s - l sin(phi) + h cos(phi)``.
The functions work on floats and on numpy arrays alike.
"""

from __future__ import annotations

import numpy as np
from vscreen.identification._jit import njit

__all__ = ["point_acceleration", "point_position", "point_velocity"]


@njit
def point_position(l, h, x_s, z_s, phi):
    """Absolute position (x, z) of riddle point (l, h) [m]."""
    c, s = np.cos(phi), np.sin(phi)
    return x_s + l * c + h * s, z_s - l * s + h * c


@njit
def point_velocity(l, h, dx_s, dz_s, phi, dphi):
    """Absolute velocity of riddle point (l, h) [m/s]."""
    c, s = np.cos(phi), np.sin(phi)
    return dx_s + dphi * (h * c - l * s), dz_s - dphi * (l * c + h * s)


@njit
def point_acceleration(l, h, ddx_s, ddz_s, phi, dphi, ddphi):
    """Absolute acceleration of riddle point (l, h), Eq. (9) [m/s^2]."""
    c, s = np.cos(phi), np.sin(phi)
    w2 = dphi * dphi
    ax = ddx_s - h * (w2 * s - ddphi * c) - l * (w2 * c + ddphi * s)
    az = ddz_s - h * (w2 * c + ddphi * s) + l * (w2 * s - ddphi * c)
    return ax, az
