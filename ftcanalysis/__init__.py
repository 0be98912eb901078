"""ftcanalysis: analysis of fault-tolerant quadcopter controllers.

The numerical API is imported lazily so that ``import ftcanalysis`` (and ``ftc --help``) stays
fast: ``ftcanalysis.simulate(...)`` loads the compiled simulator on first use.
"""

import importlib

__version__ = "0.1.0"

_LAZY = {
    "load_scenario": "scenarios",
    "Scenario": "scenarios",
    "ConfigError": "_config",
    "simulate": "simulator",
    "compare": "simulator",
    "SimResult": "simulator",
    "CONTROLLERS": "controllers",
    "register_controller": "controllers",
    "controller_names": "controllers",
    "get_controller": "controllers",
    "load_plugin": "controllers",
    "check": "analysis.cached",
    "linear_analysis": "analysis.linear",
    "load_sweep": "batch",
    "run_sweep": "batch",
    "run_study": "report",
    "render_report": "report",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'ftcanalysis' has no attribute {name!r}")
