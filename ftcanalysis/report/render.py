"""The HTML report and ``metrics.json`` of a study (Jinja2 + matplotlib; layer L8).

The page is self-contained (inline CSS and SVG, MathML equations, no script, nothing fetched),
autoescaped with ``StrictUndefined``, and written atomically next to ``metrics.json``.
"""

import gc
import os
import platform
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from .. import __version__
from .._config import to_toml
from .._output import dumps, plain, write_atomic, write_marker, write_together
from . import findings, paper, reuse
from ..metrics import RISE_FRACTION, SETTLING_BAND
from .._fork import map_shares, start_shares
from .plots import SCENARIO_PARTS, FigurePool, bode_figures, scenario_figures

__all__ = ["render_report", "metrics_document", "template_dir", "summary_rows", "environment",
           "versions", "data_files", "draw_all"]

_LIBRARIES = ("numpy", "scipy", "numba", "sympy", "control", "jinja2", "matplotlib")
_READINGS = (
    ("Observer sign", "The printed damping term +a₂ tanh(w₂ D̂ / R) gives the linearised "
     "observer a trace +R a₂ w₂ > 0; the toolkit uses the stable −a₂ form."),
    ("Observer variable", "The position NDO is printed with positions; it tracks the channel's "
     "velocity, as the general form says."),
    ("Observer range", "With a₁ = a₂ the estimate's rate is at most R² (a₁ − a₂ tanh(w₂ D̂ / "
     "R)): large lumped disturbances are reached only slowly, if at all."),
    ("Trajectory", "Not given: a helix from the origin, r = 1 m, period 20 s, climb 0.1 m/s "
     "with a 2 s start, yaw 0, 40 s."),
    ("Baselines", "PID gains are not given: the toolkit's cascade PID with feed-forward and a "
     "clamped integrator; 'SMC' is the sliding-mode law with the observer off."),
    ("Cascade", "Virtual accelerations become thrust and desired roll / pitch; a second-order "
     "command filter, started at the measured attitude with zero rate, gives the attitude "
     "references and their derivatives."),
)


def template_dir():
    """Folder of the Jinja2 templates: inside the installed package, or the source tree's."""
    here = Path(__file__).resolve().parent.parent
    for candidate in (here / "templates", here.parent / "templates"):
        if (candidate / "report.html.j2").is_file():
            return candidate
    raise FileNotFoundError("report templates not found (templates/report.html.j2)")


def summary_rows(study):
    """One dict per run: ``scenario, controller, status, t_end, rank`` (None when diverged),
    ``rmse_3d_after`` (3-D position RMSE after the transient, m), ``rmse_3d`` (whole run),
    ``after`` (the after-transient x, y, z RMSE) and ``note``.

    Survivors are ranked by ``rmse_3d_after``; a diverged run shows its status and time and no
    RMSE (its errors up to the divergence say nothing about tracking).
    """
    rows = []
    for i, s in enumerate(study.scenarios):
        runs = findings.ranked_runs(study.runs(i))
        ok = [r for r in runs if r["status"] == "ok"]
        best = min((findings.position_rmse(r) for r in ok), default=None)
        for r in runs:
            row = {"scenario": s.name, "controller": r["controller"], "status": r["status"],
                   "t_end": r["t_end"], "rank": r["rank"], "rmse_3d_after": None,
                   "rmse_3d": None, "after": None, "note": ""}
            if r["status"] != "ok":
                row["note"] = f"diverged ({r['status']}) at {r['t_end']:.3f} s: not ranked"
            else:
                window = findings.ranking_window(r)
                row["rmse_3d_after"] = findings.position_rmse(r)
                row["rmse_3d"] = findings.position_rmse(r, r["metrics"])
                row["after"] = window["rmse"]
                if row["rank"] == 1:
                    row["note"] = "best" if len(ok) > 1 else "the only survivor"
                elif best:
                    row["note"] = f"{row['rmse_3d_after'] / best:.3g}x the best"
            rows.append(row)
    return rows


def metrics_document(study, claims=None):
    """The ``metrics.json`` document: the paper's ``claims`` with their verdicts, then per
    scenario the runs as ``ftc compare --json`` prints them with their ``rank`` (None for a
    diverged run), the failed symbolic conditions and the linear margins. No timings
    (reproducible)."""
    claims = findings.claims(study) if claims is None else claims
    from ..columns import nested_units

    doc = {"toolkit": {"name": "ftcanalysis", "version": __version__}, "claims": claims,
           "units": {"runs": nested_units()}, "scenarios": []}
    if study.tuned:
        from .tuned import comparison

        doc["tuned"] = {"source": study.tuned["source"], "controllers": study.tuned["gains"],
                        **comparison(study, claims)}
    for i, s in enumerate(study.scenarios):
        doc["scenarios"].append({
            "scenario": s.name,
            "runs": findings.ranked_runs(study.runs(i)),
            "conditions_failed": [c["id"] for c in study.checks[i]["conditions"]
                                  if not c["holds"]],
            "linear": {"loops": study.linear[i]["loops"],
                       "observer": study.linear[i]["observer"]},
        })
    return plain(doc)


def _tuned_context(study, claims):
    if not study.tuned:
        return None
    from .tuned import comparison

    return {"source": study.tuned["source"], "gains": study.tuned["gains"],
            **comparison(study, claims)}


def _find(study, name):
    for i, s in enumerate(study.scenarios):
        if s.name == name:
            return i
    return None


def _run(study, scenario, controller):
    i = _find(study, scenario)
    if i is None:
        return None
    for r in study.runs(i):
        if r["controller"] == controller:
            return r
    return None


def _fmt(v, digits=3):
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return f"{v:.{digits}g}"


def _paper_tables(study):
    sources = [n for n in ("paper-fault", "paper-fault-accel") if _find(study, n) is not None]
    tables = []
    for title, table, columns, unit in (
            ("Position tracking under faults", paper.POSITION_TABLE, paper.POSITION_COLUMNS,
             "m"),
            ("Attitude RMSE under faults", paper.ATTITUDE_TABLE, paper.ATTITUDE_COLUMNS,
             "rad")):
        rows = []
        for ctrl, values in table.items():
            cells = []
            for (metric, ch), value in zip(columns, values):
                measured = []
                for src in sources:
                    r = _run(study, src, ctrl)
                    if r is None:
                        measured.append((src, "not in this report", ""))
                        continue
                    if r["status"] != "ok":
                        measured.append((src, f"diverged at {r['t_end']:.2f} s", ""))
                        continue
                    got = r["metrics"][metric][ch]
                    measured.append((src, _fmt(got), f"{got - value:+.3g}"))
                cells.append((value, measured))
            rows.append((ctrl, cells))
        headers = [f"{m.replace('_', ' ')} {c} [{unit}]" for m, c in columns]
        tables.append({"title": title, "headers": headers, "rows": rows})
    return sources, tables


def _notes(study):
    """Each reading of the paper with what the study measured about it: ``(measured, left
    out)``, ``measured`` a list of ``(title, reading, measurement)`` and ``left out`` the
    titles of the readings that no scenario of the study measures."""
    measured = {}
    i = _find(study, "paper-fault-printed")
    r = _run(study, "paper-fault-printed", "ndo-smc")
    if r is not None:
        observer = study.checks[i]["observer"]["attitude"]
        poles = (observer["note"] if observer["poles"] is None else
                 ", ".join(f"{p[0]:+.4g}" for p in observer["poles"]) + " rad/s")
        measured["Observer sign"] = (
            f"paper-fault-printed: NDO-SMC {r['status']} at t = {r['t_end']:.3f} s; the "
            f"printed attitude observer's poles are {poles}.")
    i = _find(study, "paper-fault-accel")
    if i is not None and "ndo-smc" in study.results[i].controllers:
        res = study.results[i]
        k = res.controllers.index("ndo-smc")
        tr = res.trace(k)
        late = tr["t"] >= study.scenarios[i].steady_from
        if res.status[k] == "ok" and late.any():
            rms = {c: np.sqrt(np.mean((tr[f"D_{c}"] - tr[f"Dhat_{c}"])[late] ** 2))
                   for c in ("x", "y", "z", "roll", "pitch", "yaw")}
            err = ", ".join(f"{c} {v:.3g}" for c, v in rms.items())
            measured["Observer variable"] = (
                "paper-fault-accel, NDO-SMC, RMS of D − D̂ after the transient "
                f"(m/s², rad/s²): {err}.")
    i = _find(study, "paper-fault")
    if i is not None:
        doc = study.checks[i]
        rng = doc["observer"]["attitude"]["reachable_range"]
        need = ", ".join(f"{c} {doc['required']['constant'][c]:.3g}"
                         for c in ("roll", "pitch", "yaw"))
        div = ", ".join(f"{r['controller']} at {r['t_end']:.2f} s" for r in study.runs(i)
                        if r["status"] != "ok")
        measured["Observer range"] = (
            f"paper-fault: constant lumped disturbance at hover {need} rad/s² against "
            + (f"{rng:.3g} rad/s² reachable" if rng is not None
               else doc["observer"]["attitude"]["note"] + " as")
            + f" in {study.scenarios[i].duration:g} s. "
            + (f"Diverged: {div}." if div else "No run diverged."))
    i = _find(study, "paper-nominal")
    if i is not None:
        runs = study.runs(i)
        measured["Trajectory"] = "paper-nominal, x RMSE over the run / after the transient: " \
            + "; ".join(f"{r['controller']} {_fmt(r['metrics']['rmse']['x'])} / "
                        f"{_fmt(r['metrics']['after_transient']['rmse']['x'])} m"
                        for r in runs) + "."
        measured["Cascade"] = (
            "paper-nominal, attitude RMSE against the filtered command (rad): "
            + "; ".join(f"{c['controller']} "
                        + ", ".join(f"{a} {c['metrics']['rmse'][a]:.2g}"
                                    for a in ("roll", "pitch", "yaw"))
                        for c in runs) + ".")
    i = _find(study, "step-nominal")
    if i is not None:
        measured["Baselines"] = "step-nominal (to (1, 1, 1) m): " + "; ".join(
            f"{r['controller']} overshoot x {_fmt(r['metrics']['overshoot_percent']['x'])} %, "
            f"settling {_fmt(r['metrics']['settling_time']['x'])} s" for r in study.runs(i)) + "."
    done = [(title, text, measured[title]) for title, text in _READINGS if title in measured]
    return done, [title for title, _ in _READINGS if title not in measured]


#: Labels (HTML) and units of the numbers of the symbolic conditions.
_VALUE_LABELS = {
    "c1": ("c₁", ""), "c0": ("c₀", ""), "required": ("|D| needed", ""),
    "reach_time_s": ("T<sub>reach</sub>", "s"), "reachable_range": ("|D| reachable", ""),
    "eps": ("ε", ""), "sup_dtilde": ("sup |D̃|", ""), "M": ("M", "1/s"),
    "reaching_time_bound_s": ("T bound", "s"), "s_bound": ("|s| bound", ""),
    "error_bound_rad": ("error bound", "rad"),
}


def _condition_table(study):
    """The symbolic conditions once: ``(ids, rows)``, each row ``(condition, cells)`` with a
    cell ``(holds, [(label, number, unit)])`` per scenario (None where it is not evaluated)."""
    from markupsafe import Markup

    order, first = [], {}
    for doc in study.checks:
        for c in doc["conditions"]:
            if c["id"] not in first:
                order.append(c["id"])
                first[c["id"]] = c
    rows = []
    for cid in order:
        cells = []
        for doc in study.checks:
            c = next((c for c in doc["conditions"] if c["id"] == cid), None)
            if c is None:
                cells.append(None)
                continue
            numbers = [(Markup(_VALUE_LABELS.get(k, (k, ""))[0]), v,
                        _VALUE_LABELS.get(k, (k, ""))[1])
                       for k, v in c["values"].items() if isinstance(v, (int, float))]
            cells.append((c["holds"], numbers))
        rows.append((first[cid], cells))
    return rows


def _slug(name):
    return "".join(ch if ch.isalnum() or ch in "-_." else "-" for ch in name).strip(".") or "x"


def data_files(study):
    """Relative paths of the data written beside the page: ``{"scenarios": [toml per
    scenario], "traces": [[csv per run] per scenario]}``."""
    out = {"scenarios": [], "traces": []}
    for i, s in enumerate(study.scenarios):
        base = f"data/{i + 1:02d}-{_slug(s.name)}"
        out["scenarios"].append(f"{base}.toml")
        out["traces"].append([f"{base}/{_slug(c)}.csv" for c in study.results[i].controllers])
    return out


def _mathml(inner):
    from markupsafe import Markup

    return Markup(f'<math xmlns="http://www.w3.org/1998/Math/MathML" display="block">'
                  f"{inner}</math>")


def environment():
    """The Jinja2 environment of the toolkit's pages (autoescape, StrictUndefined).

    Compiled templates are kept in the toolkit's cache folder (Jinja2's
    ``FileSystemBytecodeCache``, which compiles a template again when its source changes):
    the report's template took 0.12-0.13 s to compile, 2 ms to load."""
    import jinja2

    from .._cache import cache_dir

    folder = cache_dir("templates")
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(template_dir())),
                             autoescape=True, undefined=jinja2.StrictUndefined,
                             keep_trailing_newline=True,
                             bytecode_cache=jinja2.FileSystemBytecodeCache(folder)
                             if folder else None)
    env.filters["num"] = _fmt
    env.filters["mathml"] = _mathml
    env.filters["anchor"] = findings.anchor
    return env


def versions():
    """Versions of the toolkit, Python and the libraries it stands on."""
    out = {"ftcanalysis": __version__, "python": platform.python_version()}
    for lib in _LIBRARIES:
        try:
            out[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            out[lib] = "not installed"
    return out


def _draw(jobs):
    """The jobs drawn on one :class:`~ftcanalysis.report.plots.FigurePool` (each job's
    function takes it as ``pool``), with the cyclic garbage collector off: matplotlib makes
    many short-lived reference cycles, and each collection walks every object of the process
    (the analyses' and the compiler's too), which cost a third of the drawing time."""
    enabled = gc.isenabled()
    gc.disable()
    pool = FigurePool()
    try:
        return [func(*args, pool=pool) for func, args in jobs]
    finally:
        if enabled:
            gc.enable()


def draw_all(jobs, workers=None):
    """Start drawing ``[func(*args, pool=...) for func, args in jobs]`` (figures) in up to
    ``workers`` forked processes (default: the usable cores; matplotlib is CPU-bound and holds
    the GIL), each on a figure pool of its own, without the cyclic garbage collector; with
    ``workers=1`` they are drawn in this process when collected. Returns ``collect()``
    (:func:`ftcanalysis._fork.start_shares`). The SVGs do not depend on the split.

    matplotlib's figure and SVG modules (about 0.4 s to import) are imported here first, once
    for the processes forked from this one."""
    import matplotlib.backends.backend_svg  # noqa: F401
    import matplotlib.figure  # noqa: F401

    return start_shares(jobs, _draw, workers)


def _period(study, i):
    t = study.results[i].trace(0)["t"]
    return float(t[1] - t[0]) if len(t) > 1 else None


def _step_rows(study):
    """``(scenario, [run, ...])`` of the scenarios with a set-point (step) reference."""
    out = []
    for i, s in enumerate(study.scenarios):
        runs = [r for r in study.runs(i)
                if any(v is not None for v in r["metrics"]["overshoot_percent"].values())]
        if runs:
            out.append((s, runs))
    return out


def render_report(study, out_dir, progress=None, use_cache=True):
    """Render the study into ``out_dir``: ``index.html``, ``metrics.json`` and ``data/`` (each
    scenario as TOML, each run's traces as CSV). With ``use_cache`` the figures and trace files
    of an earlier report with the same inputs are reused (:mod:`ftcanalysis.report.reuse`).
    A study of ``run_study(..., wait=False)`` is completed (its linear analyses waited for)
    while forked processes draw its simulation's figures, before the Bode figures are drawn.

    Returns
    -------
    dict
        Paths written (``index``, ``metrics``), the wall time of the plotting and rendering
        stages (``timings``, s) and the ``claims`` with their verdicts.
    """
    from markupsafe import Markup

    say = progress or (lambda message: None)
    t0 = time.perf_counter()
    say("plotting")
    files = data_files(study)
    # the scenarios' figures in forked processes; meanwhile the linear analyses end
    # (run_study(wait=False)) and this process draws the Bode figures. A job is one figure of
    # one scenario, listed figure by figure (each figure of every scenario, then the next), so
    # that the processes' round-robin shares are as heavy as each other
    n = len(study.scenarios)
    scenario_figs = reuse.figures([(scenario_figures, (study.scenarios[i], study.results[i],
                                                       (part,)))
                                   for part in SCENARIO_PARTS for i in range(n)],
                                  draw_all, use_cache)
    study.complete()
    claims = findings.claims(study)
    margins = study.linear[0]["loops"] if study.linear else {}
    bode = reuse.figures([(bode_figures, (study.bode, margins))],
                         lambda jobs: draw_all(jobs, workers=1), use_cache)()[0]
    by_part = scenario_figs()
    drawn = [[fig for p in range(len(SCENARIO_PARTS)) for fig in by_part[p * n + i]]
             for i in range(n)]
    sections = []
    for i, s in enumerate(study.scenarios):
        figures = [(cap, Markup(svg)) for cap, svg in drawn[i]]
        sections.append({"scenario": s, "runs": findings.ranked_runs(study.runs(i)),
                         "figures": figures, "anchor": findings.anchor(s.name),
                         "toml": files["scenarios"][i], "trace_period": _period(study, i),
                         "traces": list(zip(study.results[i].controllers, files["traces"][i]))})
    bode = [(cap, Markup(svg)) for cap, svg in bode]
    t1 = time.perf_counter()
    say("rendering")
    env = environment()
    sources, tables = _paper_tables(study)
    notes, left_out = _notes(study)
    timings = dict(study.timings)
    context = {
        "title": "ftcanalysis report",
        "claims": claims,
        "summary": summary_rows(study),
        "steps": _step_rows(study),
        "scenarios": study.scenarios,
        "paper_sources": sources,
        "paper_tables": tables,
        "notes": notes,
        "notes_left_out": left_out,
        "checks": list(zip(study.scenarios, study.checks)),
        "conditions": _condition_table(study),
        "identities": study.checks[0]["identities"] if study.checks else [],
        "linear": list(zip(study.scenarios, study.linear)),
        "bode": bode,
        "sections": sections,
        "versions": versions(),
        "manifest": [(s, to_toml(s.to_dict()), files["scenarios"][i])
                     for i, s in enumerate(study.scenarios)],
        "timings": timings,
        "tuned": _tuned_context(study, claims),
        "settling_band": SETTLING_BAND,
        "rise_fraction": RISE_FRACTION,
    }
    timings["plotting"] = t1 - t0
    timings["rendering"] = None          # not known while the page is being rendered
    html = env.get_template("report.html.j2").render(**context)
    t2 = time.perf_counter()
    say("writing data")
    os.makedirs(out_dir, exist_ok=True)
    for i, s in enumerate(study.scenarios):
        write_atomic(os.path.join(out_dir, files["scenarios"][i]), to_toml(s.to_dict()))
    # the CSVs are written in forked processes too (formatting, about 0.1 s a run)
    added = map_shares([(reuse.write_traces, (study.results[i], k, os.path.join(out_dir, path),
                                              use_cache))
                        for i in range(len(study.scenarios))
                        for k, path in enumerate(files["traces"][i])])
    if any(added):
        reuse.trim_traces()       # once, after the files are written
    timings = {**timings, "rendering": t2 - t1, "writing data": time.perf_counter() - t2}
    write_marker(out_dir, "ftc report")
    metrics_path = os.path.join(out_dir, "metrics.json")
    index_path = os.path.join(out_dir, "index.html")
    # the page and its numbers as a pair: both new or both the previous ones
    write_together({metrics_path: dumps(metrics_document(study, claims)), index_path: html})
    return {"index": index_path, "metrics": metrics_path, "timings": timings, "claims": claims}
