"""``ftc tune``: gains that meet the conditions for a set of faults (layer beside ``batch``).

It uses the symbolic and linear analyses as constraints, the batch simulator as the evaluator
and the sweep machinery to verify the result. See :mod:`ftcanalysis.tune.run`.
"""

from .constraints import Targets, conditions
from .run import DEFAULT_BUDGET, TuneSpec, Weights, failure_summary, tune, tuned_document
from .search import minimise
from .space import DEFAULT_FREE, Free, default_free, parse_free

__all__ = ["tune", "TuneSpec", "Weights", "Targets", "Free", "DEFAULT_FREE", "DEFAULT_BUDGET",
           "default_free", "parse_free", "conditions", "minimise", "tuned_document",
           "failure_summary"]
