"""Figures of the report as inline SVG strings (matplotlib, object API, no pyplot state).

Every line is decimated to the minimum and maximum of each of :data:`BINS` bins before it is
drawn, so a 40 s trace costs about a thousand points whatever its rate, and chattering bands stay
visible. SVGs are made deterministic: fixed hash salt, no date, text kept as text.
"""

import dataclasses
import io
import re

import numpy as np

__all__ = ["decimate", "to_svg", "FigurePool", "scenario_figures", "bode_figures", "BODE_PARTS",
           "SCENARIO_PARTS",
           "COLORS", "STYLES", "color", "style"]

BINS = 400
#: Okabe-Ito colours (safe for the common colour-vision deficiencies), with a line style each
#: so that overlapping controllers stay apart in print and for every reader.
COLORS = {"pid": "#0072B2", "smc": "#D55E00", "ndo-smc": "#009E73", "ref": "#000000"}
STYLES = {"pid": "-", "smc": "--", "ndo-smc": "-."}
#: Colours and styles of the other controllers, in registration order.
_PALETTE = ("#CC79A7", "#E69F00", "#56B4E9", "#7F7F7F", "#F0E442")
_OTHER_STYLES = (":", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)))
_MARK = {"fault": "#AA3377", "disturbance": "#666666"}


def _other(name):
    from ..controllers import controller_names

    others = [n for n in controller_names() if n not in COLORS]
    return others.index(name) if name in others else len(others)


def color(name):
    """Line colour of a controller (fixed for the built-ins, by registration order otherwise)."""
    return COLORS[name] if name in COLORS else _PALETTE[_other(name) % len(_PALETTE)]


def style(name):
    """Line style of a controller."""
    return STYLES[name] if name in STYLES else _OTHER_STYLES[_other(name) % len(_OTHER_STYLES)]


def _kw(name):
    return {"color": color(name), "linestyle": style(name), "label": name}


_RC = {"svg.hashsalt": "ftcanalysis", "svg.fonttype": "none", "font.size": 9,
       "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 8, "lines.linewidth": 1.2,
       "xtick.labelsize": 8, "ytick.labelsize": 8,
       "axes.grid": True, "grid.alpha": 0.3, "svg.image_inline": True,
       # titles at the top of their axes: where matplotlib puts them when no tick labels are on
       # top, without measuring the ticks of every axes at each drawing (a seventh of the time)
       "axes.titley": 1.0}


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


def _figure(rows, cols=1, height=1.9, width=7.6, sharex=False):
    """Figure with fixed margins (in inches; a layout engine would cost half the plot time).

    ``sharex``: the columns share their time axis, labelled on the bottom row only."""
    from matplotlib.figure import Figure

    total = height * rows + 0.35
    fig = Figure(figsize=(width, total))
    fig.subplots_adjust(left=0.85 / width, right=1 - 0.15 / width, bottom=0.5 / total,
                        top=1 - 0.3 / total, hspace=0.45, wspace=0.32)
    axes = fig.subplots(rows, cols, squeeze=False, sharex="col" if sharex else False)
    return fig, axes


def _clear(fig):
    """Remove what was drawn on ``fig``'s axes and undo what the figures here set on them
    (labels, title, scales, aspect, fixed limits), keeping the axes and their ticks."""
    for ax in fig.axes:
        if ax.legend_ is not None:
            ax.legend_.remove()
        for artist in [*ax.lines, *ax.collections, *ax.patches, *ax.texts]:
            artist.remove()
        ax.set(title="", xlabel="", ylabel="")
        if ax.get_xscale() != "linear":
            ax.set_xscale("linear")
        if ax.get_yscale() != "linear":
            ax.set_yscale("linear")
        ax.set_aspect("auto", adjustable="box")
        ax.relim()
        ax.set_autoscale_on(True)
        ax.autoscale_view()


class FigurePool:
    """Figures drawn again instead of made anew.

    A figure whose SVG has been made (:meth:`svg`) is cleared and handed out for the next
    figure of the same layout (:meth:`figure`), so that its axes and their ticks, about a third
    of a figure's drawing time, are made once for a report's scenarios. A figure drawn on a
    reused one is byte for byte the figure drawn on a new one (``tests/test_report.py``). One
    pool serves one process; a figure not yet turned into SVG is never handed out again.
    """

    def __init__(self):
        self._free = {}          # layout -> [(fig, axes), ...]
        self._busy = {}          # id(fig) -> (layout, fig, axes)

    def figure(self, rows, cols=1, height=1.9, width=7.6, sharex=False):
        """``(fig, axes)`` as :func:`_figure` makes them, reusing a free one of that layout."""
        layout = (rows, cols, height, width, sharex)
        free = self._free.get(layout)
        if free:
            fig, axes = free.pop()
            _clear(fig)
        else:
            fig, axes = _figure(*layout)
        self._busy[id(fig)] = (layout, fig, axes)
        return fig, axes

    def svg(self, fig):
        """:func:`to_svg` of ``fig``, which then goes back to the pool."""
        text = to_svg(fig)
        layout, _, axes = self._busy.pop(id(fig))
        self._free.setdefault(layout, []).append((fig, axes))
        return text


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


def _envelope(t, y, bins=BINS):
    """Per-bin time, minimum, maximum and mean of ``(t, y)`` (the band a chattering input
    fills, and its running mean)."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    k = max(1, -(-len(t) // bins))
    n = len(t) // k * k
    if n == 0:
        return t, y, y, y
    tb, yb = t[:n].reshape(-1, k), y[:n].reshape(-1, k)
    return tb.mean(axis=1), yb.min(axis=1), yb.max(axis=1), yb.mean(axis=1)


def _mark_end(ax, result, i, t, y):
    if result.status[i] != "ok" and len(t):
        ax.plot([t[-1]], [y[-1]], "x", color=color(result.controllers[i]), markersize=7,
                markeredgewidth=1.5)


def _events(scenario):
    """``(time, label, colour)`` of the fault onset and the disturbances' start, when inside
    the run."""
    out = []
    if scenario.faults.any:
        out.append((scenario.faults.first_onset, "fault onset", _MARK["fault"]))
    starts = sorted({d.start for d in scenario.scaled_disturbances if d.amplitude != 0})
    if starts:
        out.append((starts[0], "disturbances start", _MARK["disturbance"]))
    return [e for e in out if 0 <= e[0] < scenario.duration]


def _mark_events(axes, events, legend=False):
    for a in axes:
        for t, label, c in events:
            a.axvline(t, color=c, linewidth=1.0, linestyle=(0, (1, 2)),
                      label=label if legend and a is axes[0] else None)


def _event_note(events):
    if not events:
        return ""
    return " Vertical dotted lines: " + ", ".join(f"{label} ({t:g} s)"
                                                  for t, label, _ in events) + "."


_UNITS = {"x": "m/s²", "y": "m/s²", "z": "m/s²", "roll": "rad/s²", "pitch": "rad/s²",
          "yaw": "rad/s²"}


def scenario_figures(scenario, result, parts=None, pool=None):
    """Figures of one scenario under its controllers: list of ``(caption, svg)``, drawn on the
    figures of ``pool`` (a :class:`FigurePool`; default a new one). ``parts``: names of
    :data:`SCENARIO_PARTS` (default all of them, in that order)."""
    import matplotlib

    pool = FigurePool() if pool is None else pool
    with matplotlib.rc_context(_RC):
        return [(caption, pool.svg(fig))
                for caption, fig in scenario_plots(scenario, result, pool, parts)]


def scenario_plots(scenario, result, pool=None, parts=None):
    """Figures of one scenario under its controllers: list of ``(caption, Figure)``, taken
    from ``pool`` (a :class:`FigurePool`; default new figures); ``parts`` as for
    :func:`scenario_figures`. A part that does not apply to the scenario (rotors without a
    rotor stage, say) has no figure."""
    import matplotlib

    parts = SCENARIO_PARTS if parts is None else tuple(parts)
    unknown = [p for p in parts if p not in _PARTS]
    if unknown:
        raise ValueError(f"unknown figure {unknown[0]!r}; the figures of a scenario are "
                         f"{', '.join(SCENARIO_PARTS)}")
    pool = FigurePool() if pool is None else pool
    traces = [result.trace(i) for i in range(len(result))]
    events = _events(scenario)
    run = _Runs(scenario, result, traces, result.controllers, events, _event_note(events))
    figs = []
    with matplotlib.rc_context(_RC):
        for part in parts:
            fig = _PARTS[part](pool, run)
            if fig is not None:
                figs.append(fig)
    return figs


@dataclasses.dataclass(frozen=True)
class _Runs:
    """What the figures of a scenario are drawn from."""

    scenario: object
    result: object
    traces: list
    names: list
    events: list
    note: str


def _path_figure(pool, run):
    traces, names, events = run.traces, run.names, run.events
    fig, ax = pool.figure(1, 2, height=3.2)
    tr0 = traces[0]
    ax[0, 0].plot(tr0["x_ref"], tr0["y_ref"], color=COLORS["ref"], linewidth=0.8,
                  linestyle=":", label="reference")
    ax[0, 1].plot(tr0["t"], tr0["z_ref"], color=COLORS["ref"], linewidth=0.8,
                  linestyle=":", label="reference")
    for i, tr in enumerate(traces):
        ax[0, 0].plot(*_thin(tr["x"], tr["y"]), **_kw(names[i]))
        _line(ax[0, 1], tr["t"], tr["z"], **_kw(names[i]))
        _mark_end(ax[0, 1], run.result, i, tr["t"], tr["z"])
    ax[0, 0].set(xlabel="x [m]", ylabel="y [m]", title="path in the x-y plane")
    ax[0, 0].set_aspect("equal", adjustable="datalim")
    ax[0, 1].set(xlabel="t [s]", ylabel="z [m]", title="altitude")
    _mark_events([ax[0, 1]], events, legend=True)
    ax[0, 1].legend(loc="best")
    return ("Path against the reference (dotted; x marks where a run diverged)." + run.note,
            fig)


def _error_figure(pool, run, channels, error, unit):
    fig, ax = pool.figure(3, sharex=True)
    for r, ch in enumerate(channels):
        for i, tr in enumerate(run.traces):
            _line(ax[r, 0], tr["t"], error(tr, ch), **_kw(run.names[i]))
        ax[r, 0].set(ylabel=f"e_{ch} [{unit}]")
    _mark_events(ax[:, 0], run.events, legend=True)
    ax[0, 0].legend(loc="best", ncols=4)
    ax[2, 0].set(xlabel="t [s]")
    return fig


def _position_figure(pool, run):
    fig = _error_figure(pool, run, "xyz", lambda tr, ch: tr[f"{ch}_ref"] - tr[ch], "m")
    return "Position errors, reference minus position." + run.note, fig


def _attitude_figure(pool, run):
    fig = _error_figure(pool, run, ("roll", "pitch", "yaw"),
                        lambda tr, ch: tr[f"{ch}_cmd"] - tr[ch], "rad")
    return ("Attitude errors: commanded (filtered) attitude minus attitude." + run.note, fig)


def _inputs_figure(pool, run):
    traces, names = run.traces, run.names
    fig, ax = pool.figure(4, len(traces), height=1.6, sharex=True)
    units = ("N", "N m", "N m", "N m")
    for j, tr in enumerate(traces):
        c = color(names[j])
        for r in range(4):
            a = ax[r, j]
            tb, lo, hi, mean = _envelope(tr["t"], tr[f"U{r + 1}"])
            a.fill_between(tb, lo, hi, color=c, alpha=0.3, linewidth=0,
                           label="commanded U: range")
            a.plot(tb, mean, color=c, linewidth=1.0, label="commanded U: mean")
            tb, _, _, applied = _envelope(tr["t"], tr[f"u{r + 1}"])
            a.plot(tb, applied, color="#000000", linewidth=0.9, linestyle="--",
                   label="applied u: mean")
            a.set(ylabel=f"U{r + 1} [{units[r]}]" if j == 0 else "")
        ax[0, j].set(title=names[j])
        ax[3, j].set(xlabel="t [s]")
        _mark_events(ax[:, j], run.events)
    ax[0, 0].legend(loc="best")
    return ("Control inputs: the band is the range the commanded input U covers in "
            f"each of {BINS} time bins (a wide band is chattering), the solid line its "
            "mean, the dashed line the mean applied input after the fault "
            "(u = ρ U + α f)." + run.note, fig)


def _rotors_part(pool, run):
    if "T1" in run.result.trace_names and run.scenario.vehicle.rotors.layout != "none":
        return _rotor_figure(pool, run.scenario, run.traces, run.names, run.events, run.note)
    return None


def _wind_part(pool, run):
    if "wind_x" in run.result.trace_names and run.scenario.wind.on:
        return _wind_figure(pool, run.traces[0], run.events, run.note)
    return None


def _measured_part(pool, run):
    if "x_meas" in run.result.trace_names and run.scenario.sensors.on:
        return _measured_figure(pool, run.traces, run.names, run.events, run.note)
    return None


def _observer_part(pool, run):
    if "ndo-smc" not in run.names:
        return None
    tr = run.traces[run.names.index("ndo-smc")]
    fig, ax = pool.figure(3, 2, height=1.6, sharex=True)
    for n, ch in enumerate(("x", "y", "z", "roll", "pitch", "yaw")):
        a = ax[n % 3, n // 3]
        tb, lo, hi, mean = _envelope(tr["t"], tr[f"D_{ch}"])
        a.fill_between(tb, lo, hi, color="#777777", alpha=0.3, linewidth=0,
                       label="true D: range")
        a.plot(tb, mean, color="#333333", linewidth=1.0, label="true D: mean")
        _line(a, tr["t"], tr[f"Dhat_{ch}"], color=COLORS["ndo-smc"],
              linestyle="-.", label="estimate D̂")
        a.set(ylabel=f"D_{ch} [{_UNITS[ch]}]")
        _mark_events([a], run.events)
    ax[0, 0].legend(loc="best")
    ax[2, 0].set(xlabel="t [s]")
    ax[2, 1].set(xlabel="t [s]")
    return ("NDO-SMC: true lumped disturbance D (what the nominal model leaves out; "
            "its range and mean per time bin, as for the inputs) against the "
            "observer's estimate D̂." + run.note, fig)


#: The figures of a scenario (:func:`scenario_figures`), in the report's order: name -> the
#: function that draws it (or returns None where it does not apply).
_PARTS = {"path": _path_figure, "position": _position_figure, "attitude": _attitude_figure,
          "inputs": _inputs_figure, "rotors": _rotors_part, "wind": _wind_part,
          "measured": _measured_part, "observer": _observer_part}
SCENARIO_PARTS = tuple(_PARTS)


def _rotor_figure(pool, scenario, traces, names, events, note):
    """Delivered rotor thrusts against the limits, one column per controller."""
    tmax = scenario.vehicle.rotors.thrust_max
    fig, ax = pool.figure(4, len(traces), height=1.4, sharex=True)
    for j, tr in enumerate(traces):
        c = color(names[j])
        for r in range(4):
            a = ax[r, j]
            tb, lo, hi, mean = _envelope(tr["t"], tr[f"T{r + 1}"])
            a.fill_between(tb, lo, hi, color=c, alpha=0.3, linewidth=0, label="delivered: range")
            a.plot(tb, mean, color=c, linewidth=1.0, label="delivered: mean")
            tb, _, _, cmd = _envelope(tr["t"], tr[f"T{r + 1}_cmd"])
            a.plot(tb, cmd, color="#000000", linewidth=0.8, linestyle="--",
                   label="commanded: mean")
            for limit in (0.0, tmax):
                a.axhline(limit, color="#a40000", linewidth=0.8, linestyle=":")
            a.set(ylabel=f"T{r + 1} [N]" if j == 0 else "")
        ax[0, j].set(title=names[j])
        ax[3, j].set(xlabel="t [s]")
        _mark_events(ax[:, j], events)
    ax[0, 0].legend(loc="best")
    return (f"Rotor thrusts: delivered (band: range per time bin, line: mean) and commanded "
            f"(dashed, M⁻¹ U before the limits) against the limits 0 and {tmax:g} N (dotted "
            "red)." + note, fig)


def _wind_figure(pool, tr, events, note):
    """The wind velocity (the same for every controller: it does not depend on the flight)."""
    fig, ax = pool.figure(3, sharex=True, height=1.4)
    for r, ch in enumerate("xyz"):
        tb, lo, hi, mean = _envelope(tr["t"], tr[f"wind_{ch}"])
        ax[r, 0].fill_between(tb, lo, hi, color="#777777", alpha=0.3, linewidth=0,
                              label="range")
        ax[r, 0].plot(tb, mean, color="#333333", linewidth=1.0, label="mean")
        ax[r, 0].set(ylabel=f"wind {ch} [m/s]")
    _mark_events(ax[:, 0], events)
    ax[0, 0].legend(loc="best")
    ax[2, 0].set(xlabel="t [s]")
    return ("Wind velocity along inertial x, y, z (range and mean per time bin); it acts "
            "through the linear drag, K W / m." + note, fig)


def _measured_figure(pool, traces, names, events, note):
    """What each controller read minus the true state, for position and attitude."""
    fig, ax = pool.figure(3, 2, height=1.4, sharex=True)
    for n, ch in enumerate(("x", "y", "z", "roll", "pitch", "yaw")):
        a = ax[n % 3, n // 3]
        for i, tr in enumerate(traces):
            tb, lo, hi, mean = _envelope(tr["t"], tr[f"{ch}_meas"] - tr[ch])
            a.fill_between(tb, lo, hi, color=color(names[i]), alpha=0.25, linewidth=0)
            a.plot(tb, mean, **_kw(names[i]))
        a.set(ylabel=f"Δ{ch} [{'m' if n < 3 else 'rad'}]")
        _mark_events([a], events)
    ax[0, 0].legend(loc="best", ncols=3)
    ax[2, 0].set(xlabel="t [s]")
    ax[2, 1].set(xlabel="t [s]")
    return ("Measured minus true state, Δ = read − true: what each controller read (sensor "
            "noise, bias and "
            "delay) against the state it flew; band: range per time bin, line: mean." + note,
            fig)


def _thin(x, y, points=2 * BINS):
    step = max(1, len(x) // points)
    return x[::step], y[::step]


def _margin_marks(ax_mag, ax_ph, w, mag, ph, margins, c):
    """Gain margin (at the phase crossovers) and phase margin (at the gain crossover)."""
    if not margins or not margins.get("linear_model"):
        return
    wc = margins.get("crossover_rad_s")
    if wc is not None and np.isfinite(wc):
        p = np.interp(np.log(wc), np.log(w), ph)
        ax_ph.vlines(wc, -180, p, color=c, linewidth=1.6)
        ax_ph.plot([wc], [p], "o", color=c, markersize=4)
    for wp in margins.get("phase_crossover_rad_s") or []:
        if w[0] <= wp <= w[-1]:
            m = np.interp(np.log(wp), np.log(w), mag)
            ax_mag.vlines(wp, m, 0, color=c, linewidth=1.6)
            ax_mag.plot([wp], [m], "v", color=c, markersize=4)


#: The Bode figures, in the report's order: the loops of two channel groups and the observers.
BODE_PARTS = {"position": ("x", "y", "z"), "attitude": ("roll", "pitch", "yaw"),
              "observer": ()}


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def _decade(x, pos=None):
    """Tick label of a log axis: ``10³`` at a power of ten (plain text with superscript
    digits), empty elsewhere. matplotlib's default labels are mathtext (``$10^{3}$``), whose
    parser costs a few tenths of a second a process to build and about 10 ms a label."""
    if not x > 0:
        return ""
    e = round(np.log10(x))
    return "10" + str(e).translate(_SUPERSCRIPT) if np.isclose(x, 10.0 ** e, rtol=1e-9) else ""


def _log_x(ax):
    """The x axis of ``ax`` logarithmic, labelled at its decades by :func:`_decade`."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(FuncFormatter(_decade))
    ax.xaxis.set_minor_formatter(NullFormatter())


def bode_figures(bode, margins=None, parts=tuple(BODE_PARTS), pool=None):
    """Bode plots of the loops and of the observers: list of ``(caption, svg)``.

    ``margins`` is the ``loops`` document of ``ftc linear`` of the same scenario; its
    crossovers give the margin markers. ``parts`` (names of :data:`BODE_PARTS`) chooses the
    figures; a part with nothing to show has no figure. ``pool``: the :class:`FigurePool` to
    draw on (default a new one).
    """
    import matplotlib

    pool = FigurePool() if pool is None else pool
    figs = []
    margins = margins or {}
    with matplotlib.rc_context(_RC):
        loops = bode.get("loops", {})
        for title in parts:
            if title == "observer":
                figs += _observer_figure(pool, bode.get("observer", {}))
                continue
            channels = [c for c in BODE_PARTS[title] if c in loops]
            if not channels:
                continue
            fig, ax = pool.figure(2, len(channels), height=2.1, sharex=True)
            for j, ch in enumerate(channels):
                _log_x(ax[0, j])
                _log_x(ax[1, j])
                for name, (w, mag, ph) in loops[ch].items():
                    ax[0, j].plot(w, mag, **_kw(name))
                    ax[1, j].plot(w, ph, color=color(name), linestyle=style(name))
                    _margin_marks(ax[0, j], ax[1, j], w, mag, ph,
                                  margins.get(ch, {}).get(name), color(name))
                ax[0, j].axhline(0, color="k", linewidth=0.5)
                ax[1, j].axhline(-180, color="k", linewidth=0.5)
                ax[0, j].set(title=f"loop {ch}", ylabel="|L| [dB]" if j == 0 else "")
                ax[1, j].set(xlabel="ω [rad/s]", ylabel="phase [deg]" if j == 0 else "")
            ax[0, 0].legend(loc="best")
            figs.append((f"Loop transfer functions of the {title} channels, broken at the plant "
                         "input (switching terms dropped). Markers: phase margin (vertical bar "
                         "from −180° at the gain crossover) and gain margin (bar up to 0 dB at "
                         "a phase crossover).", pool.svg(fig)))
    return figs


def _observer_figure(pool, obs):
    if not obs:
        return []
    fig, ax = pool.figure(1, 1, height=2.6)
    _log_x(ax[0, 0])
    for k, (name, (w, mag, _)) in enumerate(obs.items()):
        ax[0, 0].plot(w, mag, color=("#332288", "#117733")[k % 2],
                      linestyle=("-", "--")[k % 2], label=f"{name} observer")
    ax[0, 0].axhline(-3, color="k", linewidth=0.5, linestyle=":")
    ax[0, 0].axvspan(0.3, 0.7, color="#DDCC77", alpha=0.4,
                     label="paper's disturbances (0.3-0.7 rad/s)")
    ax[0, 0].set(xlabel="ω [rad/s]", ylabel="|D̂ / D| [dB]", ylim=(-60, 5))
    ax[0, 0].legend(loc="best")
    return [("Observer: estimate over true disturbance (linearised, stable sign); "
             "dotted: −3 dB.", pool.svg(fig))]
