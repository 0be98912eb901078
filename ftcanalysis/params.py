"""Vehicle parameters and controller / observer gains (layer L0).

Frozen dataclasses, one per concept, with the unit and the admissible range of every field in the
field's metadata (read by :mod:`ftcanalysis._config` to validate scenario files). The defaults are
the values printed in the paper (``../shared/paper.md``); PID gains, switching boundary layers and
the command filter are not given there and are the toolkit's documented choices.

Each dataclass has a ``pack()`` method returning a float64 vector in the order of its fields; the
compiled kernels index those vectors with the ``*_FIELDS`` tuples defined here.
"""

import functools
from dataclasses import astuple, dataclass, field

import numpy as np

__all__ = [
    "param",
    "VehicleParams",
    "RotorSpec",
    "ROTOR_LAYOUTS",
    "SMCPositionGains",
    "SMCAttitudeGains",
    "ObserverGains",
    "PIDGains",
    "CommandFilter",
    "PAPER_VEHICLE",
]


def param(default, unit="", doc="", **rules):
    """A dataclass field with a unit, a description and validation rules.

    Parameters
    ----------
    default : object
        Default value.
    unit : str
        SI unit of the value ("" for dimensionless).
    doc : str
        One-line description.
    **rules
        Any of ``gt``, ``ge``, ``lt``, ``le`` (bounds), ``choices`` (allowed strings),
        ``length`` (tuple length), ``key`` (the TOML key when it differs from the attribute).
    """
    return field(default=default, metadata={"unit": unit, "doc": doc, **rules})


class _Packable:
    def pack(self):
        """The fields as a float64 vector, in declaration order."""
        return np.array(astuple(self), dtype=np.float64)


#: Rotor layouts: ``none`` (no rotor chain: the virtual inputs act directly), ``x`` and ``plus``.
ROTOR_LAYOUTS = ("none", "x", "plus")


@dataclass(frozen=True)
class RotorSpec(_Packable):
    """The four rotors, the mixer between them and the virtual inputs, their limits and lag.

    Rotors are numbered 1-4 counterclockwise seen from above, body x forward and y left: ``x``
    layout 1 front-left, 2 back-left, 3 back-right, 4 front-right (arms at 45 degrees); ``plus``
    layout 1 front, 2 left, 3 back, 4 right. Rotors 1 and 3 give a yaw moment of
    ``+yaw_coefficient * T``, rotors 2 and 4 of ``-yaw_coefficient * T``.
    """

    layout: str = param("none", "", "none (no rotor chain), x or plus", choices=ROTOR_LAYOUTS)
    arm: float = param(0.225, "m", "distance of each rotor from the centre", gt=0)
    yaw_coefficient: float = param(0.016, "m", "yaw moment per unit thrust", gt=0)
    thrust_max: float = param(6.0, "N", "largest thrust of a rotor (limits [0, thrust_max])",
                              gt=0)
    time_constant: float = param(0.0, "s", "first-order motor lag (0: instantaneous)", ge=0)


@dataclass(frozen=True)
class VehicleParams(_Packable):
    """Rigid-body quadcopter parameters (the paper's parameter table) and its rotors."""

    mass: float = param(1.2, "kg", "mass m", gt=0)
    g: float = param(9.8, "m/s^2", "gravity acceleration", gt=0)
    Ix: float = param(0.0091, "kg*m^2", "moment of inertia about body x", gt=0)
    Iy: float = param(0.0096, "kg*m^2", "moment of inertia about body y", gt=0)
    Iz: float = param(0.0189, "kg*m^2", "moment of inertia about body z", gt=0)
    K1: float = param(0.01, "N*s/m", "drag coefficient x", ge=0)
    K2: float = param(0.012, "N*s/m", "drag coefficient y", ge=0)
    K3: float = param(0.019, "N*s/m", "drag coefficient z", ge=0)
    K4: float = param(0.0022, "N*m*s/rad", "drag moment coefficient roll", ge=0)
    K5: float = param(0.0024, "N*m*s/rad", "drag moment coefficient pitch", ge=0)
    K6: float = param(0.0031, "N*m*s/rad", "drag moment coefficient yaw", ge=0)
    rotors: RotorSpec = field(default_factory=RotorSpec)

    def pack(self):
        """The fields as a float64 vector (the rotors flattened last, the layout as its index
        in :data:`ROTOR_LAYOUTS`)."""
        return _vehicle_layout().pack(self)


@functools.cache
def _vehicle_layout():
    from .layout import Layout

    return Layout.of(VehicleParams)


@dataclass(frozen=True)
class SMCPositionGains(_Packable):
    """Position sliding-mode law with the exponential reaching law ``s' = -eps sw(s) - eta s``."""

    c: float = param(1.5, "1/s", "sliding surface slope, s = e' + c e", gt=0)
    eps: float = param(0.5, "m/s^2", "switching gain", gt=0)
    eta: float = param(1.2, "1/s", "exponential reaching gain", gt=0)
    boundary: float = param(0.05, "m/s", "boundary layer width for sat / tanh switching", gt=0)


@dataclass(frozen=True)
class SMCAttitudeGains(_Packable):
    """Attitude sliding-mode law with the double-power reaching law.

    ``s' = -k1 |s|^alpha sw(s) - k2 |s|^beta sw(s)``.
    """

    c: float = param(2.0, "1/s", "sliding surface slope", gt=0)
    k1: float = param(1.0, "(rad/s)^(1-alpha)/s", "gain of the |s|^alpha term", gt=0)
    k2: float = param(0.8, "(rad/s)^(1-beta)/s", "gain of the |s|^beta term", gt=0)
    alpha: float = param(1.5, "", "exponent > 1", gt=1)
    beta: float = param(0.5, "", "exponent in (0, 1)", gt=0, lt=1)
    boundary: float = param(0.05, "rad/s", "boundary layer width for sat / tanh switching", gt=0)


@dataclass(frozen=True)
class ObserverGains(_Packable):
    """Gains of the tanh nonlinear disturbance observer of one loop (all positive)."""

    R: float = param(10.0, "1/s", "tracking-differentiator speed factor", gt=0)
    a1: float = param(1.0, "", "gain of the innovation term", gt=0)
    a2: float = param(1.0, "", "gain of the damping term", gt=0)
    w1: float = param(2.0, "", "slope of the innovation tanh", gt=0)
    w2: float = param(2.0, "", "slope of the damping tanh", gt=0)


#: The paper's attitude observer gains.
PAPER_ATTITUDE_OBSERVER = ObserverGains(R=15.0, a1=1.2, a2=1.2, w1=2.5, w2=2.5)


@dataclass(frozen=True)
class PIDGains(_Packable):
    """PID gains of one loop, in acceleration units per unit of error.

    The attitude loop's output is multiplied by the axis inertia to give a moment; the position
    loop's output is a virtual acceleration. The integral term is clamped to ``±i_limit``
    (anti-windup by clamping, as simple-pid does). The position defaults put the error poles of
    ``s^3 + kd s^2 + kp s + ki`` at -1 and -1 ± 1j rad/s.
    """

    kp: float = param(4.0, "1/s^2", "proportional gain", ge=0)
    ki: float = param(2.0, "1/s^3", "integral gain", ge=0)
    kd: float = param(3.0, "1/s", "derivative gain", ge=0)
    i_limit: float = param(3.0, "m/s^2 or rad/s^2", "clamp of the integral term", ge=0)


#: Documented PID attitude defaults: poles of s^3 + 20 s^2 + 150 s + 250
#: (about -2.28 and -8.86 ± 5.58j rad/s).
PID_ATTITUDE_DEFAULT = PIDGains(kp=150.0, ki=250.0, kd=20.0, i_limit=100.0)


@dataclass(frozen=True)
class CommandFilter(_Packable):
    """Second-order command filter giving desired roll/pitch and their first two derivatives.

    ``a'' = omega^2 (a_raw - a) - 2 zeta omega a'``; the attitude loops track ``a`` and use
    ``a'`` and ``a''`` as feed-forward.
    """

    omega: float = param(40.0, "rad/s", "natural frequency", gt=0)
    zeta: float = param(1.0, "", "damping ratio", gt=0)


PAPER_VEHICLE = VehicleParams()
