"""Reference trajectories with analytic velocity and acceleration (layer L2).

``helix`` (DESIGN.md, reading 4): ``x = r sin(w t)``, ``y = r (1 - cos w t)``,
``z = v (t - tau (1 - exp(-t / tau)))``, ``w = 2 pi / period``; it starts at the origin.
``hover``: a constant set-point ``position`` (a step when the vehicle starts elsewhere).
The yaw reference is the constant ``yaw``.
"""

from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .layout import Layout
from .params import param

__all__ = ["TrajectorySpec", "reference", "REFERENCE", "N_REF", "TRAJECTORY"]

KINDS = ("helix", "hover")
#: Reference vector: position (m), velocity (m/s), acceleration (m/s^2), yaw (rad) and its rate
#: and acceleration.
REFERENCE = Layout(("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az",
                    "yaw", "yaw_rate", "yaw_acc"))
N_REF = REFERENCE.size
#: The packed trajectory: kind code, helix radius (m), omega (rad/s), climb rate (m/s) and time
#: constant (s), hover set-point (m), yaw (rad).
TRAJECTORY = Layout(("kind", "radius", "omega", "climb_rate", "climb_tau", "px", "py", "pz",
                     "yaw"))
_R, _T = REFERENCE.at, TRAJECTORY.at


@dataclass(frozen=True)
class TrajectorySpec:
    """Which reference to track, and its shape."""

    kind: str = param("helix", "", "helix | hover", choices=KINDS)
    radius: float = param(1.0, "m", "helix radius", ge=0)
    period: float = param(20.0, "s", "helix period", gt=0)
    climb_rate: float = param(0.1, "m/s", "helix climb rate")
    climb_tau: float = param(2.0, "s", "time constant of the climb's start", gt=0)
    position: tuple[float, ...] = param((0.0, 0.0, 0.0), "m", "hover set-point", length=3)
    yaw: float = param(0.0, "rad", "yaw reference")

    def pack(self):
        """The :data:`TRAJECTORY` vector of the kernels."""
        values = {"kind": KINDS.index(self.kind), "radius": self.radius,
                  "omega": 2 * np.pi / self.period, "climb_rate": self.climb_rate,
                  "climb_tau": self.climb_tau, "px": self.position[0], "py": self.position[1],
                  "pz": self.position[2], "yaw": self.yaw}
        return np.array([values[n] for n in TRAJECTORY], dtype=np.float64)


@njit(inline="always")
def reference(t, tp, out):
    """Reference at time ``t`` (s) into ``out`` (:data:`REFERENCE`); ``tp`` from ``pack()``."""
    for i in range(N_REF):
        out[i] = 0.0
    if tp[_T.kind] == 0.0:
        r, w, v, tau = tp[_T.radius], tp[_T.omega], tp[_T.climb_rate], tp[_T.climb_tau]
        s, c = np.sin(w * t), np.cos(w * t)
        ex = np.exp(-t / tau)
        out[_R.x], out[_R.y], out[_R.z] = r * s, r * (1.0 - c), v * (t - tau * (1.0 - ex))
        out[_R.vx], out[_R.vy], out[_R.vz] = r * w * c, r * w * s, v * (1.0 - ex)
        out[_R.ax], out[_R.ay], out[_R.az] = -r * w * w * s, r * w * w * c, v / tau * ex
    else:
        out[_R.x], out[_R.y], out[_R.z] = tp[_T.px], tp[_T.py], tp[_T.pz]
    out[_R.yaw] = tp[_T.yaw]
