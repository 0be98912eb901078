"""Scenario records, the built-in scenarios, TOML loading and validation (layer L4).

A scenario file starts from ``paper-nominal`` (or the built-in that ``base`` names) and changes
only what it sets; ``[[disturbances]]`` replaces the base's list. ``--set`` overrides use dotted
keys with TOML values (``faults.rho[1]=0.5``). Every problem is reported as one line
``source: key: message`` before any work starts.
"""

import copy
import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

from ._config import (
    ConfigError,
    build,
    check,
    format_value,
    line_safe,
    merge,
    parse_key,
    read_toml_file,
    set_key,
    to_dict,
)
from .controllers import ControllerTable
from .disturbances import Disturbance
from .faults import FaultSpec
from .params import CommandFilter, VehicleParams, param
from .sensors import MAX_DELAY_STEPS, SensorSpec
from .wind import WindSpec
from .trajectory import TrajectorySpec

__all__ = ["Scenario", "DivergenceLimits", "ControlSpec", "BUILTINS", "builtin_names",
           "load_scenario", "parse_overrides", "ConfigError", "MAX_STEPS"]

#: Upper bound on the time steps of one run (duration / dt).
MAX_STEPS = 20_000_000


@dataclass(frozen=True)
class DivergenceLimits:
    """When a run counts as diverged (it is stopped there, with a status and a time)."""

    tilt: float = param(math.pi / 2, "rad", "largest |roll| or |pitch|", gt=0, le=math.pi)
    position_error: float = param(10.0, "m", "largest distance from the reference", gt=0)


@dataclass(frozen=True)
class ControlSpec:
    """When the controller runs: every ``1 / rate`` s, with the commands held in between."""

    rate: float = param(0.0, "Hz", "control rate; 0 runs the controller at every integration "
                                   "step (1 / dt)", ge=0)


@dataclass(frozen=True)
class Scenario:
    """Everything one run needs besides the controller's name."""

    name: str = param("paper-nominal", "", "scenario name", required=True)
    description: str = param("", "", "one-line description")
    duration: float = param(40.0, "s", "simulated time", gt=0)
    dt: float = param(0.001, "s", "integration step (and control period unless control.rate)",
                      gt=0)
    transient: float = param(10.0, "s", "start of the after-transient metrics (or the fault "
                                        "onset when it is later)", ge=0)
    seed: int = param(0, "", "seed of random disturbances", ge=0, le=2**63 - 1)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    trajectory: TrajectorySpec = field(default_factory=TrajectorySpec)
    faults: FaultSpec = field(default_factory=FaultSpec)
    disturbances: tuple[Disturbance, ...] = ()
    disturbance_scale: float = param(1.0, "", "factor on every disturbance amplitude", ge=0)
    controllers: ControllerTable = field(default_factory=ControllerTable)
    control: ControlSpec = field(default_factory=ControlSpec)
    command_filter: CommandFilter = field(default_factory=CommandFilter)
    sensors: SensorSpec = field(default_factory=SensorSpec)
    wind: WindSpec = field(default_factory=WindSpec)
    divergence: DivergenceLimits = field(default_factory=DivergenceLimits)

    @property
    def n_steps(self):
        """Number of control steps, ``round(duration / dt)``."""
        return int(round(self.duration / self.dt))

    @property
    def steady_from(self):
        """Start of the after-transient metrics (s): ``transient``, or the fault onset when
        there is a fault and it starts later."""
        onset = self.faults.first_onset
        return self.transient if onset is None else max(self.transient, onset)

    @property
    def control_every(self):
        """Integration steps per control period (1 unless ``control.rate`` is set)."""
        if self.control.rate == 0.0:
            return 1
        return max(1, int(round(1.0 / self.control.rate / self.dt)))

    @property
    def scaled_disturbances(self):
        """The disturbances with their amplitudes multiplied by ``disturbance_scale``."""
        if self.disturbance_scale == 1.0:
            return self.disturbances
        return tuple(replace(d, amplitude=d.amplitude * self.disturbance_scale)
                     for d in self.disturbances)

    def to_dict(self):
        """TOML-shaped dict of the whole scenario."""
        return to_dict(self)


def _paper_disturbances():
    # Paper: d1 = 0.1 sin(0.5t), d2 = 0.15 cos(0.3t), d3 = 0.2 sin(0.4t), d4 = 0.1 sin(0.6t),
    # d5 = 0.12 cos(0.5t), d6 = 0.18 sin(0.7t).
    table = (("x", "sine", 0.1, 0.5), ("y", "cosine", 0.15, 0.3), ("z", "sine", 0.2, 0.4),
             ("roll", "sine", 0.1, 0.6), ("pitch", "cosine", 0.12, 0.5),
             ("yaw", "sine", 0.18, 0.7))
    return [{"channel": c, "kind": k, "amplitude": a, "omega": w} for c, k, a, w in table]


_PAPER_FAULT = {
    "faults": {"rho": [0.8, 0.7, 0.75, 0.65], "bias": [0.5, 0.3, 0.4, 0.2],
               "active": [True, True, True, True]},
    "disturbances": _paper_disturbances(),
}

#: name -> (description, overrides of paper-nominal)
BUILTINS = {
    "paper-nominal": ("the paper's vehicle, gains and helix (40 s), no faults, no disturbances",
                      {}),
    "step-nominal": ("from rest at the origin to a hover set-point at (1, 1, 1) m, 20 s, healthy",
                     {"duration": 20.0,
                      "trajectory": {"kind": "hover", "position": [1.0, 1.0, 1.0]}}),
    "paper-fault": ("the paper's faults and six sinusoidal disturbances; biases read literally "
                    "in N and N*m", _PAPER_FAULT),
    "paper-fault-accel": ("paper-fault with the biases read as channel accelerations "
                          "(m/s^2, rad/s^2)",
                          merge(_PAPER_FAULT, {"faults": {"bias_units": "acceleration"}})),
    "paper-fault-printed": ("paper-fault-accel with the observer sign as printed in the paper "
                            "(unstable)",
                            merge(_PAPER_FAULT, {
                                "faults": {"bias_units": "acceleration"},
                                "controllers": {"ndo-smc": {"observer": {"sign": "printed"}}}})),
}


def builtin_names():
    """Names of the built-in scenarios, in the order ``ftc scenarios`` lists them."""
    return list(BUILTINS)


#: The rotor chain of the rotor scenarios: an x quadrotor with 0.225 m arms, 6 N rotors (about
#: twice the 2.94 N each needs at hover) and a 20 ms motor lag.
_ROTORS = {"layout": "x", "arm": 0.225, "yaw_coefficient": 0.016, "thrust_max": 6.0,
           "time_constant": 0.02}
BUILTINS.update({
    "rotor-loss": ("the paper's helix on an x quadrotor whose rotor 1 drops to 70 % "
                   "effectiveness at 5 s", {
                       "vehicle": {"rotors": _ROTORS}, "transient": 10.0,
                       "faults": {"rotor": [{"rotor": 1, "kind": "loss", "effectiveness": 0.7,
                                             "onset": 5.0}]}}),
    "gusty-hover": ("hover at (0, 0, 1) m in a 3 m/s wind along x with moderate Dryden "
                    "turbulence (sigma 1.5, 1.5, 0.75 m/s; L 200, 200, 50 m; V 5 m/s)",
                    {"duration": 40.0,
                     "trajectory": {"kind": "hover", "position": [0.0, 0.0, 1.0]},
                     "wind": {"kind": "dryden", "mean": [3.0, 0.0, 0.0],
                              "sigma": [1.5, 1.5, 0.75], "length": [200.0, 200.0, 50.0],
                              "airspeed": 5.0}}),
    "noisy-helix": ("the paper's helix with noisy sensors: position 1 cm, attitude 0.5 deg, "
                    "rates 1 deg/s (standard deviations per axis)",
                    {"sensors": {"position": {"noise": [0.01, 0.01, 0.01]},
                                 "attitude": {"noise": [0.0087, 0.0087, 0.0087]},
                                 "rates": {"noise": [0.0175, 0.0175, 0.0175]}}}),
    "rotor-out": ("hover at (0, 0, 1) m on an x quadrotor whose rotor 1 stops at 5 s",
                  {"vehicle": {"rotors": _ROTORS}, "duration": 20.0,
                   "trajectory": {"kind": "hover", "position": [0.0, 0.0, 1.0]},
                   "faults": {"rotor": [{"rotor": 1, "kind": "off", "onset": 5.0}]}}),
})


def _builtin_dict(name):
    description, overrides = BUILTINS[name]
    base = to_dict(Scenario())
    return copy.deepcopy(merge(base, {**overrides, "name": name, "description": description}))


def parse_overrides(items, source="--set"):
    """``["faults.rho[1]=0.5", ...]`` -> list of (key text, tokens, value).

    Values are TOML (``[1, 1, 1, 1]``, ``0.5``, ``true``, ``"sat"``); a value that is not TOML is
    taken as a bare string (``sign=printed``).
    """
    parsed, problems = [], []
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            problems.append(f"{source}: {format_value(item)}: must be KEY=VALUE")
            continue
        try:
            tokens = parse_key(key)
        except ValueError as exc:
            problems.append(f"{source}: {line_safe(key)}: {exc}")
            continue
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        parsed.append((key, tokens, value))
    if problems:
        raise ConfigError(problems)
    return parsed


#: Most disturbance entries of a scenario (each is a term of every step of the kernel).
MAX_DISTURBANCES = 1000


def _read_toml(path):
    return read_toml_file(path, "no such file or built-in scenario"
                          + _closest_builtin(str(path)))[0]


def _closest_builtin(name):
    import difflib

    close = difflib.get_close_matches(name, builtin_names(), n=1, cutoff=0.5)
    return f"; did you mean '{close[0]}'?" if close else ""


def _scenario_dict(name_or_path, seen=()):
    """(merged dict, source label) of a built-in name or a scenario file."""
    if name_or_path in BUILTINS:
        return _builtin_dict(name_or_path), name_or_path
    path = Path(name_or_path)
    if path.suffix != ".toml" and not path.exists():
        raise ConfigError([f"{name_or_path}: unknown scenario"
                           + (_closest_builtin(name_or_path)
                              or f" (built-ins: {', '.join(builtin_names())})")])
    data = _read_toml(path)
    source = str(path)
    base_name = data.pop("base", "paper-nominal")
    data.setdefault("name", path.stem)      # a file without a name is named after itself
    count = len(data.get("disturbances", ())) if isinstance(data.get("disturbances"), list) else 0
    if count > MAX_DISTURBANCES:            # before each entry is validated
        raise ConfigError([f"{source}: disturbances: {count} entries; at most "
                           f"{MAX_DISTURBANCES}"])
    problems = [f"{source}: {k}: {m}" for k, m in check(Scenario, data)]
    if not isinstance(base_name, str):
        problems.append(f"{source}: base: must be a string (got {format_value(base_name)})")
    if problems:
        raise ConfigError(problems)
    if base_name in BUILTINS:
        base = _builtin_dict(base_name)
    else:
        base_path = (path.parent / base_name).resolve()
        if base_path in seen:
            raise ConfigError([f"{source}: base: circular reference ({base_name})"])
        try:
            base, _ = _scenario_dict(str(base_path), seen + (path.resolve(),))
        except ConfigError as exc:
            raise ConfigError([f"{source}: base: {format_value(base_name)} is not a built-in "
                               f"scenario or a valid scenario file"] + exc.problems) from None
    base.pop("description", None)
    return merge(base, {"description": "", **data}), source


def load_scenario(name_or_path, overrides=()):
    """Load a scenario by built-in name or TOML path, with ``--set`` style overrides.

    Parameters
    ----------
    name_or_path : str or Path
        A name from :data:`BUILTINS` or a path to a scenario TOML file.
    overrides : sequence of str or of (key, tokens, value)
        ``"key=value"`` strings (parsed with :func:`parse_overrides`) or parsed triples.

    Returns
    -------
    Scenario

    Raises
    ------
    ConfigError
        With one line per problem, naming the file (or ``--set``) and the key.
    """
    data, source = _scenario_dict(str(name_or_path))
    items = [o for o in overrides if not isinstance(o, str)]
    items += parse_overrides([o for o in overrides if isinstance(o, str)])
    problems = []
    for key, tokens, value in items:
        try:
            set_key(data, tokens, value)
        except KeyError as exc:
            problems.append(f"--set: {line_safe(key)}: {exc.args[0]}")
    if problems:
        raise ConfigError(problems)
    set_keys = [key for key, _, _ in items]
    for key, message in check(Scenario, data):
        origin = "--set" if any(key.startswith(k.split("[")[0]) for k in set_keys) else source
        problems.append(f"{origin}: {key}: {message}")
    if problems:
        raise ConfigError(problems)
    scenario = build(Scenario, data)
    problems = [f"{source if not set_keys else source + ' with --set'}: {k}: {m}"
                for k, m in _cross_check(scenario)]
    if problems:
        raise ConfigError(problems)
    return scenario


def _cross_check(s):
    problems = []
    if s.dt > s.duration / 10:
        problems.append(("dt", f"must be at most duration / 10 = {s.duration / 10:g} "
                               f"(got {s.dt:g})"))
    elif s.duration / s.dt > MAX_STEPS:     # a float: dt = 5e-324 gives inf, not an error
        problems.append(("dt", f"duration / dt must be at most {MAX_STEPS} steps "
                               f"(got {s.duration / s.dt:.4g})"))
    if s.control.rate > 0.0:
        steps = 1.0 / s.control.rate / s.dt     # (rate * dt can underflow to 0)
        if not math.isfinite(steps) or steps > s.duration / s.dt * (1 + 1e-9):
            problems.append(("control.rate", f"must be at least 1 / duration = "
                                             f"{1 / s.duration:g} Hz (got {s.control.rate:g} Hz)"))
        elif steps < 1.0 - 1e-9 or abs(steps - round(steps)) > 1e-9 * steps:
            problems.append(("control.rate", f"must make the control period 1 / rate a whole "
                                             f"number of steps dt = {s.dt:g} s, at most "
                                             f"1 / dt = {1 / s.dt:g} Hz (got {s.control.rate:g}"
                                             f" Hz: {steps:.6g} steps)"))
    rotors = s.vehicle.rotors
    if rotors.layout != "none" and 4 * rotors.thrust_max <= s.vehicle.mass * s.vehicle.g:
        problems.append(("vehicle.rotors.thrust_max",
                         f"four rotors of {rotors.thrust_max:g} N cannot lift m g = "
                         f"{s.vehicle.mass * s.vehicle.g:.4g} N: must be above "
                         f"{s.vehicle.mass * s.vehicle.g / 4:.4g} N"))
    from .faults import MAX_ROTOR_FAULTS

    dt_control = s.dt * s.control_every if not problems else s.dt   # (a valid control rate)
    for table in ("position", "attitude", "rates") if not problems else ():
        delay = getattr(s.sensors, table).delay
        steps = delay / dt_control
        if steps > MAX_DELAY_STEPS:
            problems.append((f"sensors.{table}.delay", f"at most {MAX_DELAY_STEPS} control "
                                                       f"periods (got {steps:.6g})"))
        elif abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            problems.append((f"sensors.{table}.delay",
                             f"must be a whole number of control periods of {dt_control:g} s "
                             f"(got {delay:g} s: {steps:.6g} periods)"))

    if s.faults.rotor and rotors.layout == "none":
        problems.append(("faults.rotor", "needs vehicle.rotors (layout x or plus)"))
    if len(s.faults.rotor) > MAX_ROTOR_FAULTS:
        problems.append(("faults.rotor", f"{len(s.faults.rotor)} entries; at most "
                                         f"{MAX_ROTOR_FAULTS}"))
    return problems

