"""Controllers: PID, SMC and NDO-SMC on the same cascade (layer L3).

The registry :data:`CONTROLLERS` maps the command-line names to their descriptions; the gain
tables of a scenario are :class:`ControllerSpecs`. ``smc`` is the NDO-SMC law with the observer
switched off (DESIGN.md, reading 5); it has its own gain tables so that the two can be tuned apart.
"""

from dataclasses import dataclass, field

import numpy as np

from ..observers import ObserverSpec, sign_coefficient
from ..params import (
    PID_ATTITUDE_DEFAULT,
    CommandFilter,
    PIDGains,
    SMCAttitudeGains,
    SMCPositionGains,
    param,
)
from .smc import SWITCHING

__all__ = ["CONTROLLERS", "ControllerSpecs", "PIDSpec", "SMCSpec", "NDOSMCSpec", "pack_gains",
           "controller_code"]

#: name -> one-line description (the names the CLI and scenario files use).
CONTROLLERS = {
    "pid": "cascade PID with integral action, anti-windup and reference feed-forward",
    "smc": "sliding-mode control (exponential / double-power reaching laws), no observer",
    "ndo-smc": "sliding-mode control with the tanh disturbance observer's estimate compensated",
}


def controller_code(name):
    """Index of a controller name in :data:`CONTROLLERS` (the kernels' code)."""
    return list(CONTROLLERS).index(name)


@dataclass(frozen=True)
class PIDSpec:
    """Gains of the cascade PID."""

    position: PIDGains = field(default_factory=PIDGains)
    attitude: PIDGains = field(default_factory=lambda: PID_ATTITUDE_DEFAULT)


@dataclass(frozen=True)
class SMCSpec:
    """Gains of the sliding-mode laws (the paper's values by default)."""

    switching: str = param("sign", "", "sign | sat | tanh", choices=SWITCHING)
    position: SMCPositionGains = field(default_factory=SMCPositionGains)
    attitude: SMCAttitudeGains = field(default_factory=SMCAttitudeGains)


@dataclass(frozen=True)
class NDOSMCSpec(SMCSpec):
    """Sliding-mode gains plus the observer."""

    observer: ObserverSpec = field(default_factory=ObserverSpec)


@dataclass(frozen=True)
class ControllerSpecs:
    """The ``[controllers]`` table of a scenario."""

    pid: PIDSpec = field(default_factory=PIDSpec)
    smc: SMCSpec = field(default_factory=SMCSpec)
    ndo_smc: NDOSMCSpec = param(NDOSMCSpec(), key="ndo-smc")


# Layout of the gain vector handed to the kernels (see cascade.control_step).
G_CODE, G_SWITCH = 0, 1
G_SMC_POS = 2       # c, eps, eta, boundary
G_SMC_ATT = 6       # c, k1, k2, alpha, beta, boundary
G_SIGMA = 12
G_OBS_POS = 13      # R, a1, a2, w1, w2
G_OBS_ATT = 18
G_PID_POS = 23      # kp, ki, kd, i_limit
G_PID_ATT = 27
G_FILTER = 31       # omega, zeta
N_GAINS = 33


def pack_gains(specs: ControllerSpecs, controller: str, command_filter: CommandFilter):
    """Gain vector of one run (shape ``(N_GAINS,)``) for the named controller."""
    smc = specs.ndo_smc if controller == "ndo-smc" else specs.smc
    obs = specs.ndo_smc.observer
    g = np.concatenate([
        [controller_code(controller), SWITCHING.index(smc.switching)],
        smc.position.pack(), smc.attitude.pack(),
        [sign_coefficient(obs.sign)], obs.position.pack(), obs.attitude.pack(),
        specs.pid.position.pack(), specs.pid.attitude.pack(),
        command_filter.pack(),
    ])
    assert g.shape == (N_GAINS,)
    return g
