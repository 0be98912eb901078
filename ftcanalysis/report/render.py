"""The HTML report and ``metrics.json`` of a study (Jinja2 + matplotlib; layer L8).

The page is self-contained (inline CSS and SVG, MathML equations, no script, nothing fetched),
autoescaped with ``StrictUndefined``, and written atomically next to ``metrics.json``.
"""

import os
import platform
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from .. import __version__
from .._config import to_toml
from .._output import dumps, plain, write_atomic
from . import paper
from .plots import bode_figures, scenario_figures

__all__ = ["render_report", "metrics_document", "template_dir", "summary_rows", "environment",
           "versions"]

_LIBRARIES = ("numpy", "scipy", "numba", "sympy", "control", "jinja2", "matplotlib")
_READINGS = (
    ("Observer sign", "The printed damping term +a2 tanh(w2 Dhat / R) gives the linearised "
     "observer a trace +R a2 w2 > 0; the toolkit uses the stable -a2 form."),
    ("Observer variable", "The position NDO is printed with positions; it tracks the channel's "
     "velocity, as the general form says."),
    ("Observer range", "With a1 = a2 the estimate's rate is at most R^2 (a1 - a2 tanh(w2 Dhat / "
     "R)): large lumped disturbances are reached only slowly, if at all."),
    ("Trajectory", "Not given: a helix from the origin, r = 1 m, period 20 s, climb 0.1 m/s "
     "with a 2 s start, yaw 0, 40 s."),
    ("Baselines", "PID gains are not given: the toolkit's cascade PID with feed-forward and a "
     "clamped integrator; 'SMC' is the sliding-mode law with the observer off."),
    ("Cascade", "Virtual accelerations become thrust and desired roll / pitch; a second-order "
     "command filter gives the attitude references and their derivatives."),
    ("Claims", "The paper's tables are set beside the toolkit's numbers below, not tuned to "
     "them."),
)


def template_dir():
    """Folder of the Jinja2 templates: inside the installed package, or the source tree's."""
    here = Path(__file__).resolve().parent.parent
    for candidate in (here / "templates", here.parent / "templates"):
        if (candidate / "report.html.j2").is_file():
            return candidate
    raise FileNotFoundError("report templates not found (templates/report.html.j2)")


def _position_rmse(run):
    r = run["metrics"]["rmse"]
    return float(np.sqrt(sum(r[c] ** 2 for c in "xyz")))


def summary_rows(study):
    """Rows ``(scenario, controller, status, t_end, 3-D RMSE, x, y, z, note)`` of the summary."""
    rows = []
    for i, s in enumerate(study.scenarios):
        runs = study.runs(i)
        ok = [r for r in runs if r["status"] == "ok"]
        best = min(ok, key=_position_rmse) if ok else None
        for r in runs:
            m = r["metrics"]["rmse"]
            note = ""
            if r["status"] != "ok":
                note = f"diverged ({r['status']}) at {r['t_end']:.3f} s"
            elif r is best:
                note = "best"
            elif best is not None and _position_rmse(best) > 0:
                note = f"{_position_rmse(r) / _position_rmse(best):.3g}x the best"
            rows.append((s.name, r["controller"], r["status"], r["t_end"], _position_rmse(r),
                         m["x"], m["y"], m["z"], note))
    return rows


def metrics_document(study):
    """The ``metrics.json`` document: per scenario the runs as ``ftc compare --json`` prints
    them, the failed symbolic conditions and the linear margins. No timings (reproducible)."""
    doc = {"toolkit": {"name": "ftcanalysis", "version": __version__}, "scenarios": []}
    for i, s in enumerate(study.scenarios):
        doc["scenarios"].append({
            "scenario": s.name,
            "runs": study.runs(i),
            "conditions_failed": [c["id"] for c in study.checks[i]["conditions"]
                                  if not c["holds"]],
            "linear": {"loops": study.linear[i]["loops"],
                       "observer": study.linear[i]["observer"]},
        })
    return plain(doc)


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
    """Each reading of the paper with what the study measured about it."""
    measured = {}
    i = _find(study, "paper-fault-printed")
    r = _run(study, "paper-fault-printed", "ndo-smc")
    if r is not None:
        poles = study.checks[i]["observer"]["attitude"]["poles"]
        measured["Observer sign"] = (
            f"paper-fault-printed: NDO-SMC {r['status']} at t = {r['t_end']:.3f} s; the "
            f"printed attitude observer's poles are "
            + ", ".join(f"{p[0]:+.4g}" for p in poles) + " rad/s.")
    i = _find(study, "paper-fault-accel")
    if i is not None and "ndo-smc" in study.results[i].controllers:
        res = study.results[i]
        k = res.controllers.index("ndo-smc")
        tr = res.trace(k)
        late = tr["t"] >= study.scenarios[i].transient
        if res.status[k] == "ok" and late.any():
            rms = {c: np.sqrt(np.mean((tr[f"D_{c}"] - tr[f"Dhat_{c}"])[late] ** 2))
                   for c in ("x", "y", "z", "roll", "pitch", "yaw")}
            err = ", ".join(f"{c} {v:.3g}" for c, v in rms.items())
            measured["Observer variable"] = (
                "paper-fault-accel, NDO-SMC, RMS of D - Dhat after the transient "
                f"(m/s^2, rad/s^2): {err}.")
    i = _find(study, "paper-fault")
    if i is not None:
        doc = study.checks[i]
        rng = doc["observer"]["attitude"]["reachable_range"]
        need = ", ".join(f"{c} {doc['required']['constant'][c]:.3g}"
                         for c in ("roll", "pitch", "yaw"))
        div = ", ".join(f"{r['controller']} at {r['t_end']:.2f} s" for r in study.runs(i)
                        if r["status"] != "ok")
        measured["Observer range"] = (
            f"paper-fault: constant lumped disturbance at hover {need} rad/s^2 against "
            f"{rng:.3g} rad/s^2 reachable in {study.scenarios[i].duration:g} s. "
            + (f"Diverged: {div}." if div else "No run diverged."))
    r = _run(study, "paper-nominal", "ndo-smc")
    if r is not None:
        m = r["metrics"]
        measured["Trajectory"] = (
            f"paper-nominal, NDO-SMC: x RMSE {m['rmse']['x']:.3g} m over the run, "
            f"{_fmt(m['after_transient']['rmse']['x'])} m after the transient: the helix starts "
            "at 0.31 m/s while the vehicle is at rest. Thrust chattering with sign switching: "
            f"{m['chattering']['u1']:.4g} N/s.")
        measured["Cascade"] = (
            "paper-nominal, attitude RMSE against the filtered command (rad): "
            + "; ".join(f"{c['controller']} "
                        + ", ".join(f"{a} {c['metrics']['rmse'][a]:.2g}"
                                    for a in ("roll", "pitch", "yaw"))
                        for c in study.runs(_find(study, "paper-nominal"))) + ".")
    i = _find(study, "step-nominal")
    if i is not None:
        measured["Baselines"] = "step-nominal (to (1, 1, 1) m): " + "; ".join(
            f"{r['controller']} overshoot x {_fmt(r['metrics']['overshoot_percent']['x'])} %, "
            f"settling {_fmt(r['metrics']['settling_time']['x'])} s" for r in study.runs(i)) + "."
    measured["Claims"] = "See 'Paper against toolkit'."
    return [(title, text, measured.get(title, "Not measured in this study (its scenario is "
                                       "not among the report's scenarios)."))
            for title, text in _READINGS]


def _mathml(inner):
    from markupsafe import Markup

    return Markup(f'<math xmlns="http://www.w3.org/1998/Math/MathML" display="block">'
                  f"{inner}</math>")


def environment():
    """The Jinja2 environment of the toolkit's pages (autoescape, StrictUndefined)."""
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(template_dir())),
                             autoescape=True, undefined=jinja2.StrictUndefined,
                             keep_trailing_newline=True)
    env.filters["num"] = _fmt
    env.filters["mathml"] = _mathml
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


def render_report(study, out_dir, progress=None):
    """Render the study into ``out_dir/index.html`` and ``out_dir/metrics.json``.

    Returns
    -------
    dict
        Paths written and the wall time of the plotting and rendering stages (s).
    """
    from markupsafe import Markup

    say = progress or (lambda message: None)
    t0 = time.perf_counter()
    say("plotting")
    sections = []
    for i, s in enumerate(study.scenarios):
        figures = [(cap, Markup(svg)) for cap, svg in scenario_figures(s, study.results[i])]
        sections.append({"scenario": s, "runs": study.runs(i), "figures": figures})
    bode = [(cap, Markup(svg)) for cap, svg in bode_figures(study.bode)]
    t1 = time.perf_counter()
    say("rendering")
    env = environment()
    sources, tables = _paper_tables(study)
    timings = dict(study.timings)
    context = {
        "title": "ftcanalysis report",
        "summary": summary_rows(study),
        "scenarios": study.scenarios,
        "paper_sources": sources,
        "paper_tables": tables,
        "notes": _notes(study),
        "checks": list(zip(study.scenarios, study.checks)),
        "identities": study.checks[0]["identities"] if study.checks else [],
        "linear": list(zip(study.scenarios, study.linear)),
        "bode": bode,
        "sections": sections,
        "versions": versions(),
        "manifest": [(s, to_toml(s.to_dict())) for s in study.scenarios],
        "timings": timings,
    }
    timings["plotting"] = t1 - t0
    timings["rendering"] = None          # not known while the page is being rendered
    html = env.get_template("report.html.j2").render(**context)
    timings = {**timings, "rendering": time.perf_counter() - t1}
    os.makedirs(out_dir, exist_ok=True)
    for stale in Path(out_dir).glob(".tmp-*"):     # left by a run that was killed mid-write
        stale.unlink(missing_ok=True)
    metrics_path = os.path.join(out_dir, "metrics.json")
    index_path = os.path.join(out_dir, "index.html")
    write_atomic(metrics_path, dumps(metrics_document(study)))
    write_atomic(index_path, html)
    return {"index": index_path, "metrics": metrics_path, "timings": timings}
