"""Analysis results of a scenario, cached on disk as JSON (layer L6).

The SymPy derivations and python-control interconnections cost seconds per process; their
numbers for a scenario are cached keyed by the package's source hash and the whole scenario, so
a repeated ``ftc check`` or ``ftc linear`` imports neither SymPy nor python-control.
"""

import json

from .._cache import has_json, load_json, store_json

__all__ = ["check", "linear_numbers", "cached_document", "is_cached", "all_hold", "CheckDocument",
           "LinearDocument", "linear_html"]


def _num(v):
    return "–" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)


def _html_table(head, rows):
    from html import escape

    h = "".join(f"<th>{escape(str(c))}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td>{escape(_num(c))}</td>" for c in r) + "</tr>"
                   for r in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


class CheckDocument(dict):
    """The ``ftc check`` document (a dict), shown as a table of its conditions in notebooks."""

    def _repr_html_(self):
        rows = [(c["id"], "holds" if c["holds"] else "FAILS", c["detail"])
                for c in self["conditions"]]
        held = sum(c["holds"] for c in self["conditions"])
        return (_html_table(("condition", "", "numbers"), rows)
                + f"<p>{self['scenario']}: {held} of {len(rows)} conditions hold.</p>")


def linear_html(doc):
    """The margins of an ``ftc linear`` document as an HTML table (healthy and at the faults)."""
    rows = []
    for ch, by in doc["loops"].items():
        for name, m in by.items():
            if not m["linear_model"]:
                rows.append((ch, name, m["note"]) + ("",) * 6)
                continue
            f = m["at_faults"]
            rows.append((ch, name, m["gain_margin"], m["gain_margin_lower"],
                         m["phase_margin_deg"], f["rho"], f["gain_margin_lower"],
                         f["phase_margin_deg"], m["rho_min"]))
    return _html_table(("channel", "controller", "GM", "GM low", "PM [deg]", "ρ at faults",
                        "GM low at faults", "PM at faults [deg]", "ρ_min"), rows)


class LinearDocument(dict):
    """The ``ftc linear`` document (a dict), shown as a table of the margins in notebooks."""

    def _repr_html_(self):
        return linear_html(self) + f"<p>{self['scenario']}: loops at hover.</p>"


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
    def compute():
        from .lyapunov import check as evaluate

        return evaluate(scenario, trace)

    if trace is not None:
        return CheckDocument(_plain(compute()))
    return CheckDocument(cached_document("check", scenario, compute, use_cache))


def linear_numbers(scenario, use_cache=True, analysis=None, controllers=None, margins=None):
    """The JSON document of ``ftc linear`` (``LinearAnalysis.numbers``) for ``scenario``.

    ``controllers`` are registered names (default: every one). ``analysis``, a
    :class:`~ftcanalysis.analysis.linear.LinearAnalysis` of the same scenario and controllers
    that the caller already has, is used instead of a new one when the cache has no entry;
    ``margins`` is the ``cache`` of :func:`~ftcanalysis.analysis.linear.linear_analysis`.
    """
    from ..controllers import controller_names

    controllers = controller_names() if controllers is None else list(controllers)

    def compute():
        if analysis is not None:
            return analysis.numbers
        from .linear import linear_analysis

        return linear_analysis(scenario, controllers, cache=margins).numbers

    return LinearDocument(cached_document("linear", scenario, compute, use_cache, controllers))


def _plain(doc):
    return json.loads(json.dumps(doc, default=float))


def _key(scenario, controllers):
    from ..controllers import controller_names, source_key

    names = controller_names() if controllers is None else controllers
    return {"scenario": scenario.to_dict(),
            "controllers": [[name, source_key(name)] for name in names]}


def is_cached(kind, scenario, controllers=None):
    """Whether :func:`cached_document` of ``kind`` would read ``scenario``'s document from the
    cache (:func:`check` and :func:`linear_numbers` are kinds ``check`` and ``linear``)."""
    return has_json(kind, _key(scenario, controllers))


def cached_document(kind, scenario, compute, use_cache=True, controllers=None):
    """The JSON document ``compute()`` gives for ``scenario`` and ``controllers``, read from
    the on-disk cache of ``kind`` when it holds one (keyed by the whole scenario, the
    controllers' sources and the package's source hash), computed and stored otherwise."""
    key = _key(scenario, controllers)
    doc = load_json(kind, key) if use_cache else None
    if doc is None:
        doc = _plain(compute())
        if use_cache:
            store_json(kind, key, doc)
    return doc


def all_hold(doc):
    """Whether every condition of a :func:`check` document holds."""
    return all(c["holds"] for c in doc["conditions"])
