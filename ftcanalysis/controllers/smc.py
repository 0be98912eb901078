"""Sliding-mode control of the paper, with and without the disturbance observer (layer L3).

With ``e = q_d - q`` and ``s = e' + c e`` on a channel ``q'' = f + b U + D``:

* position, exponential reaching law ``s' = -eps sw(s) - eta s``::

      b U = q_d'' - f - Dhat + c e' + eps sw(s) + eta s

* attitude, double-power reaching law ``s' = -k1 |s|^alpha sw(s) - k2 |s|^beta sw(s)``::

      b U = q_d'' - f - Dhat + c e' + k1 |s|^alpha sw(s) + k2 |s|^beta sw(s)

``sw`` is the paper's ``sign`` by default, or ``sat(s / boundary)`` or ``tanh(s / boundary)``.
``ndo-smc`` compensates the tanh observer's estimate ``Dhat`` (:mod:`ftcanalysis.observers`,
advanced once per control instant after the laws); ``smc`` is the same law with ``Dhat = 0``
(the paper's "SMC" baseline), with its own gain tables so that the two can be tuned apart.
"""

from dataclasses import dataclass, field

import numpy as np

from .._jit import njit
from ..components import Layout, LinearLaw
from ..model.dynamics import VEHICLE, channel_drag
from ..model.state import CHANNELS, STATE
from ..fastmath import tanh_inplace
from ..observers import ObserverSpec, reachable_range, sign_coefficient
from ..params import SMCAttitudeGains, SMCPositionGains, param
from ..trajectory import REFERENCE
from .allocation import allocate
from .cascade import (
    CASCADE_OUTPUTS,
    FILTER_STATE,
    CascadeController,
    attitude_references,
    cascade_layout,
)

__all__ = ["SWITCHING", "SMC", "NDOSMC", "SMCSpec", "NDOSMCSpec", "switch", "position_law",
           "attitude_law"]

SWITCHING = ("sign", "sat", "tanh")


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


@njit
def switch(s, kind, boundary):
    """Switching function: 0 sign, 1 saturation, 2 tanh (boundary layer ``boundary``)."""
    if kind == 0:
        return np.sign(s)
    if kind == 1:
        return min(1.0, max(-1.0, s / boundary))
    return np.tanh(s / boundary)


@njit(internal=True)
def position_law(e, edot, acc_ref, f, dhat, c, eps, eta, kind, boundary):
    """``(b U, s)`` of the exponential-reaching-law position SMC."""
    s = edot + c * e
    return acc_ref - f - dhat + c * edot + eps * switch(s, kind, boundary) + eta * s, s


@njit(internal=True)
def attitude_law(e, edot, acc_ref, f, dhat, c, k1, k2, alpha, beta, kind, boundary):
    """``(b U, s)`` of the double-power-reaching-law attitude SMC."""
    s = edot + c * e
    sw = switch(s, kind, boundary)
    mag = abs(s)
    root = np.sqrt(mag)          # once for both powers
    reach = k1 * _power(mag, alpha, root) + k2 * _power(mag, beta, root)
    return acc_ref - f - dhat + c * edot + reach * sw, s


@njit(inline="always")
def _power(x, p, root):
    """``x ** p`` for ``x >= 0``, with the paper's exponents 1.5 and 0.5 through ``root``, the
    square root of ``x``."""
    if p == 0.5:
        return root
    if p == 1.5:
        return x * root
    return x ** p


# Layouts. SMC's are prefixes of NDO-SMC's, so that one compiled cascade serves both.
_SMC_STATE = FILTER_STATE
_NDO_STATE = FILTER_STATE + Layout([f"xhat_{c}" for c in CHANNELS]
                                   + [f"Dhat_{c}" for c in CHANNELS])
#: The observers' tanh slots: their twelve arguments, then zeros up to 16, a multiple of the
#: eight values a step of the vectorised loop takes with 512-bit vectors (with twelve the last
#: four were a scalar remainder loop; NDO-SMC's throughput 1.02-1.06 times as high there with
#: both kernels at the same time, 1.00 alternating, and 0.99-1.02 compiled for 256-bit
#: vectors, which take four: docs/performance.md).
_TANH_SLOTS = 16
#: NDO-SMC's work slots (after its state): the observer's two tanh arguments (then values), the
#: zeros after them and the drift ``f`` of each channel, so that the tanh are one vectorised loop.
_NDO_WORK = Layout([f"tanh_innovation_{c}" for c in CHANNELS]
                   + [f"tanh_estimate_{c}" for c in CHANNELS]
                   + [f"tanh_zero_{k}" for k in range(_TANH_SLOTS - 2 * len(CHANNELS))]
                   + [f"drift_{c}" for c in CHANNELS])
#: The quotients of the vehicle's parameters in the drift ``f`` of each channel
#: (:func:`ftcanalysis.model.dynamics.drift_terms`), packed after the cascade's gains so that
#: the step does not divide them at every control instant (the same bits: Python divides in
#: float64 as the step did).
_DRIFT = Layout(["drift_drag_x", "drift_drag_y", "drift_drag_z", "drift_gyro_roll",
                 "drift_damp_roll", "drift_gyro_pitch", "drift_damp_pitch", "drift_gyro_yaw",
                 "drift_damp_yaw"])
_SMC_PARAMS = cascade_layout(SMCSpec) + _DRIFT
#: NDO-SMC's gains vector: the cascade's, the drift's quotients, then the quotients of each
#: observer's gains that its step would otherwise divide at every control instant.
_OBSERVER_QUOTIENTS = ("w1_over_R", "w2_over_R", "R_squared")
_NDO_PARAMS = cascade_layout(NDOSMCSpec) + _DRIFT + Layout(
    [f"observer_{loop}_{q}" for loop in ("position", "attitude") for q in _OBSERVER_QUOTIENTS])
_SMC_OUTPUTS = CASCADE_OUTPUTS + Layout([f"s_{c}" for c in CHANNELS])
_NDO_OUTPUTS = _SMC_OUTPUTS + Layout([f"Dhat_{c}" for c in CHANNELS])
for _short, _long in ((_SMC_STATE, _NDO_STATE), (cascade_layout(SMCSpec), _NDO_PARAMS),
                      (_SMC_OUTPUTS, _NDO_OUTPUTS)):
    assert _long.names[:_short.size] == _short.names
# where each step finds the drift's quotients (after gains of different lengths)
_SMC_DRIFT, _NDO_DRIFT = _SMC_PARAMS["drift_drag_x"], _NDO_PARAMS["drift_drag_x"]


def _drift_quotients(vehicle):
    """The values of :data:`_DRIFT` (``drift_terms``' divisions, in its order of operations)."""
    v, m = vehicle, vehicle.mass
    return np.array([-v.K1 / m, -v.K2 / m, -v.K3 / m, (v.Iy - v.Iz) / v.Ix, v.K4 / v.Ix,
                     (v.Iz - v.Ix) / v.Iy, v.K5 / v.Iy, (v.Ix - v.Iy) / v.Iz, v.K6 / v.Iz])
_Z, _P, _O = (_NDO_STATE + _NDO_WORK).at, _NDO_PARAMS.at, _NDO_OUTPUTS.at
_F = FILTER_STATE.at
_S, _R, _V = STATE.at, REFERENCE.at, VEHICLE.at


@njit(inline="always")
def _position_channel(i, f, dhat, y, ref, p, out, kind):
    e = ref[_R.x + i] - y[_S.x + i]
    edot = ref[_R.vx + i] - y[_S.vx + i]
    bu, s = position_law(e, edot, ref[_R.ax + i], f, dhat, p[_P.position_c], p[_P.position_eps],
                         p[_P.position_eta], kind, p[_P.position_boundary])
    out[_O.bU_x + i] = bu
    out[_O.s_x + i] = s


@njit(inline="always")
def _attitude_channel(j, f, dhat, value, rate, acc, y, p, veh, out, kind):
    e = value - y[_S.roll + j]
    edot = rate - y[_S.roll_rate + j]
    bu, s = attitude_law(e, edot, acc, f, dhat, p[_P.attitude_c], p[_P.attitude_k1],
                         p[_P.attitude_k2], p[_P.attitude_alpha], p[_P.attitude_beta], kind,
                         p[_P.attitude_boundary])
    out[_O.bU_roll + j] = bu
    out[_O.U2 + j] = bu * veh[_V.Ix + j]
    out[_O.roll_cmd + j] = value
    out[_O.s_roll + j] = s


@njit(inline="always")
def _sliding_laws(y, ref, cs, p, veh, dt, out, f, dhat):
    """The sliding-mode cascade with the estimates ``dhat`` (a 6-tuple; zeros for SMC).

    The channels are written out rather than looped over so that the tuples are indexed by
    constants (a tuple indexed in a loop, or a flag tested in every channel, costs a third of
    the step or more).
    """
    kind = int(p[_P.switching])
    _position_channel(0, f[0], dhat[0], y, ref, p, out, kind)
    _position_channel(1, f[1], dhat[1], y, ref, p, out, kind)
    _position_channel(2, f[2], dhat[2], y, ref, p, out, kind)
    thrust, roll_raw, pitch_raw = allocate(out[_O.bU_x], out[_O.bU_y], out[_O.bU_z],
                                           y[_S.yaw], veh[_V.mass])
    out[_O.U1] = thrust
    value, rate, acc = attitude_references(roll_raw, pitch_raw, y[_S.roll], y[_S.pitch], ref,
                                           cs, p[_P.filter_omega], p[_P.filter_zeta], dt)
    _attitude_channel(0, f[3], dhat[3], value[0], rate[0], acc[0], y, p, veh, out, kind)
    _attitude_channel(1, f[4], dhat[4], value[1], rate[1], acc[1], y, p, veh, out, kind)
    _attitude_channel(2, f[5], dhat[5], value[2], rate[2], acc[2], y, p, veh, out, kind)


@njit(inline="always")
def _drift(y, p, at, g):
    """``drift_terms(y, veh)`` from the quotients packed at ``p[at:]`` (:data:`_DRIFT`) and the
    gravity ``g`` (m/s^2): the same numbers, no division."""
    vx, vy, vz = y[_S.vx], y[_S.vy], y[_S.vz]
    pr, qr, rr = y[_S.roll_rate], y[_S.pitch_rate], y[_S.yaw_rate]
    return (p[at] * vx, p[at + 1] * vy, p[at + 2] * vz - g,
            p[at + 3] * qr * rr - p[at + 4] * pr, p[at + 5] * pr * rr - p[at + 6] * qr,
            p[at + 7] * pr * qr - p[at + 8] * rr)


@njit(inline="always")
def _observer_tanh(y, cs, p):
    """The observers' twelve tanh (:func:`tanh_inplace`) of ``w1 / R (v - xhat)`` and ``w2 / R
    Dhat``, into the work slots (with the zeros after them, :data:`_TANH_SLOTS`). They need
    only the state at the start of the step, so the step computes them first: their latency
    then overlaps the sliding-mode laws."""
    for i in range(6):
        q = _P.observer_position_w1_over_R if i < 3 else _P.observer_attitude_w1_over_R
        cs[_Z.tanh_innovation_x + i] = p[q] * (y[_S.vx + i] - cs[_Z.xhat_x + i])
        cs[_Z.tanh_estimate_x + i] = p[q + 1] * cs[_Z.Dhat_x + i]
    tanh_inplace(cs, _Z.tanh_innovation_x, _TANH_SLOTS)


@njit(inline="always")
def _observe(cs, p, out, f, sigma, dt):
    """Advance the observers of the six channels by one forward-Euler step of ``dt`` (s):
    ``xhat' = f + b U + Dhat``, ``Dhat' = R^2 [a1 tanh(w1 / R (v - xhat)) + sigma a2 tanh(w2 / R
    Dhat)]`` (:mod:`ftcanalysis.observers`; the tanh from :func:`_observer_tanh`); the outputs
    ``Dhat_*`` are the estimates before the step."""
    cs[_Z.drift_x], cs[_Z.drift_y], cs[_Z.drift_z] = f[0], f[1], f[2]
    cs[_Z.drift_roll], cs[_Z.drift_pitch], cs[_Z.drift_yaw] = f[3], f[4], f[5]
    for i in range(6):
        o = _P.observer_position_R if i < 3 else _P.observer_attitude_R
        q = _P.observer_position_w1_over_R if i < 3 else _P.observer_attitude_w1_over_R
        a1, a2 = p[o + 1], p[o + 2]
        dhat = cs[_Z.Dhat_x + i]
        out[_O.Dhat_x + i] = dhat
        rate = p[q + 2] * (a1 * cs[_Z.tanh_innovation_x + i]
                           + sigma * a2 * cs[_Z.tanh_estimate_x + i])
        cs[_Z.xhat_x + i] = cs[_Z.xhat_x + i] + dt * (cs[_Z.drift_x + i] + out[_O.bU_x + i] + dhat)
        cs[_Z.Dhat_x + i] = dhat + dt * rate


@njit
def smc_step(t, y, ref, cs, p, veh, dt, out):
    """One control instant of SMC (the Controller step signature)."""
    _sliding_laws(y, ref, cs, p, veh, dt, out, _drift(y, p, _SMC_DRIFT, veh[_V.g]),
                  (0.0, 0.0, 0.0, 0.0, 0.0, 0.0))


@njit
def ndo_smc_step(t, y, ref, cs, p, veh, dt, out):
    """One control instant of NDO-SMC: the observers' tanh, the laws with the estimates, then
    the observers' step."""
    f = _drift(y, p, _NDO_DRIFT, veh[_V.g])
    if cs[_F.started] == 0.0:
        for i in range(6):
            cs[_Z.xhat_x + i] = y[_S.vx + i]
    _observer_tanh(y, cs, p)
    dhat = (cs[_Z.Dhat_x], cs[_Z.Dhat_y], cs[_Z.Dhat_z], cs[_Z.Dhat_roll], cs[_Z.Dhat_pitch],
            cs[_Z.Dhat_yaw])
    _sliding_laws(y, ref, cs, p, veh, dt, out, f, dhat)
    sigma = -1.0 if p[_P.observer_sign] == 0.0 else 1.0
    _observe(cs, p, out, f, sigma, dt)


class SMC(CascadeController):
    """Sliding-mode control without the observer."""

    name = "smc"
    description = "sliding-mode control (exponential / double-power reaching laws), no observer"
    Params = SMCSpec
    state = _SMC_STATE
    outputs = _SMC_OUTPUTS
    step = smc_step

    @classmethod
    def layout(cls):
        return _SMC_PARAMS

    @classmethod
    def pack(cls, scenario):
        return np.concatenate([super().pack(scenario), _drift_quotients(scenario.vehicle)])

    @classmethod
    def _static(cls, scenario, ch):
        """The law's linear part, switching terms dropped (inputs q, q')."""
        spec = cls.params(scenario)
        a = channel_drag(ch, scenario.vehicle)
        if ch in CHANNELS[:3]:
            p = spec.position
            return np.array([[-p.c * p.eta, a - (p.c + p.eta)]])
        return np.array([[0.0, a - spec.attitude.c]])

    @classmethod
    def linearize(cls, scenario, ch):
        """Position ``U = a q' - (c + eta) q' - c eta q``; attitude ``U = a q' - c q'``."""
        return LinearLaw.static(cls._static(scenario, ch))

    @classmethod
    def _tracker_static(cls, scenario, ch):
        a = channel_drag(ch, scenario.vehicle)
        c = cls.params(scenario).attitude.c
        return np.array([[0.0, c, 1.0, 0.0, a - c]])       # U = r'' + a q' + c (r' - q')

    @classmethod
    def linear_tracker(cls, scenario, ch):
        return LinearLaw.static(cls._tracker_static(scenario, ch))

    @classmethod
    def capacity(cls, scenario, ch):
        """Position: unlimited; attitude: until the ultimate error bound reaches the tilt."""
        if ch in CHANNELS[:3]:
            return np.inf
        a = cls.params(scenario).attitude
        r = a.c * scenario.divergence.tilt
        return a.k1 * r ** a.alpha + a.k2 * r ** a.beta


class NDOSMC(SMC):
    """Sliding-mode control with the tanh disturbance observer's estimate compensated."""

    name = "ndo-smc"
    description = "sliding-mode control with the tanh disturbance observer's estimate compensated"
    Params = NDOSMCSpec
    state = _NDO_STATE
    work = _NDO_WORK
    outputs = _NDO_OUTPUTS
    step = ndo_smc_step

    @classmethod
    def layout(cls):
        return _NDO_PARAMS

    @classmethod
    def pack(cls, scenario):
        obs = cls.params(scenario).observer
        quotients = [(g.w1 / g.R, g.w2 / g.R, g.R * g.R) for g in (obs.position, obs.attitude)]
        return np.concatenate([super().pack(scenario), np.ravel(quotients)])

    @classmethod
    def _observer(cls, scenario, ch):
        obs = cls.params(scenario).observer
        gains = obs.position if ch in CHANNELS[:3] else obs.attitude
        return gains, sign_coefficient(obs.sign)

    @classmethod
    def _observer_dynamics(cls, scenario, ch):
        """``(A, k)`` of the linearised observer states ``(xhat, Dhat)``, ``k = R a1 w1``."""
        o, sigma = cls._observer(scenario, ch)
        k = o.R * o.a1 * o.w1
        return np.array([[0.0, 0.0], [-k, sigma * o.R * o.a2 * o.w2]]), k

    @classmethod
    def linearize(cls, scenario, ch):
        """The SMC law plus the linearised observer, fed with the commanded ``U``.

        ``xhat' = -a v + U + Dhat`` with ``U = static(q, v) - Dhat``;
        ``Dhat' = k (v - xhat) + sigma R a2 w2 Dhat``, ``k = R a1 w1``.
        """
        static = cls._static(scenario, ch)
        a = channel_drag(ch, scenario.vehicle)
        A, k = cls._observer_dynamics(scenario, ch)
        B = np.array([[static[0, 0], static[0, 1] - a], [0.0, k]])
        return LinearLaw(A, B, np.array([[0.0, -1.0]]), static, ("xhat", "Dhat"))

    @classmethod
    def linear_tracker(cls, scenario, ch):
        static = cls._tracker_static(scenario, ch)
        a = channel_drag(ch, scenario.vehicle)
        A, k = cls._observer_dynamics(scenario, ch)
        B = np.array([static[0] + np.array([0, 0, 0, 0, -a]), [0, 0, 0, 0, k]])
        return LinearLaw(A, B, np.array([[0.0, -1.0]]), static, ("xhat", "Dhat"))

    @classmethod
    def capacity(cls, scenario, ch):
        """The observer's reachable range in the run's duration."""
        return reachable_range(scenario.duration, cls._observer(scenario, ch)[0])
