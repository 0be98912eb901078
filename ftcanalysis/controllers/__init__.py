"""The controller registry and the built-in controllers (layer L3).

:data:`CONTROLLERS` maps a name to its component class (the contract is in
:mod:`ftcanalysis.components`), as scipy's ``METHODS`` maps names to solvers. The built-ins
``pid``, ``smc`` and ``ndo-smc`` are registered like any user controller; users add theirs with
:func:`register_controller`, a plugin file (:func:`load_plugin`, ``--plugin PATH.py``) or the
entry-point group ``ftcanalysis.controllers`` of an installed package. An unknown name is an
error that names the closest registered one, never a fall-through to another controller.
"""

import difflib
import hashlib
import importlib.util
import sys
from collections.abc import Mapping
from pathlib import Path

from .._config import ConfigError, build, check, format_value, line_safe, to_dict
from ..components import check_controller
from .pid import PID, PIDSpec
from .smc import NDOSMC, SMC, NDOSMCSpec, SMCSpec

__all__ = ["CONTROLLERS", "register_controller", "get_controller", "controller_names",
           "load_plugin", "load_plugins", "plugin_paths", "source_key", "ControllerTable",
           "is_registered", "unknown_controller",
           "PIDSpec", "SMCSpec", "NDOSMCSpec", "ENTRY_POINT_GROUP"]

ENTRY_POINT_GROUP = "ftcanalysis.controllers"

#: name -> controller class, in registration order (built-ins first).
CONTROLLERS = {}
_ENTRY_POINTS = {"loaded": False}
_PLUGINS = {}          # resolved path -> (content hash, module, names registered)


def register_controller(cls):
    """Register a controller class (see :mod:`ftcanalysis.components` for the contract).

    Registering the same class again does nothing; another class under a registered name is an
    error.

    Returns
    -------
    type
        ``cls``, so that this can decorate a class.

    Raises
    ------
    ConfigError
        When the class does not fit the contract or its name is taken.
    """
    problems = check_controller(cls)
    if problems:
        raise ConfigError([f"controller {getattr(cls, 'name', cls)!r}: {p}" for p in problems])
    old = CONTROLLERS.get(cls.name)
    if old is not None and old is not cls:
        if _same_definition(old, cls):
            return old
        raise ConfigError([f"controller {cls.name!r}: the name is already registered "
                           f"(by {old.__module__}.{old.__qualname__})"])
    CONTROLLERS[cls.name] = cls
    return cls


def _same_definition(a, b):
    """The same class from the same file loaded twice (a plugin imported again)."""
    return (a.__qualname__ == b.__qualname__ and a.source_files() == b.source_files()
            and a.__module__ == b.__module__)


def _load_entry_points():
    if _ENTRY_POINTS["loaded"]:
        return
    _ENTRY_POINTS["loaded"] = True
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            register_controller(ep.load())
        except ConfigError:
            raise
        except Exception as exc:  # noqa: BLE001 - a broken package is reported, not raised
            raise ConfigError([f"entry point {ep.name} ({ep.value}): cannot be loaded "
                               f"({exc.__class__.__name__}: {line_safe(exc)})"]) from None


def controller_names():
    """Names of every registered controller, built-ins first."""
    _load_entry_points()
    return list(CONTROLLERS)


def get_controller(name, source="controller"):
    """The controller class registered as ``name``.

    Raises
    ------
    ConfigError
        ``source: name: unknown controller (choose from ...); did you mean '...'?``
    """
    if is_registered(name):
        return CONTROLLERS[name]
    shown = line_safe(name) if isinstance(name, str) else format_value(name)
    raise ConfigError([f"{source}: {shown}: {unknown_controller(name)}"])


def is_registered(name):
    """Whether ``name`` is a registered controller."""
    controller_names()
    return isinstance(name, str) and name in CONTROLLERS


def unknown_controller(name):
    """``unknown controller (choose from ...); did you mean '...'?`` for a name."""
    names = controller_names()
    close = difflib.get_close_matches(str(name), names, n=1, cutoff=0.5)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    return f"unknown controller (choose from {', '.join(names)}){hint}"


def source_key(name):
    """Hash (16 hex digits) of the class name and files that define a controller: what compiled
    kernels and cached analyses of it are keyed by."""
    cls = get_controller(name)
    digest = hashlib.sha256(f"{name}|{cls.__module__}.{cls.__qualname__}".encode())
    for path in cls.source_files():
        try:
            with open(path, "rb") as fh:
                digest.update(fh.read())
        except OSError:
            digest.update(path.encode())
    return digest.hexdigest()[:16]


def load_plugin(path):
    """Import a plugin file, which registers controllers with :func:`register_controller`.

    Loading the same unchanged file again does nothing.

    Returns
    -------
    list of str
        Names of the controllers the file registered (or had registered).

    Raises
    ------
    ConfigError
        When the file cannot be read or imported, or registers no controller.
    """
    label = str(path)
    p = Path(path)
    if p.suffix != ".py":
        raise ConfigError([f"{label}: --plugin: must be a Python file (.py)"])
    try:
        data = p.read_bytes()
        resolved = str(p.resolve())
    except OSError as exc:
        raise ConfigError([f"{label}: --plugin: cannot be read ({exc.strerror})"]) from None
    digest = hashlib.sha256(data).hexdigest()[:12]
    known = _PLUGINS.get(resolved)
    if known is not None and known[0] == digest:
        return known[2]
    module_name = f"ftcanalysis_plugin_{_identifier(p.stem)}_{digest}"
    before = dict(CONTROLLERS)
    spec = importlib.util.spec_from_file_location(module_name, resolved)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except ConfigError as exc:
        del sys.modules[module_name]
        raise ConfigError([f"{label}: {line}" for line in exc.problems]) from None
    except Exception as exc:  # noqa: BLE001 - any error of user code is reported on one line
        del sys.modules[module_name]
        for name in set(CONTROLLERS) - set(before):
            del CONTROLLERS[name]
        raise ConfigError([f"{label}: cannot be loaded ({exc.__class__.__name__}: "
                           f"{line_safe(exc)})"]) from None
    names = [n for n, c in CONTROLLERS.items() if c.__module__ == module_name]
    if not names:
        raise ConfigError([f"{label}: registers no controller (call "
                           "ftcanalysis.register_controller(YourController) in the file)"])
    _PLUGINS[resolved] = (digest, module, names)
    return names


def plugin_paths(names):
    """Files of the plugins that registered the named controllers (for worker processes)."""
    modules = {CONTROLLERS[n].__module__ for n in names if n in CONTROLLERS}
    return [path for path, (_, module, _) in _PLUGINS.items() if module.__name__ in modules]


def load_plugins(paths):
    """:func:`load_plugin` of every path; returns the names registered."""
    names = []
    for path in paths or ():
        names += load_plugin(path)
    return names


def _identifier(text):
    return "".join(c if c.isalnum() else "_" for c in text) or "plugin"


class ControllerTable(Mapping):
    """The ``[controllers]`` table of a scenario: controller name -> its ``Params`` instance.

    Every registered controller has an entry (its defaults unless the scenario sets some keys);
    a controller registered after the scenario was built gets its defaults.
    """

    def __init__(self, params=None):
        self._params = dict(params or {})

    def __getitem__(self, name):
        if name not in self._params:
            return get_controller(name, "controllers").Params()
        return self._params[name]

    def __iter__(self):
        return iter(dict.fromkeys([*controller_names(), *self._params]))

    def __len__(self):
        return len(list(iter(self)))

    def __repr__(self):
        return f"ControllerTable({dict(self._params)!r})"

    def __eq__(self, other):
        return isinstance(other, ControllerTable) and self.config_dict() == other.config_dict()

    def __hash__(self):
        return hash(repr(sorted(self._params.items())))

    @classmethod
    def config_check(cls, data, where):
        """Problems of a ``[controllers]`` table (``(key, message)`` pairs)."""
        if not isinstance(data, dict):
            return [(where, f"must be a table (got {format_value(data)})")]
        problems = []
        for key, value in data.items():
            if not is_registered(key):
                problems.append((f"{where}.{line_safe(key)}", unknown_controller(key)))
                continue
            problems += check(CONTROLLERS[key].Params, value, f"{where}.{key}")
        return problems

    @classmethod
    def config_build(cls, data):
        """The table from validated TOML data."""
        return cls({name: build(CONTROLLERS[name].Params, table) for name, table in data.items()})

    @classmethod
    def config_keys(cls, where):
        """The keys of every registered controller's table (for ``ftc keys``)."""
        from .._config import describe_keys

        return [row for name in controller_names()
                for row in describe_keys(CONTROLLERS[name].Params, f"{where}.{name}")]

    def config_dict(self):
        """TOML-shaped dict of every entry."""
        return {name: to_dict(self[name]) for name in self}


for _cls in (PID, SMC, NDOSMC):
    register_controller(_cls)
