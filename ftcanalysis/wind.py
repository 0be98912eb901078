"""Wind: a constant mean and Dryden turbulence, acting through the vehicle's drag (layer L2).

``[wind]`` with ``kind = "constant"`` blows ``mean`` (m/s, inertial x, y, z); ``"dryden"`` adds
turbulence of the MIL-F-8785C / MIL-HDBK-1797 Dryden forms for the frozen-turbulence airspeed
``V`` (``airspeed``), the u component along inertial x, v along y, w along z:

* ``Phi_u(w) = sigma_u^2 (2 L_u / (pi V)) / (1 + (L_u w / V)^2)``, the output of
  ``H_u(s) = sigma_u sqrt(2 L_u / (pi V)) / (1 + (L_u / V) s)`` driven by unit white noise;
* ``Phi_v(w) = sigma_v^2 (L_v / (pi V)) (1 + 3 (L_v w / V)^2) / (1 + (L_v w / V)^2)^2``,
  ``H_v(s) = sigma_v sqrt(L_v / (pi V)) (1 + sqrt(3) (L_v / V) s) / (1 + (L_v / V) s)^2``
  (and w likewise with ``sigma_w``, ``L_w``).

The u filter advances by its exact discrete step (an Ornstein-Uhlenbeck process of variance
``sigma_u^2``); the second-order v and w filters by a forward-Euler step of ``dt`` (their time
constants ``L / V`` are seconds against a millisecond step). The white noise comes from the
run's own turbulence generator (:mod:`ftcanalysis.noise`), seeded from the scenario's seed.
The gust velocity ``W`` acts through the linear drag on the air-relative velocity: an
acceleration ``K_i W_i / m`` on x, y and z.
"""

import math
from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .layout import Layout
from .noise import STREAMS, normal, seed_generator
from .params import param
from .sensors import sensor_seed

__all__ = ["WindSpec", "WIND", "WIND_KINDS", "WIND_TRACE", "WIND_STATE", "wind_step",
           "start_wind", "dryden_psd"]

WIND_KINDS = ("none", "constant", "dryden")
#: Trace columns of the wind (m/s, inertial axes).
WIND_TRACE = ("wind_x", "wind_y", "wind_z")


@dataclass(frozen=True)
class WindSpec:
    """The wind the vehicle flies in."""

    kind: str = param("none", "", "none, constant or dryden", choices=WIND_KINDS)
    mean: tuple[float, ...] = param((0.0, 0.0, 0.0), "m/s", "mean wind, inertial x, y, z",
                                    length=3)
    sigma: tuple[float, ...] = param((1.0, 1.0, 0.5), "m/s", "Dryden intensities su, sv, sw",
                                     length=3, ge=0)
    length: tuple[float, ...] = param((200.0, 100.0, 50.0), "m",
                                      "Dryden scale lengths Lu, Lv, Lw", length=3, gt=0)
    airspeed: float = param(5.0, "m/s", "frozen-turbulence airspeed V", gt=0)

    @property
    def on(self):
        return self.kind != "none"

    def pack(self, seed):
        """The :data:`WIND` vector (kind as its index in :data:`WIND_KINDS`; the generator's
        seed from the scenario's ``seed``, 0 in still air: no generator runs)."""
        values = {"kind": WIND_KINDS.index(self.kind), "V": self.airspeed,
                  "seed": float(sensor_seed(seed)) if self.on else 0.0}
        for i, axis in enumerate(("u", "v", "w")):
            values[f"mean_{i}"] = self.mean[i]
            values[f"sigma_{axis}"] = self.sigma[i]
            values[f"L_{axis}"] = self.length[i]
        return np.array([values[n] for n in WIND], dtype=np.float64)


#: The packed wind of a run.
WIND = Layout(["kind", "V", "mean_0", "mean_1", "mean_2", "sigma_u", "sigma_v", "sigma_w",
               "L_u", "L_v", "L_w", "seed"])
#: The Dryden filters' states: u, then two per v and w.
WIND_STATE = Layout(["u", "v1", "v2", "w1", "w2"])
_W, _Z = WIND.at, WIND_STATE.at
_STREAM = STREAMS["wind"]
_DRYDEN = WIND_KINDS.index("dryden")


@njit(internal=True)
def _second_order(z1, z2, sigma, L, V, dt, white):
    """One Euler step of ``H(s) = sigma sqrt(L / (pi V)) (1 + sqrt3 T s) / (1 + T s)^2``,
    ``T = L / V``, driven by white noise of unit spectral density (samples of variance 1/dt).
    States: ``z1' = (-z1 + k n) / T``, ``z2' = (-z2 + z1) / T``; output
    ``z2 + sqrt3 T z2' = (1 - sqrt3) z2 + sqrt3 z1``."""
    T = L / V
    k = sigma * math.sqrt(L / (math.pi * V))
    n = white * math.sqrt(math.pi / dt)
    z1n = z1 + dt * (-z1 + k * n) / T
    z2n = z2 + dt * (-z2 + z1) / T
    return z1n, z2n, (1.0 - math.sqrt(3.0)) * z2n + math.sqrt(3.0) * z1n


@njit(internal=True)
def wind_step(wp, z, dt, first, W, g):
    """Advance the turbulence by ``dt`` (s) and write the wind velocity ``W`` (m/s, 3); ``g``:
    the run's turbulence generator (:mod:`ftcanalysis.noise`).

    ``first``: start the u filter from its stationary distribution and the others at rest.
    """
    W[0], W[1], W[2] = wp[_W.mean_0], wp[_W.mean_1], wp[_W.mean_2]
    # a loop of one or no pass, not an ``if``: a draw's loops inside a branch defeat numba's
    # reference-count pruning (an atomic incref and decref of every array argument at every
    # step, tests/test_kernel_ir.py)
    for _ in range(1 if wp[_W.kind] == _DRYDEN else 0):
        V = wp[_W.V]
        a = math.exp(-V * dt / wp[_W.L_u])
        n = normal(g)
        z[_Z.u] = (wp[_W.sigma_u] * n if first
                   else a * z[_Z.u] + wp[_W.sigma_u] * math.sqrt(1.0 - a * a) * n)
        z[_Z.v1], z[_Z.v2], gv = _second_order(z[_Z.v1], z[_Z.v2], wp[_W.sigma_v], wp[_W.L_v],
                                               V, dt, normal(g))
        z[_Z.w1], z[_Z.w2], gw = _second_order(z[_Z.w1], z[_Z.w2], wp[_W.sigma_w], wp[_W.L_w],
                                               V, dt, normal(g))
        W[0] += z[_Z.u]
        W[1] += gv
        W[2] += gw


def dryden_psd(axis, omega, sigma, L, V):
    """The Dryden power spectral density (m^2/s^2 per rad/s, one-sided over ``omega >= 0``
    with the ``1 / pi`` convention of MIL-HDBK-1797) of component ``axis`` (u, v or w)."""
    x = (L * np.asarray(omega, dtype=float) / V) ** 2
    if axis == "u":
        return sigma ** 2 * (2 * L / (np.pi * V)) / (1 + x)
    return sigma ** 2 * (L / (np.pi * V)) * (1 + 3 * x) / (1 + x) ** 2


@njit(internal=True)
def start_wind(wp, z, g):
    """Start the run's turbulence generator ``g`` from its seed and put the filters at rest."""
    seed_generator(g, int(wp[_W.seed]), _STREAM)
    z[:] = 0.0
