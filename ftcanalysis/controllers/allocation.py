"""From virtual accelerations to thrust and desired angles; the command filter (layer L3).

DESIGN.md, reading 6: with ``U_z`` including ``g``,
``u1 = m sqrt(Ux^2 + Uy^2 + Uz^2)``, ``phi_d = asin(m (Ux s_psi - Uy c_psi) / u1)``,
``theta_d = atan2(Ux c_psi + Uy s_psi, Uz)``; ``psi`` is the measured yaw. Substituted in the
paper's translational equations (with the angles reached) this gives exactly ``Ux, Uy, Uz - g``.
"""

import numpy as np

from .._jit import njit

__all__ = ["allocate", "filter_output", "filter_update"]


@njit
def allocate(ux, uy, uz, yaw, mass):
    """Thrust (N) and raw desired roll, pitch (rad) from virtual accelerations (m/s^2)."""
    norm = np.sqrt(ux * ux + uy * uy + uz * uz)
    thrust = mass * norm
    if norm < 1e-12:
        return thrust, 0.0, 0.0
    sps, cps = np.sin(yaw), np.cos(yaw)
    arg = (ux * sps - uy * cps) / norm
    arg = min(1.0, max(-1.0, arg))
    return thrust, np.arcsin(arg), np.arctan2(ux * cps + uy * sps, uz)


@njit(internal=True)
def filter_output(raw, value, rate, omega, zeta):
    """Second derivative of the filtered command: ``omega^2 (raw - a) - 2 zeta omega a'``."""
    return omega * omega * (raw - value) - 2.0 * zeta * omega * rate


@njit(internal=True)
def filter_update(value, rate, accel, dt):
    """Forward-Euler step of the command filter; returns ``(value, rate)``."""
    return value + dt * rate, rate + dt * accel
