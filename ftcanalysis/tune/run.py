"""``ftc tune``: search the free gains of one controller against a set of scenarios.

A candidate is a value for each free key. For each scenario it first meets the conditions of
:mod:`ftcanalysis.tune.constraints` (symbolic and linear; cheap), and only then is it simulated,
all the candidates of a generation and all the scenarios in one batch of the compiled
simulator. The objective is the worst case over the scenarios of

    J = rmse_3d after the transient [m] + w_effort * effort + w_chattering * chattering

with ``effort`` the mean square of the four inputs after the transient (N², N² m²) and
``chattering`` their total variation per second after the transient (N/s, N m/s), summed over the
inputs; the weights (m per unit) are small so that the RMSE decides and the other two break
ties. A run that diverges scores ``DIVERGED + 1 - t_end / duration`` (worse than any flight that
survives, better the longer it flew); a candidate that fails a condition scores ``INFEASIBLE``
plus the sum of its shortfalls, and is never simulated.
"""

import math
import os
import time
from dataclasses import dataclass, field


from .._config import build, check, line_safe
from ..batch.spec import case_table, parse_key
from ..model.state import INPUT_NAMES
from ..scenarios import BUILTINS, Scenario, _cross_check, _scenario_dict
from ..simulator import simulate
from .constraints import Targets, conditions
from .search import generation_size, minimise

__all__ = ["TuneSpec", "Weights", "tune", "DEFAULT_BUDGET", "DIVERGED", "INFEASIBLE"]

#: Candidates evaluated by default (whole generations; about 10 of them for 8 free keys).
DEFAULT_BUDGET = 1200
#: Objective of a candidate one of whose runs diverges (plus the share of the run not flown).
DIVERGED = 100.0
#: Objective of a candidate that fails a condition (plus the sum of its shortfalls).
INFEASIBLE = 1000.0


@dataclass(frozen=True)
class Weights:
    """Weights of the secondary terms (m per unit of the term)."""

    effort: float = 1e-6
    chattering: float = 1e-7


@dataclass(frozen=True)
class TuneSpec:
    """What to tune: scenarios (built-in names or files), one controller, the free keys."""

    scenarios: tuple
    controller: str
    free: tuple
    budget: int = DEFAULT_BUDGET
    seed: int = 0
    targets: Targets = field(default_factory=Targets)
    weights: Weights = field(default_factory=Weights)
    overrides: tuple = ()
    verify_scales: tuple = (0.5, 2.0, 16)
    verify_seeds: int = 4

    @property
    def keys(self):
        return tuple(f.key for f in self.free)


def base_tables(scenarios, overrides=()):
    """The scenario table of each scenario (built-in name or file) with the ``--set``
    overrides (parsed ``(key, tokens, value)`` triples)."""
    from .._config import set_key

    tables = []
    for ref in scenarios:
        data, _ = _scenario_dict(str(ref))
        for _, tokens, value in overrides:
            set_key(data, tokens, value)
        tables.append(data)
    return tables


def start_values(spec, tables):
    """The free keys' values in the first scenario (the gains the scenario flies with)."""
    from .._config import to_dict

    flat = to_dict(build(Scenario, tables[0]))
    out = {}
    for key in spec.keys:
        node = flat
        for tok in parse_key(key):
            node = node[tok]
        out[key] = float(node)
    return out


def _run_terms(result, i, scenario, weights):
    m = result.metrics
    status = str(result.status[i])
    effort = sum(float(m[f"after_transient_control_effort_{u}"][i]) for u in INPUT_NAMES)
    span = max(scenario.duration - scenario.steady_from, scenario.dt)
    run = {"scenario": scenario.name, "status": status, "t_end": float(result.t_end[i]),
           "rmse_3d_after_transient": float(m["after_transient_rmse_3d"][i]),
           "effort": effort / span,
           "chattering": sum(float(m[f"after_transient_chattering_{u}"][i]) for u in INPUT_NAMES)}
    if status == "ok" and all(math.isfinite(run[k]) for k in ("rmse_3d_after_transient",
                                                               "effort", "chattering")):
        run["objective"] = (run["rmse_3d_after_transient"] + weights.effort * run["effort"]
                            + weights.chattering * run["chattering"])
    else:
        run["objective"] = DIVERGED + 1.0 - run["t_end"] / scenario.duration
    return run


class Evaluator:
    """The objective of a generation, recording every candidate it evaluates."""

    def __init__(self, spec, tables, progress=None):
        self.spec, self.tables, self.progress = spec, tables, progress
        self.records = []
        self.seconds = {"constraints": 0.0, "simulation": 0.0}
        self.simulated_runs = 0
        self.generation = 0
        self.margins = {}           # loops whose margins are computed (fault_margins' cache)
        self.t0 = time.perf_counter()

    def candidate(self, values):
        """Conditions of ``values`` (``{key: value}``) on each scenario: ``(scenarios, failed,
        shortfall, seconds)``."""
        scenarios, failed, shortfall = [], [], 0.0
        t = time.perf_counter()
        for table in self.tables:
            data = case_table(table, self.spec.keys, list(values.values()),
                              table.get("seed", 0))
            problems = check(Scenario, data)
            scenario = build(Scenario, data) if not problems else None
            problems += _cross_check(scenario) if scenario is not None else []
            if problems:
                failed.append({"scenario": table.get("name"), "id": "valid",
                               "detail": f"{problems[0][0]}: {problems[0][1]}"})
                shortfall += 1.0
                scenarios.append(None)
                continue
            for c in conditions(scenario, self.spec.controller, self.spec.targets,
                                self.margins, stop_early=True):
                if not c["holds"]:
                    failed.append({"scenario": scenario.name, "id": c["id"],
                                   "detail": c["detail"]})
                    shortfall += c["shortfall"]
            scenarios.append(scenario)
        return scenarios, failed, shortfall, time.perf_counter() - t

    def evaluate(self, rows, count=True, simulate_all=False):
        """Records of the candidates ``rows`` (``{key: value}`` each), simulated together.

        ``count``: part of the search (numbered, in :attr:`records`, reported); otherwise a
        reference, which ``simulate_all`` flies even when it fails a condition."""
        staged = []
        for values in rows:
            scenarios, failed, shortfall, seconds = self.candidate(values)
            staged.append((values, scenarios, failed, shortfall))
            if count:
                self.seconds["constraints"] += seconds
        batch = [(k, s) for k, (_, scenarios, failed, _) in enumerate(staged)
                 if simulate_all or not failed for s in scenarios if s is not None]
        runs = {k: [] for k in range(len(staged))}
        if batch:
            t = time.perf_counter()
            result = simulate([s for _, s in batch], self.spec.controller, traces=False)
            if count:
                self.seconds["simulation"] += time.perf_counter() - t
                self.simulated_runs += len(batch)
            for i, (k, s) in enumerate(batch):
                runs[k].append(_run_terms(result, i, s, self.spec.weights))
        records = []
        for k, (values, _, failed, shortfall) in enumerate(staged):
            feasible = not failed
            objective = (max(r["objective"] for r in runs[k]) if feasible
                         else INFEASIBLE + shortfall)
            records.append({"values": values, "feasible": feasible, "failed": failed,
                            "objective": objective, "runs": runs[k]})
        if count:
            for r in records:
                r["index"], r["generation"] = len(self.records), self.generation
                self.records.append(r)
            self.generation += 1
            self._report(records)
        return records

    def describe(self, values):
        """Every condition, the margins at the faults and the runs of one candidate (for the
        before/after table)."""
        from ..analysis.linear import fault_margins

        record = self.evaluate([values], count=False, simulate_all=True)[0]
        record["conditions"], record["margins"] = [], []
        for table in self.tables:
            data = case_table(table, self.spec.keys, list(values.values()),
                              table.get("seed", 0))
            if check(Scenario, data):
                continue
            scenario = build(Scenario, data)
            record["conditions"].append(
                {"scenario": scenario.name,
                 "conditions": [{k: c[k] for k in ("id", "holds", "detail")} for c in
                                conditions(scenario, self.spec.controller, self.spec.targets,
                                           self.margins)]})
            margins = fault_margins(scenario, self.spec.controller, self.margins).values()
            pm = [m["phase_margin_deg"] for m in margins if "note" not in m]
            gm = [m["gain_margin"] for m in margins if "note" not in m]
            record["margins"].append({"scenario": scenario.name,
                                      "min_phase_margin_deg": min(pm) if pm else None,
                                      "min_gain_margin": min(gm) if gm else None})
        return record

    def __call__(self, Z):
        rows = [{f.key: f.value(z) for f, z in zip(self.spec.free, row)} for row in Z]
        return [r["objective"] for r in self.evaluate(rows)]

    def best(self):
        """The feasible record with the least objective, or None."""
        feasible = [r for r in self.records if r["feasible"]]
        return min(feasible, key=lambda r: (r["objective"], r["index"])) if feasible else None

    def _report(self, records):
        if self.progress is None:
            return
        n = len(self.records)
        rate = n / max(time.perf_counter() - self.t0, 1e-9)
        infeasible = sum(not r["feasible"] for r in records)
        best = self.best()
        shown = (f"best {best['objective']:.4g}" + (" m" if best["objective"] < DIVERGED else
                                                    " (every feasible candidate diverges)")
                 if best else "no feasible candidate yet")
        self.progress(f"generation {self.generation}: {n} candidates, {infeasible} of the last "
                      f"{len(records)} infeasible (not simulated), {rate:.1f} candidates/s, "
                      f"{shown}")


def _slug(text):
    import re

    return re.sub(r"[^A-Za-z0-9._-]+", "-", str(text)).strip("-.") or "scenario"


def tuned_document(spec, values, tables, out_dir):
    """The scenario file of the tuned gains: ``base`` the first scenario, the free keys set."""
    from .._config import set_key, to_toml

    ref = str(spec.scenarios[0])
    base = ref if ref in BUILTINS else os.path.relpath(os.path.abspath(ref),
                                                        os.path.abspath(out_dir))
    doc = {}
    full = case_table(tables[0], spec.keys, list(values.values()), tables[0].get("seed", 0))
    for _, tokens, value in spec.overrides:
        if _indexed(tokens):
            _copy_path(doc, full, tokens)
        else:
            set_key(doc, tokens, value)
    for key in spec.keys:
        tokens = parse_key(key)
        if _indexed(tokens):
            _copy_path(doc, full, tokens)
        else:
            set_key(doc, tokens, values[key])
    name = _slug(f"{tables[0].get('name', 'scenario')}-tuned-{spec.controller}")
    header = {"name": name, "base": base,
              "description": f"{tables[0].get('name')} with {spec.controller} gains from ftc "
                             f"tune (seed {spec.seed}, budget {spec.budget})"}
    return to_toml({**header, **doc}) + "\n"


def _indexed(tokens):
    return any(isinstance(t, int) for t in tokens)


def _copy_path(doc, full, tokens):
    """Copy the whole array an indexed key lies in (TOML cannot set one element)."""
    head = []
    for t in tokens:
        if isinstance(t, int):
            break
        head.append(t)
    src, dst = full, doc
    for t in head[:-1]:
        src, dst = src[t], dst.setdefault(t, {})
    dst[head[-1]] = src[head[-1]]


def verification_sweep(spec, values, ref, seed):
    """The text of the Monte-Carlo sweep that verifies ``values`` on scenario ``ref``."""
    from .._config import to_toml

    lo, hi, n = spec.verify_scales
    base = ref if ref in BUILTINS else os.path.abspath(ref)
    sets = {k: v for k, _, v in spec.overrides}
    sets.update(values)
    doc = {"name": _slug(f"verify-{ref}-{spec.controller}"),
           "description": f"tuned {spec.controller} gains on {ref}: disturbance scale "
                          f"{lo:g}-{hi:g}, {spec.verify_seeds} seeds",
           "base": base, "controllers": [spec.controller], "seeds": spec.verify_seeds,
           "seed": seed, "set": sets,
           "axes": {"disturbance_scale": {"linspace": [float(lo), float(hi), int(n)]}}}
    return to_toml(doc) + "\n"


def verify(spec, values, out_dir, progress=None):
    """Run the verification sweep of ``values`` on each scenario; their summaries."""
    from ..batch import load_sweep, run_sweep
    from .._output import write_atomic

    out = []
    for k, ref in enumerate(spec.scenarios):
        folder = os.path.join(out_dir, "verify", _slug(os.path.basename(str(ref))))
        path = folder + ".toml"
        write_atomic(path, verification_sweep(spec, values, str(ref), spec.seed + k))
        sweep = load_sweep(path)
        outcome = run_sweep(sweep, folder, executor="local", force=True, progress=False)
        doc = outcome.summary["controllers"][spec.controller]
        out.append({"scenario": str(ref), "sweep": os.path.relpath(path, out_dir),
                    "results": os.path.relpath(outcome.csv, out_dir), **doc})
        if progress:
            ci = doc["failure_rate_ci95"]
            progress(f"verification on {ref}: {doc['failed']} of {doc['runs']} runs failed "
                     f"(95 % interval {ci[0]:.3f}-{ci[1]:.3f})")
    return out


def tune(spec, out_dir, progress=None):
    """Tune ``spec.controller``'s free keys; returns the ``tune.json`` document.

    Parameters
    ----------
    spec : TuneSpec
    out_dir : str
        Where the verification sweeps go (``out_dir/verify/``).
    progress : callable, optional
        Told one line per generation and per verification.

    Returns
    -------
    dict
        ``candidates`` (every evaluated candidate with its failed conditions and objective),
        ``best`` (None when no candidate met the conditions), ``before`` and ``after`` (the
        scenario's own gains and the best, each with every condition, margins and runs),
        ``verification``, ``timings`` and ``interrupted``.
    """
    tables = base_tables(spec.scenarios, spec.overrides)
    evaluator = Evaluator(spec, tables, progress)
    start = start_values(spec, tables)
    inside = {k: min(f.hi, max(f.lo, v)) for (k, v), f in zip(start.items(), spec.free)}
    before = evaluator.describe(start)
    interrupted = False
    t0 = time.perf_counter()
    try:
        minimise(evaluator, [f.bounds for f in spec.free], spec.budget, spec.seed)
    except KeyboardInterrupt:
        interrupted = True
    search_s = time.perf_counter() - t0
    best = evaluator.best()
    after = evaluator.describe(best["values"]) if best is not None else None
    verification, verify_s = [], 0.0
    if best is not None and not interrupted:
        t = time.perf_counter()
        verification = verify(spec, best["values"], out_dir, progress)
        verify_s = time.perf_counter() - t
    sim_runs = max(evaluator.simulated_runs, 1)
    per_run = evaluator.seconds["simulation"] / sim_runs
    skipped = sum(len(spec.scenarios) for r in evaluator.records if not r["feasible"])
    n = len(evaluator.records)
    return {
        "controller": spec.controller,
        "scenarios": [str(s) for s in spec.scenarios],
        "free": [{"key": f.key, "lo": f.lo, "hi": f.hi, "scale": "log" if f.log else "linear",
                  "start": start[f.key], "start_inside_box": inside[f.key] == start[f.key]}
                 for f in spec.free],
        "budget": spec.budget, "seed": spec.seed,
        "generation_size": generation_size(len(spec.free), spec.budget),
        "targets": {"phase_margin_deg": spec.targets.phase_margin_deg,
                    "gain_margin": spec.targets.gain_margin},
        "weights": {"effort": spec.weights.effort, "chattering": spec.weights.chattering},
        "objective": "worst case over the scenarios of rmse_3d after the transient [m] "
                     "+ w_effort * effort + w_chattering * chattering",
        "candidates": evaluator.records,
        "feasible": sum(r["feasible"] for r in evaluator.records),
        "best": best,
        "before": before,
        "after": after,
        "verification": verification,
        "interrupted": interrupted,
        "timings": {
            "search_s": search_s, "constraints_s": evaluator.seconds["constraints"],
            "simulation_s": evaluator.seconds["simulation"], "verification_s": verify_s,
            "candidates_per_s": n / search_s if search_s > 0 else None,
            "simulated_runs": evaluator.simulated_runs,
            "runs_not_simulated": skipped,
            "simulation_s_saved_estimate": skipped * per_run,
        },
    }


def failure_summary(doc):
    """One line saying which conditions kept every candidate out (for exit 1)."""
    counts = {}                 # insertion order: the order of the conditions (causes first)
    for r in doc["candidates"]:
        for f in r["failed"]:
            counts[f["id"]] = counts.get(f["id"], 0) + 1
    if not counts:
        return "no candidate was evaluated"
    order = list(counts)
    top = sorted(counts.items(), key=lambda kv: (-kv[1], order.index(kv[0])))[:3]
    example = next(f for r in doc["candidates"] for f in r["failed"] if f["id"] == top[0][0])
    return (f"no candidate of {len(doc['candidates'])} meets the conditions; most often failed: "
            + ", ".join(f"{k} ({n})" for k, n in top)
            + f"; e.g. {example['scenario']}: {line_safe(example['detail'])}")
