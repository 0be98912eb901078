"""External disturbances, per channel, as accelerations (layer L2).

Every kind becomes a list of sine terms ``A sin(omega t + phase)`` that are zero before ``start``:
``sine``; ``cosine`` (phase + pi/2); ``constant`` and ``step`` (omega = 0, phase = pi/2; a step is a
constant with a start time); ``noise``: band-limited noise made of :data:`NOISE_TERMS` sines with
frequencies drawn uniformly in (0, band] and random phases, each of amplitude
``A sqrt(2 / NOISE_TERMS)`` so that the RMS is ``A``. The draws come from
``numpy.random.default_rng([seed, index])``: the same seed gives the same noise, and it can be
evaluated at any time (RK4 stages) without storing a signal.
"""

from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .layout import Layout
from .model.state import CHANNEL_INDEX, CHANNELS
from .params import param

__all__ = ["Disturbance", "KINDS", "NOISE_TERMS", "terms", "evaluate", "N_TERM_FIELDS", "TERM"]

KINDS = ("sine", "cosine", "constant", "step", "noise")
NOISE_TERMS = 32
#: Columns of a term row: channel, amplitude, omega, phase, start.
#: A term row: channel index, amplitude, omega (rad/s), phase (rad), start (s).
TERM = Layout(("channel", "amplitude", "omega", "phase", "start"))
N_TERM_FIELDS = TERM.size
_T = TERM.at


@dataclass(frozen=True)
class Disturbance:
    """One disturbance signal added to one channel's acceleration."""

    channel: str = param(None, "", "x | y | z | roll | pitch | yaw", choices=CHANNELS,
                         required=True)
    kind: str = param(None, "", " | ".join(KINDS), choices=KINDS, required=True)
    amplitude: float = param(None, "m/s^2 or rad/s^2", "amplitude (RMS for noise)",
                             required=True)
    omega: float = param(0.0, "rad/s", "angular frequency of sine / cosine", ge=0)
    phase: float = param(0.0, "rad", "phase of sine / cosine")
    start: float = param(0.0, "s", "time before which the signal is zero", ge=0)
    band: float = param(5.0, "rad/s", "upper band edge of noise", gt=0)


def terms(disturbances, seed=0):
    """Sine-term table of a list of disturbances.

    Parameters
    ----------
    disturbances : sequence of Disturbance
    seed : int
        Seed of the noise draws.

    Returns
    -------
    ndarray, shape (n_terms, 5)
        Rows ``(channel index, amplitude, omega, phase, start)``.
    """
    rows = []
    for index, dist in enumerate(disturbances):
        ch = CHANNEL_INDEX[dist.channel]
        if dist.kind == "sine":
            rows.append((ch, dist.amplitude, dist.omega, dist.phase, dist.start))
        elif dist.kind == "cosine":
            rows.append((ch, dist.amplitude, dist.omega, dist.phase + np.pi / 2, dist.start))
        elif dist.kind in ("constant", "step"):
            rows.append((ch, dist.amplitude, 0.0, np.pi / 2, dist.start))
        else:  # noise
            rng = np.random.default_rng([seed, index])
            omegas = rng.uniform(0.0, dist.band, NOISE_TERMS)
            phases = rng.uniform(0.0, 2 * np.pi, NOISE_TERMS)
            amp = dist.amplitude * np.sqrt(2.0 / NOISE_TERMS)
            rows.extend((ch, amp, w, p, dist.start) for w, p in zip(omegas, phases))
    return np.array(rows, dtype=np.float64).reshape(-1, N_TERM_FIELDS)


@njit(inline="always")
def evaluate(t, table, d):
    """Disturbance accelerations ``d`` (shape (6,)) at time ``t`` (s) from a term table."""
    for i in range(6):
        d[i] = 0.0
    for k in range(table.shape[0]):
        if t >= table[k, _T.start]:
            d[int(table[k, _T.channel])] += table[k, _T.amplitude] * np.sin(
                table[k, _T.omega] * t + table[k, _T.phase])
