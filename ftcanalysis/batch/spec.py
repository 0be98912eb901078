"""Sweep files: parsing, validation and the list of runs they define (layer L7).

A sweep is a base scenario, overrides (``[set]``), axes over any scenario key and Monte-Carlo
seeds; its runs are the cartesian product of the axes (or ``samples`` random draws of them)
times the seeds times the controllers. Every problem is found before anything runs and is
reported as ``file: key: message``.
"""

import copy
import difflib
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._config import (ConfigError, build, check, format_value, line_safe, parse_key,
                       read_toml_file, rebuild, set_key)
from ..controllers import (
    controller_names,
    is_registered,
    load_plugin,
    source_key,
    unknown_controller,
)
from ..scenarios import BUILTINS, Scenario, _cross_check, _scenario_dict

__all__ = ["SweepSpec", "load_sweep", "case_table", "case_scenario", "touched_tables",
           "AXIS_FORMS", "MAX_RUNS", "SWEEP_KEYS", "shipped_sweeps", "resolve_sweep"]

AXIS_FORMS = ("linspace", "logspace", "values")
_SLUG = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,99}$")
MAX_RUNS = 5_000_000
#: Largest seed (the store keeps seeds as SQLite integers; a sweep adds up to ``seeds``).
MAX_SEED = 2**62
#: The keys of a sweep file: type, unit, default and meaning (``docs/keys.md`` is made from it).
SWEEP_KEYS = {
    "name": (str, "", "the file's name", "the sweep's name and default output folder "
             "reports/sweeps/NAME (letters, digits, '.', '_', '-')"),
    "description": (str, "", "", "one line for the page and ftc sweeps"),
    "base": (str, "", "paper-nominal", "built-in scenario or scenario file (relative to "
             "the sweep file)"),
    "controllers": (list, "", "every registered one", "controller names"),
    "plugins": (list, "", "[]", "plugin files that register controllers (relative to the "
                "sweep file)"),
    "failure_threshold": (float, "m", "0.5", "a run fails when it diverges or its rmse_3d "
                          "exceeds this"),
    "seeds": (int, "", "1", "runs of every case with scenario seeds seed, seed + 1, ..."),
    "seed": (int, "", "0", "first scenario seed"),
    "samples": (int, "", "", "draw this many random cases from the axes instead of their "
                "cartesian product"),
    "sample_seed": (int, "", "0", "seed of the random draws of samples"),
    "set": (dict, "", "{}", "overrides of the base, as with --set KEY=VALUE"),
    "axes": (dict, "", "{}", "scenario key = [values] | { linspace = [a, b, n] } | "
             "{ logspace = [a, b, n] } | { values = [...] }"),
}
_TOP = {key: kind for key, (kind, *_) in SWEEP_KEYS.items()}


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep.

    Attributes
    ----------
    name, description : str
    source : str
        The file it came from.
    base : dict
        Full scenario table (base with ``[set]`` applied).
    axes : tuple of (str, tuple)
        Axis key and its values, in file order.
    controllers : tuple of str
    seeds : int
        Monte-Carlo repetitions; run ``k`` of a case uses scenario seed ``seed + k``.
    seed : int
    failure_threshold : float
        Position RMSE (m) above which an ``ok`` run counts as failed.
    cases : tuple of tuple
        The axis values of every case, in order.
    text : str
        The sweep file as read (for the manifest).
    """

    name: str
    description: str
    source: str
    base: dict
    axes: tuple
    controllers: tuple
    seeds: int
    seed: int
    failure_threshold: float
    cases: tuple
    text: str

    @property
    def axis_keys(self):
        return tuple(k for k, _ in self.axes)

    def runs(self):
        """Every run as ``(case, seed, controller)``, in the canonical order."""
        return [(c, self.seed + k, ctrl) for c in range(len(self.cases))
                for k in range(self.seeds) for ctrl in self.controllers]

    def scenario_dict(self, case, seed):
        """Scenario table of one case and seed."""
        return case_table(self.base, self.axis_keys, self.cases[case], seed)

    def digest(self):
        """Hash of everything that defines the runs' results (the store is keyed by it)."""
        from ..metrics import METRIC_NAMES

        doc = {"base": self.base, "axes": self.axes, "controllers": self.controllers,
               "seeds": self.seeds, "seed": self.seed, "cases": self.cases,
               "sources": [source_key(c) for c in self.controllers],
               "metrics": METRIC_NAMES}       # a store of other columns cannot be resumed
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def case_table(base, axis_keys, values, seed):
    """Scenario table of a sweep's base with one case's axis values and a seed.

    The top-level tables the axis keys lie in are copies; the others are ``base``'s own (a
    copy of the whole base cost three quarters of a case's table and scenario): read the
    table, never change it in place.
    """
    data = dict(base)
    for top in touched_tables(axis_keys):
        if top in data:
            data[top] = copy.deepcopy(data[top])
    for key, value in zip(axis_keys, values):
        set_key(data, parse_key(key), value)
    data["seed"] = seed
    return data


def touched_tables(axis_keys):
    """The top-level keys of a scenario table that ``axis_keys`` (key paths) lie in, in order."""
    return tuple(dict.fromkeys(parse_key(key)[0] for key in axis_keys))


def case_scenario(base_scenario, table, axis_keys):
    """The :class:`~ftcanalysis.scenarios.Scenario` of a case's ``table``
    (:func:`case_table`), given ``base_scenario``, the sweep's base table built: only the
    tables the axis keys lie in and the seed are built again (the same scenario as building
    the whole table)."""
    return rebuild(base_scenario, table, touched_tables(axis_keys) + ("seed",))


def _overlapping_axes(source, axes):
    """Axes that set the same value: equal keys after normalising indices (``rho[01]`` is
    ``rho[1]``), or one key inside the other (``faults.rho`` and ``faults.rho[1]``). The later
    axis would silently win over the earlier one."""
    problems = []
    tokens = [(key, parse_key(key)) for key, _ in axes]
    for i, (a, ta) in enumerate(tokens):
        for b, tb in tokens[:i]:
            n = min(len(ta), len(tb))
            if ta[:n] == tb[:n]:
                problems.append(_problem(source, f"axes.{a}", f"sets what axes.{b} sets "
                                         "(the same key, or one inside the other): keep one"))
    return problems


def _problem(source, key, message):
    return f"{source}: {line_safe(key)}: {message}"


def _axis_values(source, key, spec):
    where = f"axes.{key}"
    if isinstance(spec, list):
        values = spec
    elif isinstance(spec, dict):
        unknown = [k for k in spec if k not in AXIS_FORMS]
        if unknown or len(spec) != 1:
            bad = unknown[0] if unknown else ", ".join(spec) or "(empty)"
            close = difflib.get_close_matches(str(bad), AXIS_FORMS, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ConfigError([_problem(source, where, f"must be a list or one of "
                                        f"{{{', '.join(AXIS_FORMS)} = ...}} (got {bad}){hint}")])
        form, args = next(iter(spec.items()))
        if form == "values":
            values = args
            if not isinstance(values, list):
                raise ConfigError([_problem(source, f"{where}.values", "must be an array")])
        else:
            ok = (isinstance(args, list) and len(args) == 3
                  and all(isinstance(a, (int, float)) and not isinstance(a, bool)
                          for a in args)
                  and all(math.isfinite(a) for a in args))
            if not ok or not float(args[2]).is_integer() or args[2] < 1:
                raise ConfigError([_problem(source, f"{where}.{form}",
                                            f"must be [start, stop, count] with count >= 1 "
                                            f"(got {format_value(args)})")])
            if form == "logspace" and (args[0] <= 0 or args[1] <= 0):
                raise ConfigError([_problem(source, f"{where}.logspace",
                                            "start and stop must be > 0")])
            n = int(args[2])
            if n > MAX_RUNS:
                raise ConfigError([_problem(source, f"{where}.{form}", f"count {n}: at most "
                                            f"{MAX_RUNS} values")])
            grid = (np.linspace(args[0], args[1], n) if form == "linspace"
                    else np.geomspace(args[0], args[1], n))
            values = [float(v) for v in grid]
    else:
        raise ConfigError([_problem(source, where, f"must be a list of values or a table "
                                    f"(got {format_value(spec)})")])
    if not values:
        raise ConfigError([_problem(source, where, "axis is empty")])
    if len(values) > MAX_RUNS:
        raise ConfigError([_problem(source, where, f"{len(values)} values: at most {MAX_RUNS}")])
    return tuple(values)


def _read(path):
    return read_toml_file(path, "no such sweep file")


def _check_top(source, data):
    problems = []
    for key, value in data.items():
        if key not in _TOP:
            close = difflib.get_close_matches(key, list(_TOP), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            problems.append(_problem(source, key, "unknown key" + hint))
            continue
        want = _TOP[key]
        if want is float:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) \
                and math.isfinite(value)
        elif want is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        else:
            ok = isinstance(value, want)
        if not ok:
            kind = {float: "a finite number", int: "an integer", str: "a string",
                    list: "an array", dict: "a table"}[want]
            problems.append(_problem(source, key, f"must be {kind} (got {format_value(value)})"))
    return problems


def shipped_sweeps():
    """``{name: path}`` of the sweep files shipped with the package (``ftc sweeps``)."""
    here = Path(__file__).resolve().parent.parent
    for folder in (here / "sweeps", here.parent / "sweeps"):     # installed, or source tree
        files = sorted(folder.glob("*.toml")) if folder.is_dir() else []
        if files:
            return {f.stem: f for f in files}
    return {}


def resolve_sweep(path_or_name):
    """The file of a sweep given as a path, or as the name of a shipped sweep."""
    text = str(path_or_name)
    shipped = shipped_sweeps()
    if not Path(text).exists() and not text.endswith(".toml") and text in shipped:
        return shipped[text]
    if not Path(text).exists() and not text.endswith(".toml"):
        close = difflib.get_close_matches(text, list(shipped), n=1, cutoff=0.5)
        hint = (f"; did you mean '{close[0]}'?" if close else
                f" (shipped: {', '.join(shipped)})" if shipped else "")
        raise ConfigError([f"{text}: no such sweep file or shipped sweep{hint}"])
    return Path(text)


def load_sweep(path):
    """Read and validate a sweep file, or a shipped sweep by name (see :func:`shipped_sweeps`).

    Returns
    -------
    SweepSpec

    Raises
    ------
    ConfigError
        One line per problem, naming the file and the key.
    """
    path = resolve_sweep(path)
    source = str(path)
    data, text = _read(path)
    problems = _check_top(source, data)
    data.setdefault("name", Path(path).stem)    # a file without a name is named after itself
    if isinstance(data["name"], str) and (not _SLUG.match(data["name"])
                                            or data["name"] in (".", "..")):
        # the name is the default output folder (reports/sweeps/NAME): never a path
        problems.append(_problem(source, "name", "must be a plain name of letters, digits, "
                                 f"'.', '_' and '-' (got {format_value(data['name'])})"))
    if problems:
        raise ConfigError(problems)
    for key in ("seeds", "samples"):
        if key in data and data[key] < 1:
            problems.append(_problem(source, key, f"must be >= 1 (got {data[key]})"))
    for key in ("seed", "sample_seed"):
        if key in data and not 0 <= data[key] <= MAX_SEED:
            problems.append(_problem(source, key, f"must be within [0, {MAX_SEED}] "
                                     f"(got {data[key]})"))
    if data.get("failure_threshold", 0.5) <= 0:
        problems.append(_problem(source, "failure_threshold",
                                 f"must be > 0 (got {data['failure_threshold']})"))
    for i, rel in enumerate(data.get("plugins", [])):
        if not isinstance(rel, str):
            problems.append(_problem(source, f"plugins[{i}]", f"must be a path to a Python "
                                     f"file (got {format_value(rel)})"))
            continue
        try:
            load_plugin(Path(source).parent / rel)
        except ConfigError as exc:
            problems += [_problem(source, f"plugins[{i}]", line) for line in exc.problems]
    if problems:
        raise ConfigError(problems)
    controllers = data.get("controllers", controller_names())
    if not controllers:
        problems.append(_problem(source, "controllers", "must name at least one controller"))
    for i, c in enumerate(controllers):
        if not is_registered(c):
            message = unknown_controller(c).replace("unknown controller",
                                                    f"unknown controller {format_value(c)}", 1)
            problems.append(_problem(source, f"controllers[{i}]", message))
    if len(set(map(str, controllers))) != len(controllers):
        problems.append(_problem(source, "controllers", "names a controller twice"))
    if problems:
        raise ConfigError(problems)

    base_name = data.get("base", "paper-nominal")
    base_ref = base_name if base_name in BUILTINS else str(Path(source).parent / base_name)
    if base_name not in BUILTINS and not Path(base_ref).is_file():
        close = difflib.get_close_matches(base_name, list(BUILTINS), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ConfigError([_problem(source, "base", f"{format_value(base_name)} is not a "
                                    f"built-in scenario or a scenario file{hint}")])
    try:
        base, _ = _scenario_dict(base_ref)
    except ConfigError as exc:
        raise ConfigError([_problem(source, "base", f"{format_value(base_name)} is not a "
                                    "built-in scenario or a valid scenario file")]
                          + exc.problems) from None
    for key, value in data.get("set", {}).items():
        try:
            set_key(base, parse_key(key), value)
        except (ValueError, KeyError) as exc:
            problems.append(_problem(source, f"set.{key}", str(exc.args[0])))
    problems += [_problem(source, f"set.{k}", m) for k, m in check(Scenario, base)]
    if problems:
        raise ConfigError(problems)
    # the runs carry the gain tables of the sweep's controllers only: a worker process knows the
    # built-ins and the plugins of those controllers, not every controller registered here
    base["controllers"] = {k: v for k, v in base.get("controllers", {}).items()
                           if k in controllers}

    axes = []
    for key, spec in data.get("axes", {}).items():
        try:
            tokens = parse_key(key)
        except ValueError as exc:
            problems.append(_problem(source, f"axes.{key}", str(exc)))
            continue
        if tokens[0] in ("name", "seed"):
            problems.append(_problem(source, f"axes.{key}", "cannot be swept (use seeds)"))
            continue
        try:
            values = _axis_values(source, key, spec)
        except ConfigError as exc:
            problems += exc.problems
            continue
        axes.append((key, values))
    problems += _overlapping_axes(source, axes)
    if problems:
        raise ConfigError(problems)

    n_cases = math.prod(len(v) for _, v in axes)
    seeds = data.get("seeds", 1)
    # the size first, from the axes' lengths: nothing is built or validated for a sweep that
    # is too large
    total = data.get("samples", n_cases) * seeds * len(controllers)
    if total > MAX_RUNS:
        what = (f"{data['samples']} samples" if "samples" in data else f"{n_cases} cases")
        raise ConfigError([_problem(source, "samples" if "samples" in data else "axes",
                                    f"{total} runs; at most {MAX_RUNS} ({what} x {seeds} "
                                    f"seeds x {len(controllers)} controllers)")])
    for key, values in axes:
        tokens = parse_key(key)
        distinct = {json.dumps(v, sort_keys=True, default=str): v for v in values}
        top = tokens[0]
        for value in distinct.values():       # each distinct value on its own against the base
            # only the top-level table the key lies in can change (the base passed as a
            # whole); cross-field checks come once the cases are built
            trial = {top: copy.deepcopy(base[top])} if top in base else {}
            try:
                set_key(trial, tokens, value)
            except KeyError as exc:
                problems.append(_problem(source, f"axes.{key}", str(exc.args[0])))
                break
            found = check(Scenario, trial)
            if found:
                k, m = found[0]
                problems.append(_problem(source, f"axes.{key}", f"{k}: {m}"))
                break
    if problems:
        raise ConfigError(problems)
    if "samples" in data:
        rng = np.random.default_rng(data.get("sample_seed", 0))
        cases = tuple(tuple(vals[int(rng.integers(len(vals)))] for _, vals in axes)
                      for _ in range(data["samples"]))
    else:
        cases = tuple(itertools.product(*(v for _, v in axes)))
    spec = SweepSpec(name=data["name"], description=data.get("description", ""),
                     source=source, base=base, axes=tuple(axes), controllers=tuple(controllers),
                     seeds=seeds, seed=data.get("seed", 0),
                     failure_threshold=float(data.get("failure_threshold", 0.5)),
                     cases=cases, text=text)
    # cross-field checks (dt against duration): every case when an axis changes either
    timing = any(top in ("dt", "duration") for top in touched_tables(spec.axis_keys))
    for case in range(len(cases)) if timing else range(min(1, len(cases))):
        found = _cross_check(build(Scenario, spec.scenario_dict(case, spec.seed)))
        if found:
            k, m = found[0]
            raise ConfigError([_problem(source, f"axes (case {case})", f"{k}: {m}")])
    return spec
