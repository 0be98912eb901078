"""Actuator faults ``u_i = rho_i U_i + alpha_i f_i`` with an onset time (layer L2).

``U`` is what the controller commands, ``u`` what the rotors deliver: ``rho_i`` in [0, 1] is the
remaining effectiveness, ``f_i`` the bias (N for thrust, N*m for the moments, or channel
accelerations when ``bias_units = "acceleration"``) and ``alpha_i`` (``active``) switches the bias
on. Before ``onset`` the actuators are healthy.
"""

from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .layout import Layout
from .model.state import INPUT_NAMES
from .params import VehicleParams, param

__all__ = ["FaultSpec", "apply_fault", "FAULT"]

_INPUTS = len(INPUT_NAMES)
#: The packed fault: effectiveness rho_1..rho_4, applied bias alpha_i f_i in input units (N, N*m)
#: and the onset time (s).
FAULT = Layout([f"rho_{i + 1}" for i in range(_INPUTS)]
               + [f"bias_{i + 1}" for i in range(_INPUTS)] + ["onset"])
_RHO, _BIAS, _ONSET = FAULT["rho_1"], FAULT["bias_1"], FAULT["onset"]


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

    @property
    def any(self):
        """Whether any actuator is faulty (an effectiveness below 1 or an active bias)."""
        return any(r != 1.0 for r in self.rho) or any(
            a and b != 0.0 for a, b in zip(self.active, self.bias))

    def bias_input(self, vehicle: VehicleParams):
        """The bias in input units (N, N*m): acceleration biases times mass or inertia."""
        bias = np.asarray(self.bias, dtype=np.float64)
        if self.bias_units == "acceleration":
            bias = bias * np.array([vehicle.mass, vehicle.Ix, vehicle.Iy, vehicle.Iz])
        return bias

    def pack(self, vehicle: VehicleParams):
        """The :data:`FAULT` vector of the kernels."""
        bias = np.asarray(self.active, dtype=np.float64) * self.bias_input(vehicle)
        values = {"onset": self.onset}
        for i in range(_INPUTS):
            values[f"rho_{i + 1}"], values[f"bias_{i + 1}"] = self.rho[i], bias[i]
        return np.array([values[n] for n in FAULT], dtype=np.float64)


@njit
def apply_fault(t, U, fp, u):
    """Applied inputs ``u`` (shape (4,)) from commanded ``U`` at time ``t`` (s)."""
    if t >= fp[_ONSET]:
        for i in range(_INPUTS):
            u[i] = fp[_RHO + i] * U[i] + fp[_BIAS + i]
    else:
        for i in range(_INPUTS):
            u[i] = U[i]
