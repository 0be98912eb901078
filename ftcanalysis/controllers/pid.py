"""PID law of one channel with reference feed-forward and a clamped integrator (layer L3).

``b U = q_d'' + kp e + kd e' + clamp(ki I, ±i_limit)`` with ``I' = e``; the integrator state is
clamped so that the integral term never exceeds ``i_limit`` (anti-windup). The caller adds gravity
on z; drag and gyroscopic terms are not compensated (a conventional PID).
"""

from .._jit import njit

__all__ = ["pid_law"]


@njit
def pid_law(e, edot, acc_ref, integral, kp, ki, kd, i_limit, dt):
    """Returns ``(b U, integral after dt)``."""
    out = acc_ref + kp * e + kd * edot + ki * integral
    integral = integral + dt * e
    if ki > 0.0:
        bound = i_limit / ki
        integral = min(bound, max(-bound, integral))
    return out, integral
