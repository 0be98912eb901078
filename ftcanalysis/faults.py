"""Actuator faults ``u_i = rho_i U_i + alpha_i f_i`` with an onset time (layer L2).

``U`` is what the controller commands, ``u`` what the rotors deliver: ``rho_i`` in [0, 1] is the
remaining effectiveness, ``f_i`` the bias (N for thrust, N*m for the moments, or channel
accelerations when ``bias_units = "acceleration"``) and ``alpha_i`` (``active``) switches the bias
on. Before ``onset`` the actuators are healthy.
"""

import functools
from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .layout import Layout
from .model.rotors import mix, unmix
from .model.state import INPUT_NAMES
from .params import VehicleParams, param

__all__ = ["FaultSpec", "RotorFault", "apply_fault", "rotor_fault_weight", "FAULT",
           "ROTOR_FAULT", "MAX_ROTOR_FAULTS", "ROTOR_FAULT_KINDS", "ROTOR_FAULT_PROFILES"]

_INPUTS = len(INPUT_NAMES)
#: Most ``[[faults.rotor]]`` entries of a scenario.
MAX_ROTOR_FAULTS = 8
ROTOR_FAULT_KINDS = ("loss", "stuck", "off")
ROTOR_FAULT_PROFILES = ("abrupt", "ramp", "intermittent")


@dataclass(frozen=True)
class RotorFault:
    """A fault of one rotor (with ``[vehicle.rotors]``): what it delivers and when.

    ``loss`` delivers ``effectiveness`` times the (saturated) command, ``stuck`` holds ``value``
    N, ``off`` delivers nothing. ``profile``: ``abrupt`` from ``onset`` on; ``ramp`` (incipient)
    blends from healthy to faulty over ``duration`` s from ``onset``; ``intermittent`` is
    faulty for the first ``duty`` fraction of every ``period`` s from ``onset``.
    """

    rotor: int = param(1, "", "the faulty rotor, 1-4 (see vehicle.rotors)", required=True,
                       ge=1, le=4)
    kind: str = param("loss", "", "loss, stuck or off", choices=ROTOR_FAULT_KINDS)
    effectiveness: float = param(1.0, "", "delivered fraction of the command (loss)",
                                 ge=0, le=1)
    value: float = param(0.0, "N", "thrust the rotor is stuck at (stuck)", ge=0)
    profile: str = param("abrupt", "", "abrupt, ramp or intermittent",
                         choices=ROTOR_FAULT_PROFILES)
    onset: float = param(0.0, "s", "time the fault starts", ge=0)
    duration: float = param(1.0, "s", "length of the ramp (ramp)", gt=0)
    period: float = param(1.0, "s", "period of an intermittent fault", gt=0)
    duty: float = param(0.5, "", "faulty fraction of each period (intermittent)", gt=0, lt=1)


_ROTOR_FIELDS = ("rotor", "kind", "effectiveness", "value", "profile", "onset", "duration",
                 "period", "duty")


@functools.lru_cache(maxsize=1024)
def _rotor_block(fault):
    """A rotor fault's slot of :data:`FAULT` (kind and profile as indices of their choices)."""
    def value(name):
        v = getattr(fault, name)
        return (ROTOR_FAULT_KINDS.index(v) if name == "kind" else
                ROTOR_FAULT_PROFILES.index(v) if name == "profile" else v)

    return np.array([value(n) for n in _ROTOR_FIELDS], dtype=np.float64)
#: The packed fault: effectiveness rho_1..rho_4, applied bias alpha_i f_i in input units (N, N*m)
#: and the onset time (s); then the number of rotor faults and :data:`MAX_ROTOR_FAULTS` slots
#: of their fields (kind and profile as indices of their choices).
FAULT = Layout([f"rho_{i + 1}" for i in range(_INPUTS)]
               + [f"bias_{i + 1}" for i in range(_INPUTS)] + ["onset", "n_rotor"]
               + [f"rf{k}_{f}" for k in range(MAX_ROTOR_FAULTS) for f in _ROTOR_FIELDS])
#: Offsets of a rotor fault's fields within its slot.
ROTOR_FAULT = Layout(_ROTOR_FIELDS)
_RHO, _BIAS, _ONSET = FAULT["rho_1"], FAULT["bias_1"], FAULT["onset"]
_N_ROTOR, _RF0 = FAULT["n_rotor"], FAULT["rf0_rotor"]
_RF, _RF_SIZE = ROTOR_FAULT.at, ROTOR_FAULT.size
_LOSS, _STUCK = ROTOR_FAULT_KINDS.index("loss"), ROTOR_FAULT_KINDS.index("stuck")
_RAMP = ROTOR_FAULT_PROFILES.index("ramp")
_INTERMITTENT = ROTOR_FAULT_PROFILES.index("intermittent")


@dataclass(frozen=True)
class FaultSpec:
    """Fault of the four actuators (thrust, roll, pitch and yaw moments)."""

    rho: tuple[float, ...] = param((1.0, 1.0, 1.0, 1.0), "", "effectiveness of u1..u4",
                                   length=4, ge=0, le=1)
    bias: tuple[float, ...] = param((0.0, 0.0, 0.0, 0.0), "N, N*m, N*m, N*m", "bias f1..f4",
                                    length=4)
    active: tuple[bool, ...] = param((True, True, True, True), "", "alpha1..alpha4", length=4)
    onset: float = param(0.0, "s", "time at which the fault starts", ge=0)
    bias_units: str = param("input", "", "'input': N and N*m; 'acceleration': m/s^2, rad/s^2",
                            choices=("input", "acceleration"))
    rotor: tuple[RotorFault, ...] = param((), "", "faults of single rotors (with "
                                          "vehicle.rotors; see docs/keys.md)")

    @property
    def any(self):
        """Whether any actuator is faulty (an effectiveness below 1 or an active bias)."""
        return any(r != 1.0 for r in self.rho) or any(
            a and b != 0.0 for a, b in zip(self.active, self.bias)) or bool(self.rotor)

    @property
    def first_onset(self):
        """The earliest onset of the virtual-input fault (when it is any) and the rotor faults
        (s); None without faults."""
        virtual = any(r != 1.0 for r in self.rho) or any(
            a and b != 0.0 for a, b in zip(self.active, self.bias))
        onsets = ([self.onset] if virtual else []) + [f.onset for f in self.rotor]
        return min(onsets) if onsets else None

    def bias_input(self, vehicle: VehicleParams):
        """The bias in input units (N, N*m): acceleration biases times mass or inertia."""
        bias = np.asarray(self.bias, dtype=np.float64)
        if self.bias_units == "acceleration":
            bias = bias * np.array([vehicle.mass, vehicle.Ix, vehicle.Iy, vehicle.Iz])
        return bias

    def pack(self, vehicle: VehicleParams):
        """The :data:`FAULT` vector of the kernels."""
        bias = np.asarray(self.active, dtype=np.float64) * self.bias_input(vehicle)
        # in the order of FAULT: rho, bias, onset, n_rotor, then the rotor-fault slots
        head = np.array([*self.rho, *bias, self.onset, len(self.rotor)], dtype=np.float64)
        blocks = [_rotor_block(f) for f in self.rotor]
        blocks += [_rotor_block(RotorFault())] * (MAX_ROTOR_FAULTS - len(blocks))
        return np.concatenate([head, *blocks])


@njit(inline="always")
def apply_fault(t, U, fp, u):
    """Applied inputs ``u`` (shape (4,)) from commanded ``U`` at time ``t`` (s)."""
    faulty = t >= fp[_ONSET]
    for i in range(_INPUTS):   # one loop, no loop in a branch: no reference counting (metrics)
        u[i] = fp[_RHO + i] * U[i] + fp[_BIAS + i] if faulty else U[i]


@njit(internal=True)
def rotor_fault_weight(t, fp, k):
    """How far rotor fault ``k`` is in effect at ``t`` (s): 0 healthy to 1 faulty."""
    base = _RF0 + k * _RF_SIZE
    onset = fp[base + _RF.onset]
    if t < onset:
        return 0.0
    profile = fp[base + _RF.profile]
    if profile == _RAMP:
        return min(1.0, (t - onset) / fp[base + _RF.duration])
    if profile == _INTERMITTENT:
        period = fp[base + _RF.period]
        phase = (t - onset) / period
        return 1.0 if phase - np.floor(phase) < fp[base + _RF.duty] else 0.0
    return 1.0


@njit(internal=True)
def apply_rotor_faults(t, fp, T):
    """Delivered rotor thrusts (N, in place) from the healthy ones ``T`` at ``t`` (s)."""
    for k in range(int(fp[_N_ROTOR])):
        base = _RF0 + k * _RF_SIZE
        w = rotor_fault_weight(t, fp, k)
        if w == 0.0:
            continue
        i = int(fp[base + _RF.rotor]) - 1
        kind = fp[base + _RF.kind]
        faulty = (fp[base + _RF.effectiveness] * T[i] if kind == _LOSS else
                  fp[base + _RF.value] if kind == _STUCK else 0.0)
        T[i] = (1.0 - w) * T[i] + w * faulty


_V = Layout.of(VehicleParams).at


# compiled into the kernel: as a call (numba 0.68.1, LLVM on a Zen 5 CPU) it counted the
# references to four of its arrays at every step (tests/test_kernel_ir.py)
@njit(internal=True, inline="always")
def rotor_chain(t, U, veh, fp, beta, first, Tc, Tr, Ud):
    """The rotors between the commanded and the delivered virtual inputs, one step.

    ``Tc = M^-1 U`` (commanded rotor thrusts, N); each saturates to ``[0, thrust_max]``, passes
    the rotor faults at ``t`` (s) and the motor lag: ``Tr += beta (target - Tr)`` with
    ``beta = 1 - exp(-dt / time_constant)`` (the exact step of a first-order lag; 1 without
    lag), or ``Tr = target`` on the ``first`` step (the motors start at the first command).
    ``Ud = M Tr`` are the delivered virtual inputs. Returns a bit mask of the saturated rotors.
    """
    unmix(U, veh, Tc)
    tmax = veh[_V.rotors_thrust_max]
    saturated = 0
    for i in range(4):
        target = Tc[i]
        if target < 0.0:
            target = 0.0
            saturated |= 1 << i
        elif target > tmax:
            target = tmax
            saturated |= 1 << i
        Ud[i] = target
    apply_rotor_faults(t, fp, Ud)
    for i in range(4):
        if first:
            Tr[i] = Ud[i]
        else:
            Tr[i] += beta * (Ud[i] - Tr[i])
    mix(Tr, veh, Ud)
    return saturated
