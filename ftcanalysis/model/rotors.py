"""The mixer between the four rotor thrusts and the virtual inputs (layer L1).

``U = M T``: total thrust (N) and the roll, pitch and yaw moments (N*m) from the rotor thrusts
``T`` (N), for the layouts and the rotor numbering of :class:`ftcanalysis.params.RotorSpec`.
:func:`mixer` is the matrix (NumPy, for analyses and tests); the compiled kernels call
:func:`mix` and :func:`unmix` with the packed vehicle.
"""

import math

import numpy as np

from .._jit import njit
from ..layout import Layout
from ..params import ROTOR_LAYOUTS, RotorSpec, VehicleParams

__all__ = ["mixer", "mix", "unmix", "ROTOR_NAMES"]

ROTOR_NAMES = ("T1", "T2", "T3", "T4")
_V = Layout.of(VehicleParams).at
_SQRT_HALF = math.sqrt(0.5)
_X = ROTOR_LAYOUTS.index("x")


def _lever(layout, arm):
    """Roll and pitch lever of each rotor (m): ``(y_i, -x_i)``."""
    if layout == "x":
        a = arm * _SQRT_HALF
        return (a, a, -a, -a), (-a, a, a, -a)
    if layout == "plus":
        return (0.0, arm, 0.0, -arm), (-arm, 0.0, arm, 0.0)
    raise ValueError(f"no mixer for rotor layout {layout!r} (one of {ROTOR_LAYOUTS[1:]})")


def mixer(rotors: RotorSpec):
    """``M`` (4 x 4) with ``[U1, U2, U3, U4] = M [T1, T2, T3, T4]``."""
    roll, pitch = _lever(rotors.layout, rotors.arm)
    c = rotors.yaw_coefficient
    return np.array([[1.0] * 4, roll, pitch, [c, -c, c, -c]])


@njit(internal=True)
def _levers(veh):
    arm, layout = veh[_V.rotors_arm], veh[_V.rotors_layout]
    if layout == _X:
        a = arm * _SQRT_HALF
        return a, a, -a, -a, -a, a, a, -a
    return 0.0, arm, 0.0, -arm, -arm, 0.0, arm, 0.0     # plus


@njit
def mix(T, veh, U):
    """Virtual inputs ``U`` (N, N*m) of rotor thrusts ``T`` (N): ``U = M T``."""
    r1, r2, r3, r4, p1, p2, p3, p4 = _levers(veh)
    c = veh[_V.rotors_yaw_coefficient]
    U[0] = T[0] + T[1] + T[2] + T[3]
    U[1] = r1 * T[0] + r2 * T[1] + r3 * T[2] + r4 * T[3]
    U[2] = p1 * T[0] + p2 * T[1] + p3 * T[2] + p4 * T[3]
    U[3] = c * (T[0] - T[1] + T[2] - T[3])


@njit
def unmix(U, veh, T):
    """Rotor thrusts ``T`` (N) that give the virtual inputs ``U``: ``T = M^-1 U``.

    Both layouts' ``M`` have orthogonal rows, so ``M^-1 = M^T diag(1 / |row|^2)``.
    """
    r1, r2, r3, r4, p1, p2, p3, p4 = _levers(veh)
    c = veh[_V.rotors_yaw_coefficient]
    nr = r1 * r1 + r2 * r2 + r3 * r3 + r4 * r4
    npitch = p1 * p1 + p2 * p2 + p3 * p3 + p4 * p4
    a, b, d = U[0] / 4.0, U[1] / nr, U[2] / npitch
    e = U[3] / (4.0 * c)
    T[0] = a + r1 * b + p1 * d + e
    T[1] = a + r2 * b + p2 * d - e
    T[2] = a + r3 * b + p3 * d + e
    T[3] = a + r4 * b + p4 * d - e
