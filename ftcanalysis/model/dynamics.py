"""The paper's six equations of motion as a numeric right-hand side (layer L1).

``x'' = -K1/m x' + u1/m (cφ sθ cψ + sφ sψ) + d1`` and so on (paper, first display). The
disturbances ``d`` are accelerations (m/s^2 and rad/s^2), added as printed.

The compiled scalar functions (``plant_rhs``, ``drift``) are what the simulator uses; ``rhs`` is
the batch form for notebooks and tests.
"""

import numpy as np

from .._jit import cached_njit, njit
from ..params import PAPER_VEHICLE, VehicleParams
from .state import N_CHANNELS, N_INPUTS, N_STATES

__all__ = ["rhs", "plant_rhs", "drift"]

# Positions in VehicleParams.pack() (declaration order of the dataclass).
_M, _G, _IX, _IY, _IZ, _K1, _K2, _K3, _K4, _K5, _K6 = range(11)


@njit
def drift(x, veh, f):
    """Input-free part of each channel's acceleration, ``f`` in ``q'' = f + b U + D``.

    Parameters
    ----------
    x : ndarray, shape (12,)
        Plant state.
    veh : ndarray, shape (11,)
        ``VehicleParams.pack()``.
    f : ndarray, shape (6,)
        Output: drag (and gravity on z) for x, y, z in m/s^2; gyroscopic and drag terms for roll,
        pitch, yaw in rad/s^2.
    """
    m = veh[_M]
    f[0] = -veh[_K1] / m * x[6]
    f[1] = -veh[_K2] / m * x[7]
    f[2] = -veh[_K3] / m * x[8] - veh[_G]
    ix, iy, iz = veh[_IX], veh[_IY], veh[_IZ]
    p, q, r = x[9], x[10], x[11]
    f[3] = (iy - iz) / ix * q * r - veh[_K4] / ix * p
    f[4] = (iz - ix) / iy * p * r - veh[_K5] / iy * q
    f[5] = (ix - iy) / iz * p * q - veh[_K6] / iz * r


@njit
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
    drift(x, veh, out[6:])
    cph, sph = np.cos(x[3]), np.sin(x[3])
    cth, sth = np.cos(x[4]), np.sin(x[4])
    cps, sps = np.cos(x[5]), np.sin(x[5])
    a = u[0] / veh[_M]
    out[6] += a * (cph * sth * cps + sph * sps) + d[0]
    out[7] += a * (cph * sth * sps - sph * cps) + d[1]
    out[8] += a * cph * cth + d[2]
    out[9] += u[1] / veh[_IX] + d[3]
    out[10] += u[2] / veh[_IY] + d[4]
    out[11] += u[3] / veh[_IZ] + d[5]
    for i in range(6):
        out[i] = x[i + 6]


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

