"""Virtual-exciter trajectory controller (Eq. 12) and semi-active clipping (Eq. 13)."""

from __future__ import annotations

import math

from vscreen.model._jit import njit

__all__ = ["exciter_force", "semi_active_force", "virtual_exciter_force"]


@njit
def exciter_force(m_e: float, r_e: float, dtheta: float) -> float:
    """Magnitude of the real exciter's force, F_e = m_e r_e (alpha_dot_e + phi_dot_s)^2 [N]."""
    return m_e * r_e * dtheta * dtheta


@njit
def virtual_exciter_force(
    alpha_e: float, phi_s: float, f_e: float, dalpha: float, n_x: float, n_z: float
) -> tuple[float, float]:
    """Desired force of one horizontal and one vertical damper, Eq. (12) [N].

    The dampers together emulate an exciter counter-rotating to the real one
    (angle -alpha_e + phi_s + dalpha), so ``|F_alg| = F_e / N`` per damper.
    """
    psi = -alpha_e + phi_s + dalpha
    return -f_e / n_x * math.cos(psi), f_e / n_z * math.sin(psi)


@njit
def semi_active_force(f_alg: float, f_lb: float, f_ub: float) -> float:
    """Clip the desired force to the dissipative domain, Eq. (13) [N].

    ``F_mr = clip(F_alg, min(F_lb, F_ub), max(F_lb, F_ub))`` where the bounds
    are the 0 A and 1 A Bouc-Wen forces at the same piston motion.
    """
    lo = min(f_lb, f_ub)
    hi = max(f_lb, f_ub)
    return min(max(f_alg, lo), hi)
