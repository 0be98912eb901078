"""The tanh nonlinear disturbance observer (NDO) of one second-order channel (layer L3).

For ``q'' = f + b U + D`` the observer tracks the channel's rate ``x2 = q'`` (DESIGN.md,
reading 2)::

    xhat2' = f + b U + Dhat
    Dhat'  = R^2 [a1 tanh(w1 / R (x2 - xhat2)) + sigma a2 tanh(w2 / R Dhat)]

with ``sigma = -1`` for the stable form (the toolkit's default) and ``sigma = +1`` for the sign
printed in the paper, whose linearisation has trace ``+R a2 w2 > 0`` (unstable; DESIGN.md,
reading 1). Linearised, the stable form gives ``Dhat / D = R a1 w1 / (s^2 + R a2 w2 s + R a1 w1)``.
The observer runs at the control rate and is discretised with forward Euler (in NDO-SMC's step,
:mod:`ftcanalysis.controllers.smc`).
"""

from dataclasses import dataclass, field

import numpy as np

from .params import PAPER_ATTITUDE_OBSERVER, ObserverGains, param

__all__ = ["ObserverSpec", "SIGNS", "sign_coefficient", "reach_time",
           "reachable_range"]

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


def reach_time(D, gains):
    """Least time (s) for the estimate to reach ``|D|`` from 0 (``inf`` if it never does).

    ``T = I(Y) / (R w2)`` with ``Y = w2 |D| / R`` and ``I(Y) = int_0^Y dy / (a1 - a2 tanh y)``:
    ``(exp(2Y) - 1) / (4 a) + Y / (2 a)`` for ``a1 = a2 = a``, otherwise
    ``Y / (a1 + a2) + a2 / (a1^2 - a2^2) ln(((a1 - a2) e^{2Y} + a1 + a2) / (2 a1))`` (partial
    fractions in ``u = e^{2Y}``), finite for ``a1 < a2`` only below ``Y = artanh(a1 / a2)``.
    """
    R, a, b, w2 = gains.R, gains.a1, gains.a2, gains.w2
    D = abs(D)
    if not np.isfinite(D):
        return np.inf
    Y = w2 * D / R
    if np.isclose(a, b, rtol=1e-12, atol=0):
        if Y > 350:
            return np.inf
        integral = np.expm1(2 * Y) / (4 * a) + Y / (2 * a)
    elif a > b:
        log = 2 * Y + np.log(((a - b) + (a + b) * np.exp(-2 * Y)) / (2 * a))
        integral = Y / (a + b) + b / (a * a - b * b) * log
    else:
        if Y >= np.arctanh(a / b):
            return np.inf
        log = np.log(((a - b) * np.exp(2 * Y) + (a + b)) / (2 * a))
        integral = Y / (a + b) + b / (a * a - b * b) * log
    return float(integral / (R * w2))


def reachable_range(duration, gains):
    """Largest ``|D|`` the estimate can reach from 0 within ``duration`` (s)."""
    from scipy.optimize import brentq

    if gains.a1 < gains.a2 and not np.isclose(gains.a1, gains.a2, rtol=1e-12, atol=0):
        hi = gains.R / gains.w2 * np.arctanh(gains.a1 / gains.a2)   # asymptote of the bound
        return float(brentq(lambda d: min(reach_time(d, gains), 1e300) - duration, 0.0, hi,
                            xtol=1e-12))
    hi = 1.0
    while reach_time(hi, gains) < duration:
        hi *= 2.0
    return float(brentq(lambda d: min(reach_time(d, gains), 1e300) - duration, 0.0, hi,
                        xtol=1e-12))
