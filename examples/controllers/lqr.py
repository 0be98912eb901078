"""A full-state LQR about hover, written only against ftcanalysis's public component contract.

Load it with ``--plugin examples/controllers/lqr.py`` (``ftc compare``, ``simulate``, ``sweep``,
``report``, ``linear``, ``controllers``) or ``ftcanalysis.load_plugin(path)``; its gains are the
scenario table ``[controllers.lqr]``.

The law: ``u = u_hover + m a_z,ref e_1 - K (x - x_ref)``, with ``x_ref`` the reference position,
velocity and yaw (zero roll, pitch and rates) and ``K`` from python-control's ``lqr`` on the
scenario's hover linearisation (``ftcanalysis.analysis.linear.linearize_hover``) with diagonal
weights. It has no cascade: the attitude "commands" it reports (against which the attitude
metrics are taken) are the small-angle angles that the reference acceleration needs,
``theta = a_x / g``, ``phi = -a_y / g``. It has no linear model in ``ftc linear``'s channel form
(it couples the channels), so it is listed there as "no linear model".
"""

import functools
from dataclasses import dataclass

import numpy as np

import ftcanalysis
from ftcanalysis.components import (
    REFERENCE,
    REQUIRED_OUTPUTS,
    STATE,
    VEHICLE,
    Controller,
    Layout,
    njit,
    param,
)

INPUTS = ("U1", "U2", "U3", "U4")
#: The vector the step receives: the hover input, then K row by row.
LAYOUT = Layout([f"hover_{u}" for u in INPUTS]
                + [f"K_{u}_{s}" for u in INPUTS for s in STATE.names])
OUTPUTS = Layout(REQUIRED_OUTPUTS)

_P, _O, _S, _R, _V = LAYOUT.at, OUTPUTS.at, STATE.at, REFERENCE.at, VEHICLE.at
_N = STATE.size


@dataclass(frozen=True)
class LQRWeights:
    """Diagonal weights of the quadratic cost (``[controllers.lqr]``)."""

    position: float = param(4.0, "1/m^2", "weight of each position error", gt=0)
    angle: float = param(1.0, "1/rad^2", "weight of each angle error", gt=0)
    velocity: float = param(1.0, "s^2/m^2", "weight of each velocity error", gt=0)
    rate: float = param(0.05, "s^2/rad^2", "weight of each angular-rate error", gt=0)
    thrust: float = param(0.1, "1/N^2", "weight of the thrust deviation", gt=0)
    moment: float = param(100.0, "1/(N*m)^2", "weight of each moment", gt=0)


@functools.lru_cache(maxsize=64)
def gains(vehicle, weights):
    """``(u_hover, K)`` of a vehicle and weights (python-control ``lqr`` at hover)."""
    import control as ct

    from ftcanalysis.analysis.linear import linearize_hover

    lin = linearize_hover(vehicle)
    A, B = np.asarray(lin.A), np.asarray(lin.B)[:, :len(INPUTS)]
    w = weights
    Q = np.diag([w.position] * 3 + [w.angle] * 3 + [w.velocity] * 3 + [w.rate] * 3)
    R = np.diag([w.thrust] + [w.moment] * 3)
    K, _, _ = ct.lqr(A, B, Q, R)
    return np.array([vehicle.mass * vehicle.g, 0.0, 0.0, 0.0]), np.asarray(K)


@njit
def _target(j, ref):
    """Reference value of state ``j``: position, velocity and yaw from ``ref``, else zero."""
    if j == _S.x or j == _S.y or j == _S.z:
        return ref[_R.x + j - _S.x]
    if j == _S.vx or j == _S.vy or j == _S.vz:
        return ref[_R.vx + j - _S.vx]
    if j == _S.yaw:
        return ref[_R.yaw]
    if j == _S.yaw_rate:
        return ref[_R.yaw_rate]
    return 0.0


@njit
def lqr_step(t, y, ref, state, p, veh, dt, out):
    """The component step: ``u = u_hover - K (y - x_ref)`` plus the vertical feed-forward."""
    for i in range(4):
        u = p[_P.hover_U1 + i]
        if i == 0:
            u += veh[_V.mass] * ref[_R.az]
        for j in range(_N):
            u -= p[_P.K_U1_x + _N * i + j] * (y[j] - _target(j, ref))
        out[_O.U1 + i] = u
    g = veh[_V.g]
    out[_O.roll_cmd] = -ref[_R.ay] / g
    out[_O.pitch_cmd] = ref[_R.ax] / g
    out[_O.yaw_cmd] = ref[_R.yaw]


class LQR(Controller):
    """Full-state LQR about hover (gains from python-control)."""

    name = "lqr"
    description = "full-state LQR about hover, gains from python-control's lqr (example plugin)"
    Params = LQRWeights
    outputs = OUTPUTS
    step = lqr_step

    @classmethod
    def layout(cls):
        return LAYOUT

    @classmethod
    def pack(cls, scenario):
        u0, K = gains(scenario.vehicle, cls.params(scenario))
        return np.concatenate([u0, K.reshape(-1)])


ftcanalysis.register_controller(LQR)
