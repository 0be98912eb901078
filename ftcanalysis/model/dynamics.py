"""The paper's six equations of motion as a numeric right-hand side (layer L1).

``x'' = -K1/m x' + u1/m (cφ sθ cψ + sφ sψ) + d1`` and so on (paper, first display). The
disturbances ``d`` are accelerations (m/s^2 and rad/s^2), added as printed.

The compiled scalar functions (``plant_rhs``, ``drift``) are what the simulator uses; ``rhs`` is
the batch form for notebooks and tests.
"""

import numpy as np

from .._jit import cached_njit, njit
from ..layout import Layout
from ..params import PAPER_VEHICLE, VehicleParams
from .state import N_CHANNELS, N_INPUTS, N_STATES, STATE

__all__ = ["rhs", "plant_rhs", "drift", "drift_terms", "channel_drag", "VEHICLE"]

#: The packed vehicle (``VehicleParams.pack()``), by field name.
VEHICLE = Layout.of(VehicleParams)
_V = VEHICLE.at
_S = STATE.at


@njit(internal=True)
def drift_terms(x, veh):
    """Input-free part of each channel's acceleration, ``f`` in ``q'' = f + b U + D``.

    Parameters
    ----------
    x : ndarray, shape (12,)
        Plant state.
    veh : ndarray, shape (11,)
        ``VehicleParams.pack()`` (:data:`VEHICLE`).

    Returns
    -------
    tuple of 6 float
        Drag (and gravity on z) for x, y, z in m/s^2; gyroscopic and drag terms for roll,
        pitch, yaw in rad/s^2.
    """
    m = veh[_V.mass]
    ix, iy, iz = veh[_V.Ix], veh[_V.Iy], veh[_V.Iz]
    p, q, r = x[_S.roll_rate], x[_S.pitch_rate], x[_S.yaw_rate]
    return (-veh[_V.K1] / m * x[_S.vx],
            -veh[_V.K2] / m * x[_S.vy],
            -veh[_V.K3] / m * x[_S.vz] - veh[_V.g],
            (iy - iz) / ix * q * r - veh[_V.K4] / ix * p,
            (iz - ix) / iy * p * r - veh[_V.K5] / iy * q,
            (ix - iy) / iz * p * q - veh[_V.K6] / iz * r)


@njit(internal=True)
def drift(x, veh, f):
    """:func:`drift_terms` written into ``f`` (shape (6,))."""
    f[0], f[1], f[2], f[3], f[4], f[5] = drift_terms(x, veh)   # constant indices: no tuple loop


@njit(inline="always")
def plant_rhs(x, u, d, veh, out):
    """Time derivative of the plant state.

    Parameters
    ----------
    x : ndarray, shape (12,)
        State (see :mod:`ftcanalysis.model.state`).
    u : ndarray, shape (4,)
        Applied inputs: thrust (N), roll, pitch, yaw moments (N*m).
    d : ndarray, shape (6,)
        External disturbances as accelerations (m/s^2, rad/s^2).
    veh : ndarray, shape (11,)
        ``VehicleParams.pack()``.
    out : ndarray, shape (12,)
        Output: the derivative.
    """
    (out[_S.vx], out[_S.vy], out[_S.vz], out[_S.roll_rate], out[_S.pitch_rate],
     out[_S.yaw_rate]) = drift_terms(x, veh)
    cph, sph = np.cos(x[_S.roll]), np.sin(x[_S.roll])
    cth, sth = np.cos(x[_S.pitch]), np.sin(x[_S.pitch])
    cps, sps = np.cos(x[_S.yaw]), np.sin(x[_S.yaw])
    a = u[0] / veh[_V.mass]
    out[_S.vx] += a * (cph * sth * cps + sph * sps) + d[0]
    out[_S.vy] += a * (cph * sth * sps - sph * cps) + d[1]
    out[_S.vz] += a * cph * cth + d[2]
    out[_S.roll_rate] += u[1] / veh[_V.Ix] + d[3]
    out[_S.pitch_rate] += u[2] / veh[_V.Iy] + d[4]
    out[_S.yaw_rate] += u[3] / veh[_V.Iz] + d[5]
    for i in range(N_CHANNELS):
        out[_S.x + i] = x[_S.vx + i]


@cached_njit()
def _rhs_batch(x, u, d, veh, out):
    for i in range(x.shape[0]):
        plant_rhs(x[i], u[i], d[i], veh[i], out[i])


def rhs(x, u, d=None, vehicle=PAPER_VEHICLE):
    """Batch right-hand side ``x' = F(x, u, d)`` of the paper's model.

    Parameters
    ----------
    x : array_like, shape (n, 12)
        States.
    u : array_like, shape (n, 4)
        Applied inputs (N, N*m).
    d : array_like, shape (n, 6), optional
        Disturbance accelerations; zero when omitted.
    vehicle : VehicleParams or sequence of VehicleParams
        One vehicle for all runs, or one per run.

    Returns
    -------
    ndarray, shape (n, 12)
    """
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    n = x.shape[0]
    u = np.broadcast_to(np.asarray(u, dtype=np.float64), (n, N_INPUTS)).copy()
    d = np.zeros((n, N_CHANNELS)) if d is None else np.broadcast_to(
        np.asarray(d, dtype=np.float64), (n, N_CHANNELS)).copy()
    if isinstance(vehicle, VehicleParams):
        veh = np.tile(vehicle.pack(), (n, 1))
    else:
        veh = np.array([v.pack() for v in vehicle])
    if x.shape[1] != N_STATES:
        raise ValueError(f"x must have shape (n, {N_STATES}), got {x.shape}")
    out = np.empty_like(x)
    _rhs_batch(np.ascontiguousarray(x), u, d, veh, out)
    return out



def channel_drag(channel, vehicle):
    """Linear drag coefficient ``a`` of a channel, ``q'' = -a q' + ...`` (1/s).

    Parameters
    ----------
    channel : str
        One of :data:`~ftcanalysis.model.state.CHANNELS`.
    vehicle : VehicleParams
    """
    m = vehicle.mass
    return {"x": vehicle.K1 / m, "y": vehicle.K2 / m, "z": vehicle.K3 / m,
            "roll": vehicle.K4 / vehicle.Ix, "pitch": vehicle.K5 / vehicle.Iy,
            "yaw": vehicle.K6 / vehicle.Iz}[channel]
