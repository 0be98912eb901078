"""The HTML page of a sweep: summary, fault-tolerance envelopes, manifest (layer L8)."""

import os

import numpy as np

from .._config import build
from .._output import write_atomic
from ..analysis.linear import ACTUATOR, DRIVING_ANGLE
from ..scenarios import Scenario
from .plots import BINS, _figure, color, to_svg
from .render import environment, versions

__all__ = ["render_sweep", "linear_rho_min", "envelope_sentences", "ecdf_steps", "MARKED_VALUES"]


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
        # the loops this actuator drives, and the horizontal cascades through its angle
        entries = [(loops[ch][c], "rho_min") for ch, i in ACTUATOR.items() if i == index]
        entries += [(loops[h][c], "rho_min_attitude") for h, angle in DRIVING_ANGLE.items()
                    if ACTUATOR[angle] == index]
        if not all(e["linear_model"] for e, _ in entries):
            continue        # no linear model, or not computable: no line on the envelope
        values = [e[key] for e, key in entries if e[key] is not None]
        if values:
            out[c] = max(values)
    return out


def envelope_sentences(spec, summary):
    """One plain sentence per axis and controller saying where no run fails."""
    out = []
    for axis in summary["axes"]:
        values = axis["values"]
        numeric = all(isinstance(v, (int, float)) for v in values)
        top = max(values) if numeric else None
        for c in spec.controllers:
            frac = axis["failure_fraction"][c]
            low = axis["envelope"][c]
            if not numeric:
                safe = [str(v) for v, f in zip(values, frac) if f == 0]
                out.append(f"{c}: no failure at {', '.join(safe)} of {axis['key']}." if safe
                           else f"{c}: some run fails at every value of {axis['key']}.")
            elif low is None:
                out.append(f"{c}: some run fails at every value of {axis['key']} tried "
                           f"(up to {top:g}).")
            elif low == min(values):
                out.append(f"{c}: no run fails anywhere on {axis['key']} "
                           f"({min(values):g} to {top:g}).")
            else:
                out.append(f"{c}: no run fails for {axis['key']} from {low:g} up to {top:g}; "
                           "below that some do.")
    return out


def _label(value):
    """A tick label of an axis value: numbers to 3 digits, text as text (a '$' would start
    matplotlib's mathtext, and a user's "$\\frac{a$" would stop the page)."""
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value).replace("$", r"\$")


#: Axes with more values than this are drawn as lines without a marker at every value.
MARKED_VALUES = 40


def ecdf_steps(values, points=2 * BINS):
    """The corners ``(x, y)`` of the ECDF of ``values`` for a ``where="post"`` step plot: every
    sorted value and its fraction ``k / n``, or, for more than ``points`` values, ``points``
    of them at evenly spaced ranks, the first and the last included (the drawn steps then lie
    within ``1 / (points - 1)`` of the full ECDF, a fraction of a pixel at the page's size)."""
    x = np.sort(np.asarray(values, dtype=float))
    y = np.arange(1, len(x) + 1) / len(x)
    if len(x) > points:
        keep = np.unique(np.round(np.linspace(0, len(x) - 1, points)).astype(np.int64))
        x, y = x[keep], y[keep]
    return x, y


def _ecdf_figure(spec, rows, columns):
    """ECDF of the position RMSE of the runs that did not diverge, per controller (and per
    case when there are at most six)."""
    from ..batch.summary import position_rmse_column

    rmse = position_rmse_column(rows, columns)
    ctrl = [r[columns.index("controller")] for r in rows]
    status = [r[columns.index("status")] for r in rows]
    case = [r[columns.index("case")] for r in rows]
    cases = sorted(set(case))
    per_case = len(cases) <= 6
    fig, ax = _figure(1, 1, height=3.0)
    a = ax[0, 0]
    styles = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (1, 1)))
    for c in spec.controllers:
        groups = [(k, [v for v, cc, st, kk in zip(rmse, ctrl, status, case)
                       if cc == c and st == "ok" and kk == k and np.isfinite(v)])
                  for k in cases] if per_case else [(None, [
                      v for v, cc, st in zip(rmse, ctrl, status)
                      if cc == c and st == "ok" and np.isfinite(v)])]
        for n, (k, vals) in enumerate(groups):
            if not vals:
                continue
            x, y = ecdf_steps(vals)
            label = c if k is None else f"{c}, case {k}"
            a.step(x, y, where="post", color=color(c), linestyle=styles[n % len(styles)],
                   label=label)
    a.axvline(spec.failure_threshold, color="k", linewidth=0.8, linestyle="--",
              label="failure threshold")
    a.set(xscale="log", xlabel="3-D position RMSE [m]", ylabel="fraction of runs ≤ x",
          ylim=(0, 1.02))
    a.legend(loc="best", ncols=2)
    return ("Distribution (ECDF) of the 3-D position RMSE over the seeds and cases of the runs "
            "that did not diverge" + (", per case" if per_case else "") + ".", to_svg(fig))


def _figures(spec, summary, rows=None, columns=None):
    import matplotlib

    from .plots import _RC

    figs = []
    with matplotlib.rc_context(_RC):
        if rows:
            figs.append(_ecdf_figure(spec, rows, columns))
        for axis in summary["axes"]:
            values = axis["values"]
            numeric = all(isinstance(v, (int, float)) for v in values)
            fig, ax = _figure(1, 2, height=2.6)
            x = values if numeric else list(range(len(values)))
            rho = linear_rho_min(spec, axis["key"]) if numeric else None
            fmt = "o-" if len(values) <= MARKED_VALUES else "-"
            for c in spec.controllers:
                ax[0, 0].plot(x, axis["failure_fraction"][c], fmt, color=color(c), label=c)
                ax[0, 1].plot(x, axis["median_rmse"][c], fmt, color=color(c), label=c)
                if rho and c in rho and np.isfinite(rho[c]) and rho[c] > 0:
                    for a in ax[0]:
                        a.axvline(rho[c], color=color(c), linestyle=":", linewidth=1.0)
            ax[0, 1].axhline(spec.failure_threshold, color="k", linewidth=0.6, linestyle="--",
                             label="failure threshold")
            ax[0, 0].set(xlabel=axis["key"], ylabel="failed fraction", ylim=(-0.05, 1.05))
            ax[0, 1].set(xlabel=axis["key"], ylabel="median position RMSE [m]", yscale="log")
            if not numeric:
                for a in ax[0]:
                    a.set_xticks(x, [_label(v) for v in values])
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
                ax[0, j].set_xticks(range(len(v1)), [_label(v) for v in v1], rotation=90)
                ax[0, j].set_yticks(range(len(v0)), [_label(v) for v in v0])
                ax[0, j].set(title=c, xlabel=grid["keys"][1],
                             ylabel=grid["keys"][0] if j == 0 else "")
                ax[0, j].grid(False)
            fig.colorbar(im, ax=ax[0, -1], label="failed fraction")
            figs.append(("Fault-tolerance envelope: failed fraction over the first two axes "
                         "(green: every run within the threshold).", to_svg(fig)))
    return figs


def render_sweep(spec, summary, out_dir, rows=None, columns=None):
    """Write ``out_dir/index.html`` for a sweep; returns its path.

    ``rows`` and ``columns`` (the store's) add the distribution of the RMSE over the runs."""
    from markupsafe import Markup

    figures = [(cap, Markup(svg)) for cap, svg in _figures(spec, summary, rows, columns)]
    html = environment().get_template("sweep.html.j2").render(
        spec=spec, summary=summary, figures=figures, versions=versions(),
        envelope=envelope_sentences(spec, summary))
    path = os.path.join(out_dir, "index.html")
    write_atomic(path, html)
    return path
