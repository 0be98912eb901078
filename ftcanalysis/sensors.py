"""What the controller measures: noise, bias and delay on the position, attitude and rates
(layer L2).

``[sensors.position]``, ``[sensors.attitude]`` and ``[sensors.rates]`` each give, per axis, a
Gaussian noise standard deviation and a bias, and one delay (a whole number of control
periods). At every control instant the controller reads ``y = x(t - delay) + bias + noise``
for those states (velocities stay true); the noise is drawn from the run's own sensor generator
(:mod:`ftcanalysis.noise`), seeded from the scenario's seed, so that a run gives the same
numbers whatever the batch. Without
any sensor table the measurement stage is ``ideal`` (``y = x``).
"""

import functools
from dataclasses import dataclass, field

import numpy as np

from ._jit import njit
from .layout import Layout
from .model.state import STATE
from .noise import STREAMS, normal, seed_generator
from .params import param

__all__ = ["SensorAxes", "SensorSpec", "SENSORS", "SLOT", "MEASURED", "measure", "history_rows",
           "start_sensors", "sensor_seed", "MAX_DELAY_STEPS"]

#: The states each sensor table measures (in the order of its per-axis values).
MEASURED = {"position": ("x", "y", "z"), "attitude": ("roll", "pitch", "yaw"),
            "rates": ("roll_rate", "pitch_rate", "yaw_rate")}
#: Longest delay, in control periods.
MAX_DELAY_STEPS = 10_000


@dataclass(frozen=True)
class SensorAxes:
    """One sensor: noise and bias per axis (the states' units: m, rad or rad/s), a delay."""

    noise: tuple[float, ...] = param((0.0, 0.0, 0.0), "state units",
                                     "standard deviation of the noise per axis", length=3, ge=0)
    bias: tuple[float, ...] = param((0.0, 0.0, 0.0), "state units", "bias per axis", length=3)
    delay: float = param(0.0, "s", "delay (a whole number of control periods)", ge=0)

    @property
    def on(self):
        return any(self.noise) or any(self.bias) or self.delay > 0


@dataclass(frozen=True)
class SensorSpec:
    """The position, attitude and rate sensors."""

    position: SensorAxes = field(default_factory=SensorAxes)
    attitude: SensorAxes = field(default_factory=SensorAxes)
    rates: SensorAxes = field(default_factory=SensorAxes)

    @property
    def on(self):
        """Whether any sensor is not ideal."""
        return self.position.on or self.attitude.on or self.rates.on

    def pack(self, dt_control, seed):
        """The :data:`SENSORS` vector: per measured state its index, noise, bias and delay in
        control periods; the generator's seed (0 when no sensor is on: no generator runs)."""
        values = {"seed": float(sensor_seed(seed)) if self.on else 0.0, "rows": 1.0}
        k = 0
        for table, states in MEASURED.items():
            axes = getattr(self, table)
            steps = int(round(axes.delay / dt_control))
            for j, name in enumerate(states):
                values[f"s{k}_state"] = STATE[name]
                values[f"s{k}_noise"] = axes.noise[j]
                values[f"s{k}_bias"] = axes.bias[j]
                values[f"s{k}_delay"] = steps
                values["rows"] = max(values["rows"], steps + 1.0)
                k += 1
        return np.array([values[n] for n in SENSORS], dtype=np.float64)


_N_MEASURED = sum(len(v) for v in MEASURED.values())
#: One measured state's slot: its index in the state, noise, bias, delay (control periods).
SLOT = Layout(("state", "noise", "bias", "delay"))
#: The packed sensors of a run: a slot per measured state, the rows of the delay ring and the
#: generator's seed.
SENSORS = Layout([f"s{k}_{f}" for k in range(_N_MEASURED) for f in SLOT]
                 + ["rows", "seed"])
_SL, _SLOT = SLOT.at, SLOT.size
_SEED, _ROWS = SENSORS["seed"], SENSORS["rows"]
_STREAM = STREAMS["sensors"]


@functools.lru_cache(maxsize=4096)
def sensor_seed(seed):
    """A 31-bit seed of the stage generators from a scenario seed (exact in a float64)."""
    return int(np.random.SeedSequence([int(seed), 0x5E4]).generate_state(1)[0] & 0x7FFFFFFF)


@njit(internal=True)
def start_sensors(sp, g):
    """Start the run's sensor-noise generator ``g`` (:mod:`ftcanalysis.noise`) from its seed."""
    seed_generator(g, int(sp[_SEED]), _STREAM)


@njit(internal=True)
def measure(x, sp, hist, n, y, g):
    """``y``: what the controller reads at control instant ``n`` (0, 1, ...); ``g``: the run's
    noise generator.

    ``hist`` (rows: past control instants, a ring of ``len(hist)`` rows) keeps the true states
    for the delays; states without a sensor are read as they are.
    """
    rows = hist.shape[0]
    row = n % rows
    for i in range(x.shape[0]):
        hist[row, i] = x[i]
        y[i] = x[i]
    for k in range(_N_MEASURED):
        base = k * _SLOT
        i = int(sp[base + _SL.state])
        delay = int(sp[base + _SL.delay])
        # the row of instant n - delay (row 0 before it): (n - delay) % rows without an integer
        # division per measured state (every delay is below rows)
        past = row - delay if row >= delay else row - delay + rows
        past = past if n >= delay else 0
        y[i] = hist[past, i] + sp[base + _SL.bias]
        if sp[base + _SL.noise] > 0.0:
            y[i] += sp[base + _SL.noise] * normal(g)


@njit(internal=True)
def history_rows(sp):
    """Rows of a run's delay ring (``hist`` of :func:`measure`): past control instants kept."""
    return int(sp[_ROWS])
