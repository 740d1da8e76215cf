"""Riddle-point kinematics, Eq. (9) in the paper.

Convention (docs/model.md): a riddle point (l, h) is at
``x = x_s + l cos(phi) + h sin(phi)``, ``z = z_s - l sin(phi) + h cos(phi)``.
The functions work on floats and on numpy arrays alike.
"""

from __future__ import annotations

import numpy as np

from vscreen.model._jit import njit

__all__ = ["phi_eq10", "point_acceleration", "point_position", "rigid_fit_matrix"]


@njit
def point_position(l, h, x_s, z_s, phi):
    """Absolute position (x, z) of riddle point (l, h) [m]."""
    c, s = np.cos(phi), np.sin(phi)
    return x_s + l * c + h * s, z_s - l * s + h * c


@njit
def point_acceleration(l, h, ddx_s, ddz_s, phi, dphi, ddphi):
    """Absolute acceleration of riddle point (l, h), Eq. (9) [m/s^2]."""
    c, s = np.cos(phi), np.sin(phi)
    w2 = dphi * dphi
    ax = ddx_s - h * (w2 * s - ddphi * c) - l * (w2 * c + ddphi * s)
    az = ddz_s - h * (w2 * c + ddphi * s) + l * (w2 * s - ddphi * c)
    return ax, az


def phi_eq10(x1, x4, l1, h1, l4, h4):
    """Riddle angle from two sensors' horizontal displacements, Eq. (10) as printed [rad].

    ``arcsin((h1 - h4)(x1 - x4) / ((l1 - l4)^2 + (h1 - h4)^2))``. For small angles
    x1 - x4 = (h1 - h4) phi, so this returns phi (h1 - h4)^2 / d^2: with the
    paper's extreme sensors about a tenth of the angle. Kept as printed, for
    comparison; :func:`rigid_fit_matrix` gives the estimator to use.
    """
    d2 = (l1 - l4) ** 2 + (h1 - h4) ** 2
    return np.arcsin(np.clip((h1 - h4) * (x1 - x4) / d2, -1.0, 1.0))


def rigid_fit_matrix(positions) -> np.ndarray:
    """Least-squares map from sensor displacements to (x, z, phi) of the riddle origin.

    Small-angle rigid-body model: a riddle point (l, h) moves by
    ``(dx + h phi, dz - l phi)``. With sensors j at ``positions[j] = (l_j, h_j)``
    and measurements stacked as ``(x_1..x_n, z_1..z_n)``, returns the 3 x 2n
    pseudo-inverse of the design matrix, so that ``(dx, dz, phi) = W @ m``.
    """
    pos = np.asarray(positions, float)
    n = pos.shape[0]
    A = np.zeros((2 * n, 3))
    A[:n, 0] = 1.0
    A[:n, 2] = pos[:, 1]
    A[n:, 1] = 1.0
    A[n:, 2] = -pos[:, 0]
    return np.linalg.pinv(A)
