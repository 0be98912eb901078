"""Cascade PID with reference feed-forward and clamped integrators (layer L3).

Each channel: ``b U = q_d'' + kp e + kd e' + clamp(ki I, ±i_limit)`` with ``I' = e``; the
integrator state is clamped so that the integral term never exceeds ``i_limit`` (anti-windup).
Gravity is added on z; drag and gyroscopic terms are not compensated (a conventional PID). The
paper gives no PID gains: the defaults are the toolkit's documented choice
(:class:`~ftcanalysis.params.PIDGains`).
"""

from dataclasses import dataclass, field

import numpy as np

from .._jit import njit
from ..components import Layout, LinearLaw
from ..model.dynamics import VEHICLE
from ..model.state import CHANNELS, STATE
from ..params import PID_ATTITUDE_DEFAULT, PIDGains
from ..trajectory import REFERENCE
from .allocation import allocate
from .cascade import (
    CASCADE_OUTPUTS,
    FILTER_STATE,
    CascadeController,
    attitude_references,
    cascade_layout,
)

__all__ = ["PID", "PIDSpec", "pid_law"]


@dataclass(frozen=True)
class PIDSpec:
    """Gains of the cascade PID (``[controllers.pid.position]``, ``[controllers.pid.attitude]``)."""

    position: PIDGains = field(default_factory=PIDGains)
    attitude: PIDGains = field(default_factory=lambda: PID_ATTITUDE_DEFAULT)


@njit(internal=True)
def pid_law(e, edot, acc_ref, integral, kp, ki, kd, i_limit, dt):
    """Returns ``(b U, integral after dt)``."""
    out = acc_ref + kp * e + kd * edot + ki * integral
    integral = integral + dt * e
    if ki > 0.0:
        bound = i_limit / ki
        integral = min(bound, max(-bound, integral))
    return out, integral


_STATE = FILTER_STATE + Layout([f"int_{c}" for c in CHANNELS])
_PARAMS = cascade_layout(PIDSpec)
_Z, _P, _O = _STATE.at, _PARAMS.at, CASCADE_OUTPUTS.at
_S, _R, _V = STATE.at, REFERENCE.at, VEHICLE.at


@njit
def pid_step(t, y, ref, cs, p, veh, dt, out):
    """One control instant of the cascade PID (the :class:`~ftcanalysis.components.Controller`
    step signature)."""
    for i in range(3):
        e = ref[_R.x + i] - y[_S.x + i]
        edot = ref[_R.vx + i] - y[_S.vx + i]
        bu, cs[_Z.int_x + i] = pid_law(e, edot, ref[_R.ax + i], cs[_Z.int_x + i],
                                       p[_P.position_kp], p[_P.position_ki], p[_P.position_kd],
                                       p[_P.position_i_limit], dt)
        if i == 2:
            bu += veh[_V.g]
        out[_O.bU_x + i] = bu
    thrust, roll_raw, pitch_raw = allocate(out[_O.bU_x], out[_O.bU_y], out[_O.bU_z],
                                           y[_S.yaw], veh[_V.mass])
    out[_O.U1] = thrust
    value, rate, acc = attitude_references(roll_raw, pitch_raw, y[_S.roll], y[_S.pitch], ref,
                                           cs, p[_P.filter_omega], p[_P.filter_zeta], dt)
    # written out so that the reference tuples are indexed by constants (see smc.py)
    _attitude_channel(0, value[0], rate[0], acc[0], y, cs, p, veh, out, dt)
    _attitude_channel(1, value[1], rate[1], acc[1], y, cs, p, veh, out, dt)
    _attitude_channel(2, value[2], rate[2], acc[2], y, cs, p, veh, out, dt)


@njit(inline="always")
def _attitude_channel(j, value, rate, acc, y, cs, p, veh, out, dt):
    e = value - y[_S.roll + j]
    edot = rate - y[_S.roll_rate + j]
    bu, cs[_Z.int_roll + j] = pid_law(e, edot, acc, cs[_Z.int_roll + j], p[_P.attitude_kp],
                                      p[_P.attitude_ki], p[_P.attitude_kd],
                                      p[_P.attitude_i_limit], dt)
    out[_O.bU_roll + j] = bu
    out[_O.U2 + j] = bu * veh[_V.Ix + j]
    out[_O.roll_cmd + j] = value


class PID(CascadeController):
    """Cascade PID (the paper's unspecified baseline, with the toolkit's documented gains)."""

    name = "pid"
    description = "cascade PID with integral action, anti-windup and reference feed-forward"
    Params = PIDSpec
    state = _STATE
    outputs = CASCADE_OUTPUTS
    step = pid_step

    @classmethod
    def _gains(cls, scenario, ch):
        spec = cls.params(scenario)
        return spec.position if ch in CHANNELS[:3] else spec.attitude

    @classmethod
    def linearize(cls, scenario, ch):
        """``U = -kp q - kd q' - ki int q`` (anti-windup clamp inactive)."""
        g = cls._gains(scenario, ch)
        return LinearLaw(np.array([[0.0]]), np.array([[1.0, 0.0]]), np.array([[-g.ki]]),
                         np.array([[-g.kp, -g.kd]]), ("integral",))

    @classmethod
    def linear_tracker(cls, scenario, ch):
        """``U = r'' + kp (r - q) + kd (r' - q') + ki xi``, ``xi' = r - q``."""
        g = cls._gains(scenario, ch)
        return LinearLaw(np.array([[0.0]]), np.array([[1.0, 0.0, 0.0, -1.0, 0.0]]),
                         np.array([[g.ki]]), np.array([[g.kp, g.kd, 1.0, -g.kp, -g.kd]]),
                         ("integral",))

    @classmethod
    def capacity(cls, scenario, ch):
        """The integral clamp ``i_limit``."""
        return cls._gains(scenario, ch).i_limit
