"""The page of ``ftc tune``: convergence, the scenario's gains against the tuned ones, and the
verification sweeps."""

import os

import numpy as np

from .._output import write_atomic
from .plots import _figure, color, to_svg
from .render import environment, versions

__all__ = ["render_tune"]


def _convergence(doc):
    """Objective of every candidate (infeasible ones at the bottom band) and the best so far."""
    from ..tune.run import DIVERGED, INFEASIBLE

    cand = doc["candidates"]
    fig, ax = _figure(1, 1, height=3.0)
    a = ax[0, 0]
    idx = np.array([r["index"] for r in cand])
    obj = np.array([r["objective"] for r in cand])
    feasible = np.array([r["feasible"] for r in cand], dtype=bool)
    flew = feasible & (obj < DIVERGED)
    best = np.minimum.accumulate(np.where(flew, obj, np.inf))
    c = color(doc["controller"])
    a.scatter(idx[flew], obj[flew], s=6, color=c, alpha=0.5, label="feasible, flew the runs")
    if flew.any():
        a.step(idx, best, where="post", color="k", linewidth=1.2, label="best so far")
        a.set_yscale("log")
    a.set(xlabel="candidate", ylabel="objective [m]")
    a.legend(loc="upper right")
    n_inf = int((~feasible).sum())
    n_div = int((feasible & (obj >= DIVERGED) & (obj < INFEASIBLE)).sum())
    return (f"Objective of each feasible candidate whose runs all survived, and the best so far "
            f"(log scale). Not shown: {n_inf} candidates that failed a condition (never "
            f"simulated) and {n_div} feasible ones with a diverging run.", to_svg(fig))


def render_tune(doc, out_dir):
    """Write ``out_dir/index.html`` for a ``tune.json`` document; returns its path."""
    from markupsafe import Markup

    from ..tune import failure_summary

    caption, svg = _convergence(doc)
    html = environment().get_template("tune.html.j2").render(
        doc=doc, figures=[(caption, Markup(svg))], versions=versions(),
        failure=failure_summary(doc) if doc["best"] is None else "")
    path = os.path.join(out_dir, "index.html")
    write_atomic(path, html)
    return path
