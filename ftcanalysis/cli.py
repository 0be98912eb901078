"""Command line ``ftc`` (layer L9): parses arguments, calls the API, prints. No logic of its own.

Exit codes: 0 success; 1 a checked condition does not hold (``check``) or a run diverged where
``--strict`` was asked; 2 bad input.
Heavy modules (numba kernels) are imported only by the commands that need them.
"""

import argparse
import sys

from ._config import line_safe
from ._output import dumps

__all__ = ["main", "run"]

#: Largest --trace-every (anything above the longest run records its first instant only).
MAX_TRACE_EVERY = 10**9


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        message = " ".join(message.split())    # one line, whatever the argument held
        print(f"{self.prog}: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def _add_set(p, help="override a scenario key with a TOML value, e.g. faults.rho[1]=0.5"):
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help=help)


def _add_json(p):
    p.add_argument("--json", action="store_true",
                   help="print one JSON document on stdout and nothing else")


def _add_common(p):
    _add_set(p)
    _add_json(p)
    p.add_argument("--strict", action="store_true", help="exit with code 1 if a run diverges")


def _add_plugin(p):
    p.add_argument("--plugin", dest="plugins", action="append", default=[], metavar="PATH.py",
                   help="load controllers from a Python file that registers them "
                        "(repeatable)")


def _add_analysis(p):
    p.add_argument("--scenario", default="paper-nominal",
                   help="built-in name or scenario TOML file (default paper-nominal)")
    _add_set(p)
    _add_json(p)


def _parser():
    from . import __version__

    parser = _Parser(prog="ftc", description="Analyse fault-tolerant quadcopter controllers.")
    parser.add_argument("--version", action="version", version=f"ftc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("report", help="the whole paper study as one self-contained HTML page")
    p.add_argument("--scenario", action="append", dest="scenarios", metavar="S",
                   help="built-in name or scenario TOML file (repeatable; default: the paper "
                        "study)")
    p.add_argument("--study", choices=("paper", "rotors"), default=None,
                   help="the scenarios: paper (default: the paper's study) or rotors "
                        "(rotor-loss, rotor-out, gusty-hover, noisy-helix)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default reports/STUDY)")
    _add_set(p, help="override a key in every scenario")
    p.add_argument("--force", action="store_true",
                   help="write into --out even if it holds files other than a previous report")
    p.add_argument("--controllers", default=None,
                   help="comma-separated controller names (default: every registered one)")
    p.add_argument("--tuned", metavar="DIR", default=None,
                   help="add 'tuned with equal effort': the paper's faults flown with the "
                        "gains of an ftc tune output folder")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    _add_plugin(p)

    p = sub.add_parser("sweep", help="batch comparison over a fault grid or Monte-Carlo seeds")
    p.add_argument("file", metavar="FILE.toml|NAME",
                   help="sweep file, or the name of a shipped sweep (ftc sweeps lists them)")
    p.add_argument("--out", metavar="DIR", help="output folder (default reports/sweeps/NAME)")
    p.add_argument("--executor", choices=("local", "process", "dask"), default="process",
                   help="local: this process, one core; process (default): one worker per "
                        "core; dask: a distributed cluster")
    p.add_argument("--scheduler", metavar="ADDR", help="dask scheduler address (tcp://host:8786)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: cores)")
    p.add_argument("--chunk-size", type=int, default=None, metavar="N",
                   help="runs per simulator call (default: at least 4 chunks per worker, at "
                        "most 64 runs)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--resume", action="store_true", help="finish the sweep already in DIR")
    p.add_argument("--force", action="store_true", help="delete the results in DIR and start again")
    p.add_argument("--format", choices=("table", "csv", "json"), default="table",
                   help="what to print at the end: the summary table, every row as CSV, or "
                        "the summary as JSON")
    _add_plugin(p)

    p = sub.add_parser("tune", help="search a controller's gains that meet the conditions "
                                    "under a scenario's faults")
    p.add_argument("--scenario", action="append", dest="scenarios", required=True, metavar="S",
                   help="built-in name or scenario TOML file (repeatable: the worst case counts)")
    p.add_argument("--controller", help="the controller to tune")
    p.add_argument("--controllers", help="comma-separated: tune each with the same budget "
                                         "(outputs in DIR/NAME/)")
    p.add_argument("--free", action="append", default=[], metavar="KEY=[lo,hi]",
                   help="a free scenario key and its box (repeatable; default: the "
                        "controller's default set, see docs/tune.md)")
    p.add_argument("--budget", type=int, default=None, metavar="N",
                   help="candidates to evaluate (default 1200)")
    p.add_argument("--seed", type=int, default=0, metavar="K", help="seed of the search")
    p.add_argument("--min-phase-margin", type=float, default=30.0, metavar="DEG",
                   help="phase margin every loop keeps at the faults (default 30)")
    p.add_argument("--min-gain-margin", type=float, default=2.0, metavar="G",
                   help="gain margin every loop keeps at the faults (default 2)")
    p.add_argument("--weight-effort", type=float, default=None, metavar="W",
                   help="weight of the mean square input after the transient (m per N², "
                        "default 1e-6)")
    p.add_argument("--weight-chattering", type=float, default=None, metavar="W",
                   help="weight of the inputs' total variation per second (m per N/s, "
                        "default 1e-7)")
    p.add_argument("--verify-seeds", type=int, default=4, metavar="N",
                   help="seeds per disturbance scale in the verification sweep (default 4)")
    p.add_argument("--out", metavar="DIR", help="output folder (default reports/tune/NAME)")
    p.add_argument("--force", action="store_true", help="write into DIR even if it holds "
                                                        "other files")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    _add_set(p)
    _add_json(p)
    _add_plugin(p)

    p = sub.add_parser("simulate", help="one scenario, one controller")
    p.add_argument("--scenario", required=True, help="built-in name or scenario TOML file")
    p.add_argument("--controller", required=True,
                   help="a registered controller: pid | smc | ndo-smc | a --plugin's")
    p.add_argument("--out", metavar="DIR", help="write DIR/traces.csv and DIR/metrics.json")
    p.add_argument("--trace-every", type=int, default=10, metavar="N",
                   help="with --out, record every N-th control step (default 10)")
    p.add_argument("--force", action="store_true",
                   help="write into --out even if it holds other files")
    _add_common(p)
    _add_plugin(p)

    p = sub.add_parser("compare", help="one scenario, several controllers")
    p.add_argument("--scenario", required=True, help="built-in name or scenario TOML file")
    p.add_argument("--controllers", default=None,
                   help="comma-separated controller names (default: every registered one)")
    _add_common(p)
    _add_plugin(p)

    p = sub.add_parser("check", help="symbolic conditions and observer checks for a scenario")
    _add_analysis(p)
    p.add_argument("--from-trace", action="store_true",
                   help="bound the estimation error by an NDO-SMC simulation of the scenario "
                        "instead of the observer's linear analysis")

    p = sub.add_parser("linear", help="python-control analysis of the loops and observers")
    _add_analysis(p)
    p.add_argument("--controllers", default=None,
                   help="comma-separated controller names (default: every registered one)")
    _add_plugin(p)

    p = sub.add_parser("controllers", help="list the registered controllers")
    p.add_argument("--json", action="store_true",
                   help="print a JSON list of {name, description}")
    _add_plugin(p)

    p = sub.add_parser("scenarios", help="list the built-in scenarios")
    p.add_argument("--json", action="store_true", help="print the list as JSON")
    p.add_argument("--show", metavar="S",
                   help="print a scenario (built-in name or file) fully resolved, as TOML")
    _add_plugin(p)

    p = sub.add_parser("sweeps", help="list the sweeps shipped with the package")
    p.add_argument("--json", action="store_true",
                   help="print a JSON list of {name, description, path}")
    p.add_argument("--show", metavar="NAME", help="print a shipped sweep file")

    p = sub.add_parser("keys", help="every scenario key with its type, unit, default and range")
    p.add_argument("prefix", nargs="?", default="",
                   help="only the keys that start with this (e.g. controllers.pid)")
    p.add_argument("--json", action="store_true", help="print the list as JSON")
    _add_plugin(p)
    return parser


class _EscapedOutput:
    """A text stream that shows control and formatting characters as escapes (``\\x1b``),
    so that user strings printed in tables cannot clear the screen, set the window title or
    reorder the line; newlines pass."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        return self._stream.write("".join(c if c.isprintable() or c == "\n" else
                                          repr(c)[1:-1] for c in text))

    def flush(self):
        self._stream.flush()


def _fail(problems):
    for line in problems:
        # one line per problem, whatever characters the input held
        print("".join(c if c.isprintable() else repr(c)[1:-1] for c in line), file=sys.stderr)
    return 2


def _controllers(text, flag="--controllers"):
    """Registered controller names from a comma-separated option (None: every one)."""
    from ._config import ConfigError
    from .controllers import controller_names, get_controller

    if text is None:
        return controller_names()
    names = [c.strip() for c in text.split(",") if c.strip()]
    if not names:
        raise ConfigError([f"{flag}: must name at least one controller (choose from "
                           f"{', '.join(controller_names())})"])
    problems = []
    for c in names:
        try:
            get_controller(c, flag)
        except ConfigError as exc:
            problems += exc.problems
    if len(set(names)) != len(names):
        problems.append(f"{flag}: names a controller twice")
    if problems:
        raise ConfigError(problems)
    return names


def _load_plugins(args):
    from .controllers import load_plugins

    load_plugins(getattr(args, "plugins", ()))


def _fmt(v, digits=4):
    return "-" if v is None else f"{v:.{digits}g}" if isinstance(v, float) else str(v)


def _table(headers, rows):
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(headers)]
    lines = ["  ".join(str(h).rjust(w) for h, w in zip(headers, widths)),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(str(c).rjust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)


def _print_runs(runs, title):
    print(title)
    print()
    rows = []
    for r in runs:
        m = r["metrics"]
        rows.append([r["controller"], r["status"], _fmt(r["t_end"])]
                    + [_fmt(m["rmse"][c]) for c in ("x", "y", "z")]
                    + [_fmt(m["max_error"][c]) for c in ("x", "y", "z")]
                    + [_fmt(m["rmse"][c]) for c in ("roll", "pitch", "yaw")])
    print(_table(["controller", "status", "t_end[s]", "rmse_x[m]", "rmse_y[m]", "rmse_z[m]",
                  "max_x[m]", "max_y[m]", "max_z[m]", "rmse_roll", "rmse_pitch",
                  "rmse_yaw[rad]"], rows))
    print()
    rows = []
    for r in runs:
        m = r["metrics"]
        rows.append([r["controller"]]
                    + [_fmt(m["control_effort"][u]) for u in ("u1", "u2", "u3", "u4")]
                    + [_fmt(m["chattering"][u]) for u in ("u1", "u2", "u3", "u4")])
    print(_table(["controller", "effort_U1[N2s]", "effort_U2", "effort_U3", "effort_U4[N2m2s]",
                  "chat_U1[N/s]", "chat_U2", "chat_U3", "chat_U4[Nm/s]"], rows))
    steps = [r for r in runs if any(v is not None for v in r["metrics"]["overshoot_percent"]
                                    .values())]
    if steps:
        print()
        rows = [[r["controller"]]
                + [_fmt(r["metrics"]["overshoot_percent"][c], 3) for c in ("x", "y", "z")]
                + [_fmt(r["metrics"]["settling_time"][c], 3) for c in ("x", "y", "z")]
                + [_fmt(r["metrics"]["rise_time"][c], 3) for c in ("x", "y", "z")]
                for r in steps]
        print(_table(["controller", "overshoot_x[%]", "overshoot_y", "overshoot_z",
                      "settle_x[s]", "settle_y", "settle_z", "rise_x[s]", "rise_y", "rise_z"],
                     rows))
    diverged = [r for r in runs if r["status"] != "ok"]
    for r in diverged:
        print(f"\n{r['controller']}: diverged ({r['status']}) at t = {r['t_end']:.3f} s; "
              "metrics cover the run up to then")


def _cmd_scenarios(args):
    from .scenarios import BUILTINS

    if args.show:
        from ._config import to_toml
        from .scenarios import load_scenario

        print(to_toml(load_scenario(args.show).to_dict()))
        return 0
    if args.json:
        print(dumps([{"name": k, "description": v[0]} for k, v in BUILTINS.items()]), end="")
    else:
        width = max(map(len, BUILTINS))
        for name, (description, _) in BUILTINS.items():
            print(f"{name.ljust(width)}  {description}")
    return 0


def _cmd_sweeps(args):
    from ._config import ConfigError, read_toml_file
    from .batch.spec import resolve_sweep, shipped_sweeps

    shipped = shipped_sweeps()
    if args.show:
        if args.show not in shipped:
            resolve_sweep(args.show)      # the error with the closest name
            raise ConfigError([f"sweeps: {line_safe(args.show)}: not a shipped sweep"])
        print(shipped[args.show].read_text(encoding="utf-8"), end="")
        return 0
    # the description is all the list needs: the files are read, not validated and expanded
    rows = [{"name": name, "path": str(path),
             "description": read_toml_file(path, "missing")[0].get("description", "")}
            for name, path in shipped.items()]
    if args.json:
        print(dumps(rows), end="")
        return 0
    width = max((len(r["name"]) for r in rows), default=0)
    for r in rows:
        print(f"{r['name'].ljust(width)}  {r['description']}")
    return 0


def _cmd_keys(args):
    from ._config import ConfigError, describe_keys
    from .scenarios import Scenario

    rows = [r for r in describe_keys(Scenario) if r["key"].startswith(args.prefix)]
    if not rows:
        raise ConfigError([f"keys: {line_safe(args.prefix)}: no key starts with this"])
    if args.json:
        print(dumps(rows), end="")
        return 0
    table = [[r["key"], r["type"], r["unit"] or "-", "-" if r["default"] is None
              else str(r["default"]), r["range"] or "-", r["description"]] for r in rows]
    print(_table(["key", "type", "unit", "default", "range", "description"], table))
    return 0


def _cmd_controllers(args):
    from .controllers import CONTROLLERS, controller_names

    rows = [{"name": n, "description": CONTROLLERS[n].description} for n in controller_names()]
    if args.json:
        print(dumps(rows), end="")
    else:
        width = max(len(r["name"]) for r in rows)
        for r in rows:
            print(f"{r['name'].ljust(width)}  {r['description']}")
    return 0


def _cmd_simulate(args):
    from ._output import write_json, write_marker
    from .scenarios import ConfigError, load_scenario
    from .simulator import simulate

    from .controllers import get_controller

    get_controller(args.controller, "--controller")
    if not 1 <= args.trace_every <= MAX_TRACE_EVERY:
        raise ConfigError([f"--trace-every: must be within [1, {MAX_TRACE_EVERY}] "
                           f"(got {args.trace_every})"])
    scenario = load_scenario(args.scenario, args.overrides)
    if args.out:
        from ._output import SIMULATE_FILES, check_out_dir

        check_out_dir(args.out, SIMULATE_FILES, args.force)
    result = simulate(scenario, args.controller, traces=bool(args.out),
                      trace_every=args.trace_every)
    from .columns import nested_units

    doc = {**result.run_json(0), "units": nested_units()}
    if args.out:
        import os

        try:
            write_marker(args.out, "ftc simulate")
            result.to_csv(os.path.join(args.out, "traces.csv"))
            write_json(os.path.join(args.out, "metrics.json"), doc)
        except OSError as exc:
            raise ConfigError([f"{args.out}: cannot write output ({exc.strerror})"]) from None
    if args.json:
        print(dumps(doc), end="")
    else:
        _print_runs([doc], f"scenario {scenario.name}: {scenario.description}")
        if args.out:
            print(f"\nwrote {args.out}/traces.csv and {args.out}/metrics.json")
    return 1 if args.strict and doc["status"] != "ok" else 0


def _cmd_compare(args):
    from .scenarios import load_scenario
    from .simulator import compare

    controllers = _controllers(args.controllers)
    scenario = load_scenario(args.scenario, args.overrides)
    result = compare(scenario, controllers, traces=False)
    runs = [result.run_json(i) for i in range(len(result))]
    if args.json:
        from .columns import nested_units

        print(dumps({"scenario": scenario.name, "runs": runs, "units": nested_units()}), end="")
    else:
        _print_runs(runs, f"scenario {scenario.name}: {scenario.description}")
    return 1 if args.strict and any(r["status"] != "ok" for r in runs) else 0


def _cmd_check(args):
    from .analysis.cached import all_hold, check
    from .scenarios import load_scenario

    scenario = load_scenario(args.scenario, args.overrides)
    trace = None
    if args.from_trace:
        from .simulator import simulate

        trace = simulate(scenario, "ndo-smc", traces=True, trace_every=1).trace(0)
    doc = check(scenario, trace)
    if args.json:
        print(dumps(doc), end="")
    else:
        print(f"scenario {scenario.name}: conditions of the NDO-SMC design "
              f"(observer sign: {doc['observer']['sign']})\n")
        for c in doc["conditions"]:
            mark = "holds" if c["holds"] else "FAILS"
            print(f"[{mark}] {c['id']}: {c['expression']}")
            print(f"        {c['detail']}")
        held = sum(c["holds"] for c in doc["conditions"])
        print(f"\n{held} of {len(doc['conditions'])} conditions hold; the printed observer sign "
              f"is {'stable' if doc['observer']['printed_sign_stable'] else 'unstable'} for "
              "every positive choice of gains")
    return 0 if all_hold(doc) else 1


def _cmd_linear(args):
    from .analysis.cached import linear_numbers
    from .scenarios import load_scenario

    scenario = load_scenario(args.scenario, args.overrides)
    doc = linear_numbers(scenario, controllers=_controllers(args.controllers))
    if args.json:
        print(dumps(doc), end="")
        return 0
    print(f"scenario {scenario.name}: loops at hover, broken at the plant input")
    print(f"switching terms {doc['switching']}\n")
    rows = []
    for ch, by_ctrl in doc["loops"].items():
        for name, m in by_ctrl.items():
            if not m["linear_model"]:
                rows.append([ch, name, m["note"]] + ["-"] * 10)
                continue
            pred = ", ".join(f"{v:.3g}@{w}" for w, v in m["predicted_error_amplitude"].items())
            rows.append([ch, name, _fmt(m["gain_margin"], 3), _fmt(m["gain_margin_lower"], 3),
                         _fmt(m["phase_margin_deg"], 3), _fmt(m["crossover_rad_s"], 3),
                         _fmt(m["delay_margin_s"], 3), _fmt(m["bandwidth_rad_s"], 3),
                         _fmt(m["peak_sensitivity"], 3), _fmt(m["rho_min"], 3),
                         _fmt(m["rho_min_with_bias"], 3),
                         _fmt(m.get("rho_min_attitude"), 3), pred or "-"])
    print("healthy loops (effectiveness 1):")
    print(_table(["channel", "controller", "GM", "GM_low", "PM[deg]", "w_c[rad/s]", "DM[s]",
                  "BW[rad/s]", "Ms", "rho_min", "rho_min_bias", "rho_att", "error amp @ rad/s"],
                 rows))
    print("\nrho_att: effectiveness of the roll (y) or pitch (x) moment below which the "
          "horizontal cascade goes unstable")
    faulty = [[ch, name, _fmt(m["at_faults"]["rho"], 3)]
              + [_fmt(m["at_faults"][k], 3) for k in ("gain_margin", "gain_margin_lower",
                                                      "phase_margin_deg", "crossover_rad_s",
                                                      "delay_margin_s", "peak_sensitivity")]
              for ch, by_ctrl in doc["loops"].items() for name, m in by_ctrl.items()
              if m["linear_model"] and m["at_faults"]["rho"] != 1.0]
    if faulty:
        print("\nloops at the scenario's faults (rho L, rho: effectiveness of the channel's "
              "actuator, with vehicle.rotors the diagonal of M diag(e) M^-1 times faults.rho; "
              "biases do not change a linear margin):")
        print(_table(["channel", "controller", "rho", "GM", "GM_low", "PM[deg]", "w_c[rad/s]",
                      "DM[s]", "Ms"], faulty))
    print()
    for loop_name, o in doc["observer"].items():
        poles = (o["note"] if o["poles"] is None else
                 ", ".join(f"{re:.4g}" + (f"{im:+.4g}j" if im else "") for re, im in o["poles"]))
        res = ", ".join(f"{w} rad/s: {v:.3f}" for w, v in o["residual_at"].items())
        print(f"{loop_name} observer: Dhat/D = {o['transfer_function']}; poles {poles}; "
              f"-3 dB bandwidth {_fmt(o['bandwidth_rad_s'])} rad/s")
        if res:
            print(f"  uncompensated fraction |1 - G(jw)| of the scenario's disturbances: {res}")
    return 0


def _cmd_report(args):
    import os
    import time

    from ._config import ConfigError
    from ._output import REPORT_FILES, check_out_dir
    from .report import STUDIES, render_report, run_study, summary_rows
    from .scenarios import load_scenario, parse_overrides

    if args.study and args.scenarios:
        raise ConfigError(["--study, --scenario: choose one"])
    scenarios, problems = [], []
    for name in args.scenarios or STUDIES[args.study or "paper"]:
        try:                      # collect every scenario's problems before stopping
            scenarios.append(load_scenario(name, args.overrides))
        except ConfigError as exc:
            problems += exc.problems
    if problems:
        raise ConfigError(problems)
    controllers = _controllers(args.controllers)
    tuned = None
    if args.tuned:
        from .report.tuned import READINGS, load_tuned, tuned_scenarios

        tuned = load_tuned(args.tuned)
        missing = [c for c in controllers if c not in tuned]
        if missing:
            raise ConfigError([f"{args.tuned}: --tuned: no tuned gains for "
                               f"{', '.join(missing)} (tune them, or name --controllers)"])
        names = {s.name for s in scenarios}
        scenarios += [load_scenario(r, args.overrides) for r in READINGS if r not in names]
        scenarios += [s for s in tuned_scenarios(tuned, parse_overrides(args.overrides))
                      if s.name not in names]
    out = args.out or os.path.join("reports", args.study or "paper")
    check_out_dir(out, REPORT_FILES, args.force)

    def say(message):
        if not args.quiet:
            print(f"ftc report: {message}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    # the linear analyses go on while the report draws the simulation's figures
    study = run_study(scenarios, progress=say, controllers=controllers, wait=False)
    if tuned is not None:
        study.tuned = {"source": args.tuned, "gains": tuned}
    try:
        written = render_report(study, out, progress=say)
    except OSError as exc:
        raise ConfigError([f"{out}: cannot write the report ({exc.strerror})"]) from None
    rows = [[r["scenario"], r["controller"], r["status"], _fmt(r["t_end"]),
             str(r["rank"] or "-"), _fmt(r["rmse_3d_after"]), r["note"]]
            for r in summary_rows(study)]
    print(_table(["scenario", "controller", "status", "t_end[s]", "rank",
                  "rmse_3d_after_transient[m]", "note"], rows))
    print()
    print(_table(["verdict", "claim"], [[c["verdict"], c["claim"]]
                                        for c in written["claims"]]))
    stages = ", ".join(f"{k} {v:.2f} s" for k, v in written["timings"].items())
    print(f"\nwrote {written['index']} and {written['metrics']} "
          f"({time.perf_counter() - t0:.1f} s: {stages})")
    return 0


def _cmd_sweep(args):
    import os

    from ._config import ConfigError
    from .batch import load_sweep, run_sweep
    from .batch.store import StoreError

    problems = []
    if args.resume and args.force:
        problems.append("--resume, --force: choose one")
    for flag, value in (("--workers", args.workers), ("--chunk-size", args.chunk_size)):
        if value is not None and value < 1:
            problems.append(f"{flag}: must be >= 1 (got {value})")
    if args.scheduler and args.executor != "dask":
        problems.append("--scheduler: only with --executor dask")
    if problems:
        raise ConfigError(problems)
    spec = load_sweep(args.file)
    out = args.out or os.path.join("reports", "sweeps", spec.name)
    from ._output import SWEEP_FILES, check_out_dir

    check_out_dir(out, SWEEP_FILES, args.force)
    try:
        outcome = run_sweep(spec, out, executor=args.executor, workers=args.workers,
                            scheduler=args.scheduler, resume=args.resume, force=args.force,
                            chunk_size=args.chunk_size, progress=not args.quiet)
    except StoreError as exc:
        raise ConfigError([str(exc)]) from None
    except OSError as exc:
        raise ConfigError([f"{out}: cannot write the sweep's results ({exc.strerror})"]) \
            from None
    if args.format == "csv":
        with open(outcome.csv, encoding="utf-8") as fh:
            sys.stdout.write(fh.read())
        return 0
    if args.format == "json":
        print(dumps(outcome.summary), end="")
        return 0
    s = outcome.summary
    def interval(ci):
        return "-" if ci is None else f"{_fmt(ci[0], 3)}-{_fmt(ci[1], 3)}"

    rows = [[c, d["runs"], d["diverged"], d["failed"], _fmt(d["failure_rate"], 3),
             interval(d["failure_rate_ci95"]), _fmt(d["rmse_mean"]), _fmt(d["rmse_median"]),
             _fmt(d["rmse_cvar95"])]
            for c, d in s["controllers"].items()]
    print(f"sweep {spec.name}: {outcome.total} runs ({outcome.ran} run now), failure threshold "
          f"{spec.failure_threshold} m\n")
    print(_table(["controller", "runs", "diverged", "failed", "failure_rate", "95%_exact",
                  "rmse_mean[m]", "rmse_median[m]", "rmse_cvar95[m]"], rows))
    from .report.sweep import envelope_sentences

    sentences = envelope_sentences(spec, s)
    if sentences:
        print()
        for sentence in sentences:
            print(sentence)
    print(f"\nwrote {outcome.store}, {outcome.csv} and {outcome.html}")
    return 0


def _tune_spec(args, name, tables, overrides):
    import math

    from ._config import ConfigError
    from .tune import DEFAULT_BUDGET, Targets, TuneSpec, Weights, default_free, parse_free

    problems = []
    budget = DEFAULT_BUDGET if args.budget is None else args.budget
    if not 1 <= budget <= 1_000_000:
        problems.append(f"--budget: must be within [1, 1000000] (got {budget})")
    if not 0 <= args.seed < 2**32:
        problems.append(f"--seed: must be within [0, 4294967295] (got {args.seed})")
    if not 1 <= args.verify_seeds <= 1000:
        problems.append(f"--verify-seeds: must be within [1, 1000] (got {args.verify_seeds})")
    for flag, value in (("--min-phase-margin", args.min_phase_margin),
                        ("--min-gain-margin", args.min_gain_margin),
                        ("--weight-effort", args.weight_effort),
                        ("--weight-chattering", args.weight_chattering)):
        if value is not None and not (math.isfinite(value) and value >= 0):
            problems.append(f"{flag}: must be a finite number >= 0 (got {value})")
    if problems:
        raise ConfigError(problems)
    free = parse_free(args.free, tables[0]) if args.free else default_free(name)
    weights = Weights(**{k: v for k, v in (("effort", args.weight_effort),
                                           ("chattering", args.weight_chattering))
                         if v is not None})
    return TuneSpec(scenarios=tuple(args.scenarios), controller=name, free=free, budget=budget,
                    seed=args.seed, targets=Targets(args.min_phase_margin, args.min_gain_margin),
                    weights=weights, overrides=tuple(overrides), verify_seeds=args.verify_seeds)


def _cmd_tune(args):
    import os

    from ._config import ConfigError
    from ._output import TUNE_FILES, check_out_dir, write_marker, write_together
    from .scenarios import load_scenario, parse_overrides
    from .tune import failure_summary, tuned_document
    from .tune.run import base_tables

    if bool(args.controller) == bool(args.controllers):
        raise ConfigError(["--controller, --controllers: give one of them"])
    names = [args.controller] if args.controller else _controllers(args.controllers)
    if args.controller:
        _controllers(args.controller, "--controller")
    if args.free and len(names) > 1:
        raise ConfigError(["--free: with --controllers every controller is tuned over its "
                           "default keys; tune one --controller to name free keys"])
    overrides = parse_overrides(args.overrides)
    for ref in args.scenarios:
        load_scenario(ref, overrides)         # every scenario valid with the overrides
    stem = os.path.splitext(os.path.basename(args.scenarios[0]))[0]
    out = args.out or os.path.join("reports", "tune", f"{stem}-{'-'.join(names)}")
    check_out_dir(out, TUNE_FILES | set(names), args.force)
    from .report.tune import render_tune

    def say(message):
        if not args.quiet:
            print(f"ftc tune: {message}", file=sys.stderr, flush=True)

    tables = base_tables(args.scenarios, overrides)
    specs = [_tune_spec(args, name, tables, overrides) for name in names]
    docs, code = {}, 0
    write_marker(out, "ftc tune")
    for spec in specs:
        folder = out if len(specs) == 1 else os.path.join(out, spec.controller)
        if len(specs) > 1:
            say(f"{spec.controller}: {len(spec.free)} free keys, budget {spec.budget}")
        from .tune import tune

        doc = tune(spec, folder, progress=say)
        files = {os.path.join(folder, "tune.json"): dumps(doc)}
        if doc["best"] is not None:
            files[os.path.join(folder, "tuned.toml")] = tuned_document(
                spec, doc["best"]["values"], tables, folder)
        try:
            write_together(files)
            render_tune(doc, folder)
        except OSError as exc:
            raise ConfigError([f"{folder}: cannot write the outputs ({exc.strerror})"]) from None
        docs[spec.controller] = doc
        if doc["interrupted"]:
            code = 130
        elif doc["best"] is None:
            say(failure_summary(doc))
            code = max(code, 1)
    if len(specs) > 1:
        write_together({os.path.join(out, "tune.json"): dumps(
            {"controllers": {c: {"folder": c, "best": d["best"], "before": d["before"],
                                 "after": d["after"], "verification": d["verification"]}
                             for c, d in docs.items()}})})
    if args.json:
        print(dumps(docs if len(docs) > 1 else docs[names[0]]), end="")
    else:
        _print_tune(docs, out, len(specs) > 1)
    return code


def _print_tune(docs, out, several):
    import os

    rows = []
    for c, d in docs.items():
        for label, rec in (("scenario's", d["before"]), ("tuned", d["after"])):
            for run in (rec or {}).get("runs", []) or [None]:
                ver = d["verification"][0] if d["verification"] and label == "tuned" else None
                rows.append([c, label, run["scenario"] if run else "-",
                             (run["status"] + ("" if run["status"] == "ok" else
                                               f" at {run['t_end']:.3f} s")) if run else "-",
                             _fmt(run["rmse_3d_after_transient"]) if run else "-",
                             (f"{ver['failed']}/{ver['runs']}" if ver else "-")])
    print(_table(["controller", "gains", "scenario", "status", "rmse_3d_after_transient[m]",
                  "verification failed"], rows))
    for c, d in docs.items():
        folder = os.path.join(out, c) if several else out
        t = d["timings"]
        print(f"\n{c}: {len(d['candidates'])} candidates, {d['feasible']} feasible, "
              f"{t['candidates_per_s']:.1f} candidates/s; wrote {folder}/tune.json, "
              + (f"{folder}/tuned.toml, " if d["best"] else "") + f"{folder}/index.html")


_COMMANDS = {"report": _cmd_report, "sweep": _cmd_sweep, "simulate": _cmd_simulate,
             "compare": _cmd_compare, "check": _cmd_check, "linear": _cmd_linear,
             "tune": _cmd_tune,
             "sweeps": _cmd_sweeps,
             "scenarios": _cmd_scenarios, "controllers": _cmd_controllers, "keys": _cmd_keys}


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _interrupted(exc):
    """Whether ``exc`` was raised while a KeyboardInterrupt was being handled."""
    while exc is not None:
        if isinstance(exc, KeyboardInterrupt):
            return True
        exc = exc.__context__
    return False


def main(argv=None):
    """Entry point of ``ftc``; returns the exit code.

    SIGINT and SIGTERM stop a command cleanly: outputs are written atomically (the previous
    complete file or none), a sweep's store keeps every finished chunk and can be resumed.
    """
    import signal

    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:             # --help (0) or a usage error (2, already printed)
        return exc.code if isinstance(exc.code, int) else 2
    from ._config import ConfigError

    previous = signal.getsignal(signal.SIGTERM)
    try:
        signal.signal(signal.SIGTERM, _interrupt)
    except ValueError:          # not the main thread (embedded use): leave it alone
        previous = None
    human = not getattr(args, "json", False) and getattr(args, "format", "table") == "table"
    stdout = sys.stdout
    if human:                     # JSON escapes by itself; CSV is data, written as it is
        sys.stdout = _EscapedOutput(stdout)
    import warnings

    def one_line_warning(message, category, *_args, **_kwargs):
        _fail([f"ftc {args.command}: warning: {message}"])

    try:
        with warnings.catch_warnings():
            warnings.showwarning = one_line_warning
            _load_plugins(args)
            return _COMMANDS[args.command](args)
    except ConfigError as exc:
        return _fail(exc.problems)
    except (KeyboardInterrupt, RuntimeError) as exc:
        # a KeyboardInterrupt inside a lock's wait (a thread or a process starting) can come
        # out as the lock's "release unlocked lock"
        if not isinstance(exc, KeyboardInterrupt) and not _interrupted(exc):
            raise
        print(f"ftc {args.command}: interrupted; outputs are the previous complete ones or "
              "none" + ("; finish with --resume" if args.command == "sweep" else ""),
              file=sys.stderr)
        return 130
    finally:
        sys.stdout = stdout
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def run():
    """Console entry point: ``main()``, then exit without being interrupted while exiting.

    Before exiting, the live objects are moved to the collector's permanent generation
    (``gc.freeze``): the interpreter's shutdown would otherwise run cyclic collections over
    every object of the modules loaded (numba, SciPy, matplotlib, python-control), 0.3-0.45 s
    after a simulation or a report, for nothing (the command's files are written and closed;
    ``atexit`` handlers and reference-counted finalizers still run)."""
    import gc
    import signal

    code = main()
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the work is done; let exit finish
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    run()
