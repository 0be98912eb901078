"""Figures of the report as inline SVG strings (matplotlib, object API, no pyplot state).

Every line is decimated to the minimum and maximum of each of :data:`BINS` bins before it is
drawn, so a 40 s trace costs about a thousand points whatever its rate, and chattering bands stay
visible. SVGs are made deterministic: fixed hash salt, no date, text kept as text.
"""

import io
import re

import numpy as np

__all__ = ["decimate", "to_svg", "scenario_figures", "bode_figures", "COLORS", "color"]

BINS = 400
COLORS = {"pid": "#1f77b4", "smc": "#d62728", "ndo-smc": "#2ca02c", "ref": "#000000"}
#: Colours of the other controllers, in registration order.
_PALETTE = ("#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22", "#7f7f7f")


def color(name):
    """Line colour of a controller (fixed for the built-ins, by registration order otherwise)."""
    if name in COLORS:
        return COLORS[name]
    from ..controllers import controller_names

    others = [n for n in controller_names() if n not in COLORS]
    k = others.index(name) if name in others else len(others)
    return _PALETTE[k % len(_PALETTE)]
_RC = {"svg.hashsalt": "ftcanalysis", "svg.fonttype": "none", "font.size": 8,
       "axes.titlesize": 8, "axes.labelsize": 8, "legend.fontsize": 7, "lines.linewidth": 0.9,
       "axes.grid": True, "grid.alpha": 0.3, "svg.image_inline": True}


def decimate(t, y, bins=BINS):
    """Min / max per bin, in time order: at most ``2 bins`` points of ``(t, y)``."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    n = len(t)
    if n <= 2 * bins:
        return t, y
    k = -(-n // bins)                       # samples per bin
    pad = bins * k - n
    yy = np.concatenate([y, np.full(pad, np.nan)]).reshape(bins, k)
    finite = np.isfinite(yy)
    keep = finite.any(axis=1)
    lo = np.where(finite, yy, np.inf).argmin(axis=1)
    hi = np.where(finite, yy, -np.inf).argmax(axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    base = np.arange(bins) * k
    idx = np.column_stack([base + first, base + second])[keep].reshape(-1)
    return t[idx], y[idx]


def _figure(rows, cols=1, height=1.7, width=7.6):
    """Figure with fixed margins (in inches; a layout engine would cost half the plot time)."""
    from matplotlib.figure import Figure

    total = height * rows + 0.35
    fig = Figure(figsize=(width, total))
    fig.subplots_adjust(left=0.75 / width, right=1 - 0.15 / width, bottom=0.45 / total,
                        top=1 - 0.3 / total, hspace=0.45, wspace=0.32)
    axes = fig.subplots(rows, cols, squeeze=False)
    return fig, axes


def to_svg(fig):
    """The figure as an ``<svg>`` element string (no XML prolog), byte-for-byte reproducible."""
    import matplotlib

    buf = io.StringIO()
    with matplotlib.rc_context(_RC):
        fig.savefig(buf, format="svg", metadata={"Date": None})
    text = buf.getvalue()
    return re.sub(r"^.*?(<svg)", r"\1", text, count=1, flags=re.S)


def _line(ax, t, y, **kw):
    tt, yy = decimate(t, y)
    ax.plot(tt, yy, **kw)


def _mark_end(ax, result, i, t, y):
    if result.status[i] != "ok" and len(t):
        ax.plot([t[-1]], [y[-1]], "x", color=color(result.controllers[i]), markersize=6)


def scenario_figures(scenario, result):
    """Figures of one scenario under its controllers: list of ``(caption, svg)``."""
    import matplotlib

    figs = []
    traces = [result.trace(i) for i in range(len(result))]
    names = result.controllers
    with matplotlib.rc_context(_RC):
        fig, ax = _figure(1, 2, height=2.6)
        tr0 = traces[0]
        ax[0, 0].plot(tr0["x_ref"], tr0["y_ref"], "--", color=COLORS["ref"], label="reference")
        ax[0, 1].plot(tr0["t"], tr0["z_ref"], "--", color=COLORS["ref"], label="reference")
        for i, tr in enumerate(traces):
            c = color(names[i])
            ax[0, 0].plot(*_thin(tr["x"], tr["y"]), color=c, label=names[i])
            _line(ax[0, 1], tr["t"], tr["z"], color=c, label=names[i])
            _mark_end(ax[0, 1], result, i, tr["t"], tr["z"])
        ax[0, 0].set(xlabel="x [m]", ylabel="y [m]", title="path in the x-y plane")
        ax[0, 0].set_aspect("equal", adjustable="datalim")
        ax[0, 1].set(xlabel="t [s]", ylabel="z [m]", title="altitude")
        ax[0, 1].legend(loc="best")
        figs.append(("Path against the reference (x marks where a run diverged).", to_svg(fig)))

        fig, ax = _figure(3)
        for r, ch in enumerate("xyz"):
            for i, tr in enumerate(traces):
                _line(ax[r, 0], tr["t"], tr[f"{ch}_ref"] - tr[ch], color=color(names[i]),
                      label=names[i])
            ax[r, 0].set(ylabel=f"e_{ch} [m]")
        ax[0, 0].legend(loc="best", ncols=3)
        ax[2, 0].set(xlabel="t [s]")
        figs.append(("Position errors, reference minus position.", to_svg(fig)))

        fig, ax = _figure(3)
        for r, ch in enumerate(("roll", "pitch", "yaw")):
            for i, tr in enumerate(traces):
                c = color(names[i])
                _line(ax[r, 0], tr["t"], tr[ch], color=c, label=f"{names[i]}")
                _line(ax[r, 0], tr["t"], tr[f"{ch}_cmd"], color=c, linestyle=":", linewidth=0.8)
            ax[r, 0].set(ylabel=f"{ch} [rad]")
        ax[0, 0].legend(loc="best", ncols=3)
        ax[2, 0].set(xlabel="t [s]")
        figs.append(("Attitude (solid) against the commanded, filtered attitude (dotted).",
                     to_svg(fig)))

        fig, ax = _figure(4, len(traces), height=1.5)
        units = ("N", "N m", "N m", "N m")
        for j, tr in enumerate(traces):
            for r in range(4):
                _line(ax[r, j], tr["t"], tr[f"U{r + 1}"], color=color(names[j]),
                      label="commanded U")
                _line(ax[r, j], tr["t"], tr[f"u{r + 1}"], color="#555555", linestyle="--",
                      linewidth=0.7, label="applied u")
                ax[r, j].set(ylabel=f"U{r + 1} [{units[r]}]" if j == 0 else "")
            ax[0, j].set(title=names[j])
            ax[3, j].set(xlabel="t [s]")
        ax[0, 0].legend(loc="best")
        figs.append(("Control inputs: commanded by the controller and applied after the fault "
                     "(u = rho U + alpha f).", to_svg(fig)))

        if "ndo-smc" in names:
            k = names.index("ndo-smc")
            tr = traces[k]
            fig, ax = _figure(3, 2, height=1.5)
            for n, ch in enumerate(("x", "y", "z", "roll", "pitch", "yaw")):
                a = ax[n % 3, n // 3]
                _line(a, tr["t"], tr[f"D_{ch}"], color="#888888", label="true D")
                _line(a, tr["t"], tr[f"Dhat_{ch}"], color=COLORS["ndo-smc"], label="estimate")
                a.set(ylabel=f"D_{ch}")
            ax[0, 0].legend(loc="best")
            ax[2, 0].set(xlabel="t [s]")
            ax[2, 1].set(xlabel="t [s]")
            figs.append(("NDO-SMC: true lumped disturbance D (what the nominal model leaves out, "
                         "m/s^2 and rad/s^2) against the observer's estimate.", to_svg(fig)))
    return figs


def _thin(x, y, points=2 * BINS):
    step = max(1, len(x) // points)
    return x[::step], y[::step]


def bode_figures(bode):
    """Bode plots of the loops and of the observers: list of ``(caption, svg)``."""
    import matplotlib

    figs = []
    with matplotlib.rc_context(_RC):
        loops = bode.get("loops", {})
        if loops:
            fig, ax = _figure(2, len(loops), height=1.9)
            for j, (ch, by_ctrl) in enumerate(loops.items()):
                for name, (w, mag, ph) in by_ctrl.items():
                    ax[0, j].semilogx(w, mag, color=color(name), label=name)
                    ax[1, j].semilogx(w, ph, color=color(name))
                ax[0, j].axhline(0, color="k", linewidth=0.5)
                ax[1, j].axhline(-180, color="k", linewidth=0.5)
                ax[0, j].set(title=f"loop {ch}", ylabel="|L| [dB]" if j == 0 else "")
                ax[1, j].set(xlabel="omega [rad/s]", ylabel="phase [deg]" if j == 0 else "")
            ax[0, 0].legend(loc="best")
            figs.append(("Loop transfer functions broken at the plant input (switching terms "
                         "dropped).", to_svg(fig)))
        obs = bode.get("observer", {})
        if obs:
            fig, ax = _figure(1, 1, height=2.2)
            for name, (w, mag, _) in obs.items():
                ax[0, 0].semilogx(w, mag, label=f"{name} observer")
            ax[0, 0].axhline(-3, color="k", linewidth=0.5, linestyle=":")
            ax[0, 0].axvspan(0.3, 0.7, color="#ffcc00", alpha=0.3,
                             label="paper's disturbances (0.3-0.7 rad/s)")
            ax[0, 0].set(xlabel="omega [rad/s]", ylabel="|Dhat / D| [dB]", ylim=(-60, 5))
            ax[0, 0].legend(loc="best")
            figs.append(("Observer: estimate over true disturbance (linearised, stable sign).",
                         to_svg(fig)))
    return figs
