"""Sliding-mode laws of the paper (layer L3).

With ``e = q_d - q`` and ``s = e' + c e`` on a channel ``q'' = f + b U + D``:

* position, exponential reaching law ``s' = -eps sw(s) - eta s``::

      b U = q_d'' - f - Dhat + c e' + eps sw(s) + eta s

* attitude, double-power reaching law ``s' = -k1 |s|^alpha sw(s) - k2 |s|^beta sw(s)``::

      b U = q_d'' - f - Dhat + c e' + k1 |s|^alpha sw(s) + k2 |s|^beta sw(s)

``sw`` is the paper's ``sign`` by default, or ``sat(s / boundary)`` or ``tanh(s / boundary)``.
``Dhat`` is the observer's estimate for NDO-SMC and zero for plain SMC.
"""

import numpy as np

from .._jit import njit

__all__ = ["SWITCHING", "switch", "position_law", "attitude_law"]

SWITCHING = ("sign", "sat", "tanh")


@njit
def switch(s, kind, boundary):
    """Switching function: 0 sign, 1 saturation, 2 tanh (boundary layer ``boundary``)."""
    if kind == 0:
        return np.sign(s)
    if kind == 1:
        return min(1.0, max(-1.0, s / boundary))
    return np.tanh(s / boundary)


@njit
def position_law(e, edot, acc_ref, f, dhat, c, eps, eta, kind, boundary):
    """``(b U, s)`` of the exponential-reaching-law position SMC."""
    s = edot + c * e
    return acc_ref - f - dhat + c * edot + eps * switch(s, kind, boundary) + eta * s, s


@njit
def attitude_law(e, edot, acc_ref, f, dhat, c, k1, k2, alpha, beta, kind, boundary):
    """``(b U, s)`` of the double-power-reaching-law attitude SMC."""
    s = edot + c * e
    sw = switch(s, kind, boundary)
    mag = abs(s)
    reach = k1 * _power(mag, alpha) + k2 * _power(mag, beta)
    return acc_ref - f - dhat + c * edot + reach * sw, s


@njit
def _power(x, p):
    """``x ** p`` for ``x >= 0``, with the paper's exponents 1.5 and 0.5 through ``sqrt``."""
    if p == 0.5:
        return np.sqrt(x)
    if p == 1.5:
        return x * np.sqrt(x)
    return x ** p
