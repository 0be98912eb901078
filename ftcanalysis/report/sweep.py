"""The HTML page of a sweep: summary, fault-tolerance envelopes, manifest (layer L8)."""

import os

import numpy as np

from .._config import build
from .._output import write_atomic
from ..analysis.linear import ACTUATOR, DRIVING_ANGLE
from ..scenarios import Scenario
from .plots import _figure, color, to_svg
from .render import environment, versions

__all__ = ["render_sweep", "linear_rho_min"]


def linear_rho_min(spec, key):
    """``{controller: rho_min}`` of the linear layer for an axis ``faults.rho[i]``, else None.

    The largest ``rho_min`` over the loops that actuator drives (thrust: x, y, z) and over the
    horizontal cascades that go through the angle it moves (roll: y, pitch: x).
    """
    if not key.startswith("faults.rho["):
        return None
    try:
        index = int(key[len("faults.rho["):-1])
    except ValueError:
        return None
    from ..analysis.cached import linear_numbers

    doc = linear_numbers(build(Scenario, spec.base), controllers=spec.controllers)
    loops = doc["loops"]
    out = {}
    for c in spec.controllers:
        if not loops["x"][c]["linear_model"]:
            continue        # no linear model: no line on the envelope
        # the loops this actuator drives, and the horizontal cascades through its angle
        values = [loops[ch][c]["rho_min"] for ch, i in ACTUATOR.items() if i == index]
        values += [loops[h][c]["rho_min_attitude"] for h, angle in DRIVING_ANGLE.items()
                   if ACTUATOR[angle] == index]
        out[c] = max(values)
    return out


def _figures(spec, summary):
    import matplotlib

    from .plots import _RC

    figs = []
    with matplotlib.rc_context(_RC):
        for axis in summary["axes"]:
            values = axis["values"]
            numeric = all(isinstance(v, (int, float)) for v in values)
            fig, ax = _figure(1, 2, height=2.6)
            x = values if numeric else list(range(len(values)))
            rho = linear_rho_min(spec, axis["key"]) if numeric else None
            for c in spec.controllers:
                ax[0, 0].plot(x, axis["failure_fraction"][c], "o-", color=color(c), label=c)
                ax[0, 1].plot(x, axis["median_rmse"][c], "o-", color=color(c), label=c)
                if rho and c in rho and np.isfinite(rho[c]) and rho[c] > 0:
                    for a in ax[0]:
                        a.axvline(rho[c], color=color(c), linestyle=":", linewidth=1.0)
            ax[0, 1].axhline(spec.failure_threshold, color="k", linewidth=0.6, linestyle="--",
                             label="failure threshold")
            ax[0, 0].set(xlabel=axis["key"], ylabel="failed fraction", ylim=(-0.05, 1.05))
            ax[0, 1].set(xlabel=axis["key"], ylabel="median position RMSE [m]", yscale="log")
            if not numeric:
                for a in ax[0]:
                    a.set_xticks(x, [str(v) for v in values])
            ax[0, 0].legend(loc="best")
            ax[0, 1].legend(loc="best")
            note = " Dotted: the linear layer's rho_min." if rho else ""
            figs.append((f"Failure fraction and median position RMSE along {axis['key']} "
                         f"(over the other axes and the seeds).{note}", to_svg(fig)))
        grid = summary.get("grid")
        if grid:
            n = len(spec.controllers)
            fig, ax = _figure(1, n, height=2.6)
            v0, v1 = summary["axes"][0]["values"], summary["axes"][1]["values"]
            for j, c in enumerate(spec.controllers):
                data = np.array(grid["failure_fraction"][c], dtype=float)
                im = ax[0, j].imshow(data, origin="lower", aspect="auto", vmin=0, vmax=1,
                                     cmap="RdYlGn_r")
                ax[0, j].set_xticks(range(len(v1)), [f"{v:.3g}" if isinstance(v, float)
                                                     else str(v) for v in v1], rotation=90)
                ax[0, j].set_yticks(range(len(v0)), [f"{v:.3g}" if isinstance(v, float)
                                                     else str(v) for v in v0])
                ax[0, j].set(title=c, xlabel=grid["keys"][1],
                             ylabel=grid["keys"][0] if j == 0 else "")
                ax[0, j].grid(False)
            fig.colorbar(im, ax=ax[0, -1], label="failed fraction")
            figs.append(("Fault-tolerance envelope: failed fraction over the first two axes "
                         "(green: every run within the threshold).", to_svg(fig)))
    return figs


def render_sweep(spec, summary, out_dir):
    """Write ``out_dir/index.html`` for a sweep; returns its path."""
    from markupsafe import Markup

    figures = [(cap, Markup(svg)) for cap, svg in _figures(spec, summary)]
    html = environment().get_template("sweep.html.j2").render(
        spec=spec, summary=summary, figures=figures, versions=versions())
    path = os.path.join(out_dir, "index.html")
    write_atomic(path, html)
    return path
