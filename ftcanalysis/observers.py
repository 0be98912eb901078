"""The tanh nonlinear disturbance observer (NDO) of one second-order channel (layer L3).

For ``q'' = f + b U + D`` the observer tracks the channel's rate ``x2 = q'`` (DESIGN.md,
reading 2)::

    xhat2' = f + b U + Dhat
    Dhat'  = R^2 [a1 tanh(w1 / R (x2 - xhat2)) + sigma a2 tanh(w2 / R Dhat)]

with ``sigma = -1`` for the stable form (the toolkit's default) and ``sigma = +1`` for the sign
printed in the paper, whose linearisation has trace ``+R a2 w2 > 0`` (unstable; DESIGN.md,
reading 1). Linearised, the stable form gives ``Dhat / D = R a1 w1 / (s^2 + R a2 w2 s + R a1 w1)``.
The observer runs at the control rate and is discretised with forward Euler.
"""

from dataclasses import dataclass, field

import numpy as np

from ._jit import njit
from .params import PAPER_ATTITUDE_OBSERVER, ObserverGains, param

__all__ = ["ObserverSpec", "SIGNS", "ndo_update", "sign_coefficient"]

SIGNS = ("stable", "printed")


@dataclass(frozen=True)
class ObserverSpec:
    """The NDO of the position and attitude loops."""

    sign: str = param("stable", "", "stable | printed (the paper's printed, unstable sign)",
                      choices=SIGNS)
    position: ObserverGains = field(default_factory=ObserverGains)
    attitude: ObserverGains = field(default_factory=lambda: PAPER_ATTITUDE_OBSERVER)


def sign_coefficient(sign):
    """``sigma`` of the damping term: -1 for ``"stable"``, +1 for ``"printed"``."""
    return -1.0 if sign == "stable" else 1.0


@njit
def ndo_update(x2, xhat2, dhat, f, bu, R, a1, a2, w1, w2, sigma, dt):
    """One forward-Euler step of the observer; returns ``(xhat2, dhat)`` after ``dt`` (s)."""
    innovation = x2 - xhat2
    dhat_rate = R * R * (a1 * np.tanh(w1 / R * innovation) + sigma * a2 * np.tanh(w2 / R * dhat))
    return xhat2 + dt * (f + bu + dhat), dhat + dt * dhat_rate
