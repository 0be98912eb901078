"""Reference trajectories with analytic velocity and acceleration (layer L2).

``helix`` (DESIGN.md, reading 4): ``x = r sin(w t)``, ``y = r (1 - cos w t)``,
``z = v (t - tau (1 - exp(-t / tau)))``, ``w = 2 pi / period``; it starts at the origin.
``hover``: a constant set-point ``position`` (a step when the vehicle starts elsewhere).
The yaw reference is the constant ``yaw``.
"""

from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .params import param

__all__ = ["TrajectorySpec", "reference", "N_REF"]

KINDS = ("helix", "hover")
#: Reference vector: position (3), velocity (3), acceleration (3), yaw, yaw rate, yaw acceleration.
N_REF = 12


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
        """``[kind code, radius, omega, climb_rate, tau, px, py, pz, yaw]`` for the kernels."""
        return np.array([KINDS.index(self.kind), self.radius, 2 * np.pi / self.period,
                         self.climb_rate, self.climb_tau, *self.position, self.yaw],
                        dtype=np.float64)


@njit
def reference(t, tp, out):
    """Reference at time ``t`` (s) into ``out`` (shape (12,)); ``tp`` from ``pack()``."""
    for i in range(N_REF):
        out[i] = 0.0
    if tp[0] == 0.0:
        r, w, v, tau = tp[1], tp[2], tp[3], tp[4]
        s, c = np.sin(w * t), np.cos(w * t)
        ex = np.exp(-t / tau)
        out[0], out[1], out[2] = r * s, r * (1.0 - c), v * (t - tau * (1.0 - ex))
        out[3], out[4], out[5] = r * w * c, r * w * s, v * (1.0 - ex)
        out[6], out[7], out[8] = -r * w * w * s, r * w * w * c, v / tau * ex
    else:
        out[0], out[1], out[2] = tp[5], tp[6], tp[7]
    out[9] = tp[8]
