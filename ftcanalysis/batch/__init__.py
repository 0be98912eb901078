"""Sweeps: grids and Monte-Carlo over scenarios x controllers x seeds (layer L7)."""

from .run import EXECUTORS, run_sweep
from .spec import SweepSpec, load_sweep
from .store import ResultStore

__all__ = ["load_sweep", "SweepSpec", "run_sweep", "ResultStore", "EXECUTORS"]
