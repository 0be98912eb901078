"""Units of every output name, declared once: trace columns, metrics, sweep columns (layer L5).

The names themselves come from their layouts (:data:`~ftcanalysis.kernel.TRACE_BASE`,
:data:`~ftcanalysis.metrics.METRIC_NAMES`, :func:`~ftcanalysis.batch.store.store_columns`); this
module gives each one its unit and a short meaning, for the JSON outputs (``units``) and for the
generated column reference (``docs/outputs.md``).
"""

import re

from .model.state import CHANNELS, INPUT_NAMES

__all__ = ["trace_unit", "trace_meaning", "metric_unit", "metric_meaning", "nested_units",
           "INPUT_UNITS"]

_POS = CHANNELS[:3]
#: Units of the four inputs (thrust, then the roll, pitch and yaw moments).
INPUT_UNITS = dict(zip(INPUT_NAMES, ("N", "N m", "N m", "N m")))
_EFFORT = dict(zip(INPUT_NAMES, ("N² s", "N² m² s", "N² m² s", "N² m² s")))
_CHATTER = dict(zip(INPUT_NAMES, ("N/s", "N m/s", "N m/s", "N m/s")))


def _by_channel(ch, position, attitude):
    return position if ch in _POS else attitude


#: ``(pattern, unit of a position channel, unit of an attitude channel, meaning)`` per family of
#: trace columns; ``{c}`` is the channel.
_TRACE = (
    (r"t", "s", "s", "time"),
    (r"(?P<c>x|y|z|roll|pitch|yaw)", "m", "rad", "position or Euler angle"),
    (r"v(?P<c>x|y|z)", "m/s", "m/s", "velocity"),
    (r"(?P<c>roll|pitch|yaw)_rate", "rad/s", "rad/s", "Euler angle rate"),
    (r"(?P<c>x|y|z)_ref", "m", "m", "position reference"),
    (r"(?P<c>roll|pitch|yaw)_cmd", "rad", "rad", "attitude command (filtered)"),
    (r"D_(?P<c>\w+)", "m/s²", "rad/s²", "lumped disturbance (what the nominal model leaves out)"),
    (r"Dhat_(?P<c>\w+)", "m/s²", "rad/s²", "the observer's estimate of D"),
    (r"d_ext_(?P<c>\w+)", "m/s²", "rad/s²", "external disturbance injected (with wind, x, y and "
                                             "z include its drag acceleration K W / m)"),
    (r"s_(?P<c>\w+)", "m/s", "rad/s", "sliding variable"),
    (r"bU_(?P<c>\w+)", "m/s²", "rad/s²", "virtual control (acceleration) of the channel"),
)


def trace_unit(name):
    """Unit of a trace column ('' for a plugin's own outputs, which its docs give)."""
    return _trace(name)[0]


def trace_meaning(name):
    """What a trace column holds."""
    return _trace(name)[1]


def _trace(name):
    m = re.fullmatch(r"U([1-4])", name)
    if m:
        return INPUT_UNITS[f"u{m.group(1)}"], "commanded input (controller output)"
    m = re.fullmatch(r"u[1-4]", name)
    if m:
        return INPUT_UNITS[name], "applied input after the fault, u = ρ U + α f"
    m = re.fullmatch(r"(?P<state>\w+)_meas", name)
    if m:
        unit, _ = _trace(m.group("state"))
        return unit, f"{m.group('state')} as the controller read it (sensors: noise, bias, delay)"
    m = re.fullmatch(r"wind_(?P<c>x|y|z)", name)
    if m:
        return "m/s", f"wind velocity along inertial {m.group('c')} (mean and turbulence)"
    m = re.fullmatch(r"T([1-4])(_cmd)?", name)
    if m:
        return "N", (f"rotor {m.group(1)}'s thrust: " + ("commanded, M⁻¹ U (before its limits)"
                                                        if m.group(2) else "delivered"))
    for pattern, pos, att, meaning in _TRACE:
        m = re.fullmatch(pattern, name)
        if m:
            ch = m.groupdict().get("c", "x")
            return _by_channel(ch if ch in CHANNELS else "x", pos, att), meaning
    return "", "a controller's own output"


def metric_unit(name):
    """Unit of a flat metric name (``rmse_x``, ``after_transient_chattering_u1``, ...)."""
    return _metric(name)[0]


def metric_meaning(name):
    """What a flat metric name measures."""
    return _metric(name)[1]


def _metric(name):
    from .metrics import AFTER

    window = "after the transient" if name.startswith(AFTER) else "over the run"
    base = name[len(AFTER):] if name.startswith(AFTER) else name
    if base == "rmse_3d":
        return "m", f"3-D position RMSE {window}"
    kind, _, tail = base.rpartition("_")
    if kind == "rmse":
        return _by_channel(tail, "m", "rad"), f"RMSE of {tail} {window}"
    if kind == "max_error":
        return "m", f"largest |error| of {tail} {window}"
    if kind == "control_effort":
        return _EFFORT[tail], f"∑ U² dt of input {tail[1]} {window}"
    if kind == "chattering":
        return _CHATTER[tail], f"total variation per second of input {tail[1]} {window}"
    if kind == "overshoot":
        return "%", f"overshoot of {tail} (% of the step)"
    if kind == "settling_time":
        return "s", f"settling time of {tail} (2 % band)"
    if kind == "rise_time":
        return "s", f"rise time of {tail} (10 % to 90 %)"
    if kind == "rotor_saturated_fraction":
        return "fraction", (f"fraction of the run's steps rotor {tail}'s command lies outside "
                    "[0, thrust_max] (runs with vehicle.rotors)")
    if kind == "rotor_thrust_peak":
        return "N", f"largest thrust rotor {tail} delivers over the run (runs with vehicle.rotors)"
    raise KeyError(f"unknown metric {name!r}")


def nested_units():
    """Units in the shape of a run's JSON ``metrics`` (see :func:`ftcanalysis.metrics.nested`),
    with ``t_end`` and ``after_transient_from``: the ``units`` of the JSON outputs."""
    def window():
        return {"rmse": {c: _by_channel(c, "m", "rad") for c in CHANNELS}, "rmse_3d": "m",
                "max_error": {c: "m" for c in _POS}, "control_effort": dict(_EFFORT),
                "chattering": dict(_CHATTER)}

    metrics = window()
    metrics.update({"overshoot_percent": {c: "%" for c in _POS},
                    "settling_time": {c: "s" for c in _POS}, "rise_time": {c: "s" for c in _POS},
                    "after_transient": window(),
                    "rotors": {"saturated_fraction": {str(k): "fraction" for k in range(1, 5)},
                               "thrust_peak": {str(k): "N" for k in range(1, 5)}}})
    return {"t_end": "s", "after_transient_from": "s", "metrics": metrics}
