"""``check(scenario)``: the symbolic conditions for a scenario, cached on disk (layer L6).

The SymPy derivations cost about a second per process; the evaluated conditions of a scenario
are cached as JSON keyed by the package's source hash and the whole scenario, so a repeated
``ftc check`` does not import SymPy at all.
"""

import json

from .._cache import load_json, store_json

__all__ = ["check", "all_hold"]


def check(scenario, trace=None, use_cache=True):
    """Conditions of :func:`ftcanalysis.analysis.lyapunov.check` for ``scenario``.

    Parameters
    ----------
    scenario : Scenario
    trace : dict, optional
        NDO-SMC traces of the scenario; the estimation-error bound then comes from them
        (not cached).
    use_cache : bool
        Read and write the on-disk cache.

    Returns
    -------
    dict
        JSON-ready document (lists, dicts, floats; ``inf`` where a bound does not exist).
    """
    key = {"scenario": scenario.to_dict()}
    if trace is None and use_cache:
        doc = load_json("check", key)
        if doc is not None:
            return doc
    from .lyapunov import check as evaluate

    doc = json.loads(json.dumps(evaluate(scenario, trace), default=float))
    if trace is None and use_cache:
        store_json("check", key, doc)
    return doc


def all_hold(doc):
    """Whether every condition of a :func:`check` document holds."""
    return all(c["holds"] for c in doc["conditions"])
