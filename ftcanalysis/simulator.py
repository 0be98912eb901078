"""Fixed-step batch simulator of the full nonlinear faulty system (layer L4).

Every run of a batch is one lane of a compiled kernel: classic RK4 on the plant at ``dt`` with
the commands held over the step (zero-order hold), the controller advanced at its own rate
(``control.rate``, every step by default) on the measured state, the disturbances evaluated at
the RK4 stage times. The runs are grouped by composition (:mod:`ftcanalysis.kernel`: one
compiled kernel per controller and measurement stage); the Python side has no loop over time or
runs, and each kernel spreads its runs over the cores.

A run stops early, with a status and a time, when its state is not finite, its roll or pitch
passes the tilt limit, or its position is farther from the reference than the bound
(``[divergence]`` of the scenario); the other runs go on. Metrics are streamed (memory does not
grow with duration); traces are recorded only when asked for.
"""

import os
from dataclasses import dataclass

import numpy as np

from ._config import ConfigError
from . import _fork
from ._floattext import csv_lines
from ._output import write_atomic
from .controllers import get_controller
from .disturbances import N_TERM_FIELDS, TERM, evaluate, terms
from .faults import apply_fault
from .kernel import (LIMITS, ROTOR_OUT, STAGE_COLUMNS, STATUS, TRACE_BASE, Composition,
                     build_kernel, stage_columns)
from .metrics import N_ACC, finalize, nested
from .model.dynamics import plant_rhs
from .model.state import N_STATES
from .scenarios import Scenario
from .trajectory import N_REF, reference
from .timeline import SIGNAL, signal

__all__ = ["simulate", "compare", "SimResult", "STATUS", "TRACE_NAMES", "closed_loop_step",
           "trace_names"]

#: Trace columns every run has (``traces.csv``); a batch adds the other outputs of its
#: controllers (:func:`trace_names`).
TRACE_NAMES = TRACE_BASE

#: Traces are recorded by default for batches up to this size.
AUTO_TRACE_RUNS = 16


def trace_names(controllers, compositions=()):
    """Trace columns of a batch of the named controllers: :data:`TRACE_NAMES`, then every
    other output of the controllers, in order of first appearance, then the columns the
    ``compositions``' stages add (rotor thrusts, what the controllers read, the wind), in the
    order of :data:`~ftcanalysis.kernel.STAGE_COLUMNS`."""
    names = list(TRACE_NAMES)
    seen = set(names)
    for c in dict.fromkeys(controllers):
        for n in get_controller(c).outputs:
            if n not in seen:
                seen.add(n)
                names.append(n)
    added = {c for comp in compositions for c in stage_columns(comp)}
    return tuple(names) + tuple(c for c in STAGE_COLUMNS if c in added)


def composition_of(scenario, controller):
    """The :class:`~ftcanalysis.kernel.Composition` of ``scenario`` flown by ``controller``."""
    return Composition(controller,
                       measurement="sensors" if scenario.sensors.on else "ideal",
                       actuator="virtual" if scenario.vehicle.rotors.layout == "none"
                       else "rotors",
                       environment="wind" if scenario.wind.on else "still")


@dataclass
class SimResult:
    """Result of a batch: per-run status, end time, metrics and (optionally) traces.

    Attributes
    ----------
    scenarios : list of Scenario
    controllers : list of str
        Controller of each run.
    status : ndarray of str, shape (n,)
        ``"ok"`` or the divergence reason (:data:`STATUS`).
    t_end : ndarray, shape (n,)
        Time at which each run ended (s); the duration unless it diverged.
    metrics : dict of str to ndarray, shape (n,)
        Flat metrics (:data:`ftcanalysis.metrics.METRIC_NAMES`); NaN where one does not apply.
    traces : ndarray, shape (n, rows, len(trace_names)) or None
        Recorded samples; rows past ``trace_rows[i]`` are NaN.
    trace_rows : ndarray of int, shape (n,)
    trace_names : tuple of str
        Columns of ``traces`` (:func:`trace_names` of the batch's controllers).
    """

    scenarios: list
    controllers: list
    status: np.ndarray
    t_end: np.ndarray
    metrics: dict
    traces: np.ndarray | None
    trace_rows: np.ndarray
    trace_names: tuple = TRACE_NAMES

    def __len__(self):
        return len(self.scenarios)

    @property
    def ok(self):
        """Boolean mask of the runs that did not diverge."""
        return self.status == "ok"

    def trace(self, i=0):
        """Traces of run ``i`` as a dict of column name to 1-D array (recorded rows only)."""
        if self.traces is None:
            raise ValueError("this result has no traces: simulate with traces=True")
        data = self.traces[i, :self.trace_rows[i]]
        out = {name: data[:, j] for j, name in enumerate(self.trace_names)}
        # k * dt in floating point (0.35000000000000003): the times as written, to 1e-12 s
        out["t"] = np.round(out["t"], 12)
        return out

    def run_json(self, i=0):
        """JSON-ready dict of run ``i``: scenario, controller, status, t_end, metrics."""
        return {
            "scenario": self.scenarios[i].name,
            "controller": self.controllers[i],
            "status": str(self.status[i]),
            "t_end": float(self.t_end[i]),
            "after_transient_from": float(self.scenarios[i].steady_from),
            "metrics": nested(self.metrics, i),
        }

    def to_csv(self, path, i=0):
        """Write run ``i``'s traces to ``path`` atomically (empty cells where a value is NaN)."""
        data = self.trace(i)
        values = np.column_stack([np.asarray(data[n], dtype=np.float64)
                                  for n in self.trace_names])

        def blocks(rows=20_000):
            # streamed a block of rows at a time: the text is never whole in memory
            yield ",".join(self.trace_names) + "\n"
            for start in range(0, len(values), rows):
                yield csv_lines(values[start:start + rows])   # repr's shortest form

        write_atomic(path, blocks())

    def subset(self, runs):
        """The result of the runs ``runs`` (indices) only."""
        runs = list(runs)
        return SimResult(
            scenarios=[self.scenarios[i] for i in runs],
            controllers=[self.controllers[i] for i in runs], status=self.status[runs],
            t_end=self.t_end[runs], metrics={k: v[runs] for k, v in self.metrics.items()},
            traces=None if self.traces is None else self.traces[runs],
            trace_rows=self.trace_rows[runs], trace_names=self.trace_names)

    @classmethod
    def concat(cls, parts):
        """One result of the runs of several results, in order (without traces)."""
        return cls(
            scenarios=[s for p in parts for s in p.scenarios],
            controllers=[c for p in parts for c in p.controllers],
            status=np.concatenate([p.status for p in parts]),
            t_end=np.concatenate([p.t_end for p in parts]),
            metrics={k: np.concatenate([p.metrics[k] for p in parts]) for k in parts[0].metrics},
            traces=None, trace_rows=np.concatenate([p.trace_rows for p in parts]),
            trace_names=parts[0].trace_names)

    def to_pandas(self, i=0):
        """Run ``i``'s traces as a tidy pandas ``DataFrame``: one row per recorded instant,
        one column per trace name (``docs/outputs.md``), indexed by ``t`` (s).

        ``df.attrs`` holds ``units`` (column -> unit), ``scenario``, ``controller``,
        ``status`` and ``t_end``. Needs pandas (``pip install pandas``).
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("SimResult.to_pandas needs pandas: pip install pandas") from None
        from .columns import trace_unit

        data = self.trace(i)
        df = pd.DataFrame({n: data[n] for n in self.trace_names}).set_index("t")
        df.attrs.update(units={n: trace_unit(n) for n in self.trace_names},
                        scenario=self.scenarios[i].name, controller=self.controllers[i],
                        status=str(self.status[i]), t_end=float(self.t_end[i]))
        return df

    def plot(self, runs=None):
        """The report's figures of runs of one scenario (default: every run, when they share
        their scenario, else run 0): a list of ``(caption, matplotlib Figure)``.

        Needs traces (``simulate(..., traces=True)``; ``compare`` records them by default).
        """
        from .report.plots import scenario_plots

        if self.traces is None:
            raise ValueError("this result has no traces: simulate with traces=True")
        if runs is None:
            same = all(s == self.scenarios[0] for s in self.scenarios)
            runs = range(len(self)) if same else [0]
        runs = list(runs)
        if any(self.scenarios[i] != self.scenarios[runs[0]] for i in runs):
            raise ValueError("plot: the runs must share their scenario")
        return scenario_plots(self.scenarios[runs[0]], self.subset(runs))

    def _repr_html_(self):
        """A table of the runs (status, end time, 3-D position RMSE) for notebooks."""
        from html import escape

        rows = []
        for i in range(len(self)):
            m = nested(self.metrics, i)
            cells = [self.scenarios[i].name, self.controllers[i], str(self.status[i]),
                     f"{self.t_end[i]:.4g}"] + [
                "–" if v is None else f"{v:.4g}"
                for v in (m["rmse_3d"], m["after_transient"]["rmse_3d"])]
            rows.append("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in cells) + "</tr>")
        head = "".join(f"<th>{h}</th>" for h in (
            "scenario", "controller", "status", "t_end [s]", "RMSE 3-D [m]",
            "after the transient [m]"))
        return (f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody>"
                f"</table><p>SimResult of {len(self)} runs"
                f"{'' if self.traces is None else ', with traces'}.</p>")


def _shared(items, key, make):
    """``[make(item) for item in items]``, each made once per distinct ``key(item)``.

    A batch's runs share most of their parts: identical runs are often one object, and a
    sweep's cases are built from one base scenario and share every table their axes do not
    touch (:func:`ftcanalysis.batch.spec.case_scenario`). Keys of ``id``s are safe because
    ``items`` holds their objects for the call, and the parts are frozen dataclasses: the same
    object packs to the same numbers. The values made are shared: read them, never change them
    in place.
    """
    made, out = {}, []
    for item in items:
        k = key(item)
        if k not in made:
            made[k] = make(item)
        out.append(made[k])
    return out


def _tables(scenarios):
    """The runs' disturbance terms (:func:`~ftcanalysis.disturbances.terms`); the seed draws
    only a noise disturbance's terms."""
    def key(s):
        noisy = any(d.kind == "noise" for d in s.disturbances)
        return id(s.disturbances), s.disturbance_scale, s.seed if noisy else None
    return _shared(scenarios, key, lambda s: terms(s.scaled_disturbances, s.seed))


def _pack(scenarios, cls, tables=None, signalled=None):
    """Kernel arrays of runs that share the controller class ``cls``.

    ``tables``: the runs' disturbance terms (computed when omitted); the runs ``signalled``
    (a boolean mask) read theirs from a precomputed signal instead and get an empty table.
    Each part is packed once per distinct object (:func:`_shared`).
    """
    n = len(scenarios)
    if tables is None:
        tables = _tables(scenarios)
    n_terms = max(1, max(len(t) for t in tables))
    table = np.zeros((n, n_terms, N_TERM_FIELDS))
    table[:, :, TERM["start"]] = np.inf   # padding rows never start
    for r, t in enumerate(tables):
        if signalled is None or not signalled[r]:
            table[r, :len(t)] = t

    def packed(key, make):
        return np.array(_shared(scenarios, key, make))

    def every(name):
        return [getattr(s, name) for s in scenarios]

    return dict(
        x0=np.zeros((n, N_STATES)),
        veh=packed(lambda s: id(s.vehicle), lambda s: s.vehicle.pack()),
        fp=packed(lambda s: (id(s.faults), id(s.vehicle)), lambda s: s.faults.pack(s.vehicle)),
        tp=packed(lambda s: id(s.trajectory), lambda s: s.trajectory.pack()),
        p=packed(id, cls.pack).reshape(n, cls.layout().size),
        table=table,
        lim=packed(lambda s: id(s.divergence), lambda s: LIMITS.pack(s.divergence)),
        dt=np.array(every("dt")),
        n_steps=np.array(every("n_steps"), dtype=np.int64),
        control_every=np.array(every("control_every"), dtype=np.int64),
        transient=np.array(every("steady_from")),
        sp=packed(lambda s: (id(s.sensors), s.dt * s.control_every,
                            s.seed if s.sensors.on else None),
                  lambda s: s.sensors.pack(s.dt * s.control_every, s.seed)),
        wp=packed(lambda s: (id(s.wind), s.seed if s.wind.on else None),
                  lambda s: s.wind.pack(s.seed)),
    )


#: Most memory (bytes) the precomputed signals of one batch may take; runs past it evaluate
#: their disturbances and reference at every step.
SIGNAL_BUDGET = 256 * 2**20


def _signals(scenarios, tables, budget=None):
    """The signals of the runs (:func:`ftcanalysis.timeline.signal`), one per distinct
    (disturbance terms, trajectory, time step).

    Returns ``(base, stride, signal)``: at step ``k`` run ``r`` reads its disturbances from row
    ``base[r] + 1 + k * stride[r]`` of ``signal`` and its reference from row
    ``base[r] + k * stride[r]``. Runs that share their signal with no other run and runs whose
    signal would exceed :data:`SIGNAL_BUDGET` read the two zero rows at the top (stride 0),
    keep their table and evaluate their reference.
    """
    budget = SIGNAL_BUDGET if budget is None else budget
    n = len(scenarios)
    base, stride = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    paths = _shared(scenarios, lambda s: id(s.trajectory), lambda s: s.trajectory.pack())
    keys = [(t.tobytes(), tp.tobytes(), s.dt) for s, t, tp in zip(scenarios, tables, paths)]
    steps, users = {}, {}
    for key, s in zip(keys, scenarios):
        steps[key] = max(steps.get(key, 0), s.n_steps)
        users[key] = users.get(key, 0) + 1
    blocks, length, index = [np.zeros((2, SIGNAL.size))], 2, {}
    for r, key in enumerate(keys):
        if users[key] < 2:      # a signal of one run saves nothing
            continue
        if key not in index and (length + steps[key] + 1) * SIGNAL.size * 8 <= budget:
            index[key] = length
            blocks.append(signal(tables[r], paths[r], scenarios[r].dt, steps[key]))
            length += steps[key] + 1
        if key in index:
            base[r], stride[r] = index[key], 1
    return base, stride, np.concatenate(blocks)


def _needs_compiling(kernel):
    """Whether ``kernel`` is compiled neither in this process nor in numba's disk cache (for
    the current source). False when that cannot be told, or when there is no disk cache."""
    if kernel.signatures:
        return False
    try:
        index = kernel._cache._cache_file   # numba's cache has no public query for this
        return not os.path.exists(index._index_path) or not index._load_index()
    except (AttributeError, OSError, ValueError):
        return False


def _compile_kernels(jobs):
    for comp, args in jobs:
        build_kernel(comp)(*args)


def _precompile(jobs):
    """Compile the kernels of a batch that are not compiled yet at the same time, in forked
    processes (one per usable core, :func:`ftcanalysis._fork.can_fork`) that fill numba's disk
    cache (a kernel compiles on one core for seconds, holding the GIL); the calls that follow
    load them from the cache. Anything that goes wrong leaves the compiling to the calls.

    ``jobs``: ``(composition, (kernel, m, per_run, shared, outputs))`` of :func:`simulate`.
    """
    todo = [(comp, (*(v[:0] for v in per_run), *shared, *(v[:0] for v in outputs)))
            for comp, (kernel, _, per_run, shared, outputs) in jobs if _needs_compiling(kernel)]
    if len(todo) < 2 or not _fork.can_fork():
        return
    workers = min(_fork.usable_cores(), len(todo))
    # the calls compile whatever a worker did not
    _fork.start(_compile_kernels, [todo[w::workers] for w in range(workers)])()


def _run_calls(calls):
    """Run kernel calls ``(kernel, m, per_run, shared, outputs)`` over the numba threads.

    Each call's ``m`` runs are cut into contiguous slices of about ``total / threads`` runs, and
    the slices of every call share one pool of threads (the kernels release the GIL; slices are
    views, so the kernels write ``outputs`` in place). A batch of three controllers with one
    run each thus uses every core, as one kernel over three runs would.
    """
    import numba

    total = sum(c[1] for c in calls)
    threads = max(1, min(numba.get_num_threads(), total))
    size = max(1, -(-total // threads))
    tasks = [(kernel, a, min(m, a + size), per_run, shared, outputs)
             for kernel, m, per_run, shared, outputs in calls for a in range(0, m, size)]

    import queue
    import threading

    work = queue.SimpleQueue()
    for task in tasks:
        work.put(task)
    failures = []

    def worker():
        while True:
            try:
                kernel, a, b, per_run, shared, outputs = work.get_nowait()
            except queue.Empty:
                return
            try:
                kernel(*(v[a:b] for v in per_run), *shared, *(v[a:b] for v in outputs))
            except BaseException as exc:        # re-raised in the calling thread
                failures.append(exc)
                return

    # The compiled kernels run in daemon threads while this thread waits in short steps, so
    # that SIGINT and SIGTERM are handled within a fraction of a second even during one long
    # run (a kernel cannot be stopped, but the process can leave it behind and exit). A signal
    # that arrives while they start is raised once they have all started, in the loop below.
    pool = [threading.Thread(target=worker, daemon=True, name="ftc-kernel")
            for _ in range(min(threads, len(tasks)))]
    with _fork.stops_deferred():
        for t in pool:
            t.start()
    for t in pool:
        while t.is_alive():
            t.join(0.1)
    if failures:
        raise failures[0]


#: Largest memory the traces of one batch may take (bytes).
TRACE_BUDGET = 2 * 2**30


def _every_for(n, n_steps, names):
    """The smallest trace_every whose traces fit :data:`TRACE_BUDGET`."""
    rows = TRACE_BUDGET // (8 * n * len(names))
    return max(1, -(-int(n_steps.max()) // max(1, rows - 1)))


def simulate(scenarios, controller, traces=None, trace_every=10):
    """Simulate a batch of scenarios, each with a controller.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        The runs (n). They may differ in every value, durations and time steps included.
    controller : str or sequence of str
        A registered controller name (:func:`ftcanalysis.controllers.controller_names`) for all
        runs, or one per run.
    traces : bool, optional
        Record traces; by default only for batches of at most ``AUTO_TRACE_RUNS`` runs.
    trace_every : int
        Record every ``trace_every``-th integration step (1 records them all).

    Returns
    -------
    SimResult

    Raises
    ------
    ConfigError
        For an unknown controller name (with the closest registered one), or traces larger
        than :data:`TRACE_BUDGET`.
    """
    scenarios = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    n = len(scenarios)
    controllers = [controller] * n if isinstance(controller, str) else list(controller)
    if len(controllers) != n:
        raise ValueError(f"got {len(controllers)} controllers for {n} scenarios")
    for name in dict.fromkeys(controllers):
        get_controller(name)
    if not 1 <= int(trace_every) < 2**63:
        raise ValueError("trace_every must be within [1, 2**63)")
    trace_every = int(trace_every)
    if traces is None:
        traces = n <= AUTO_TRACE_RUNS
    compositions = _shared(zip(scenarios, controllers),
                           lambda sc: (id(sc[0].sensors), id(sc[0].vehicle), id(sc[0].wind), sc[1]),
                           lambda sc: composition_of(*sc))
    names = trace_names(controllers, set(compositions))
    column = {c: j for j, c in enumerate(names)}
    n_steps = np.array([s.n_steps for s in scenarios], dtype=np.int64)
    n_rows = int(n_steps.max()) // trace_every + 1 if traces and n else 0
    size = n * n_rows * len(names) * 8
    if size > TRACE_BUDGET:
        raise ConfigError([f"traces: {n} runs x {n_rows} rows x {len(names)} columns would take "
                           f"{size / 2**30:.1f} GiB (at most {TRACE_BUDGET / 2**30:g} GiB); "
                           f"record fewer rows (--trace-every {_every_for(n, n_steps, names)} "
                           "or more) or a shorter run"])
    trace = np.full((n, n_rows, len(names)), np.nan)
    acc = np.zeros((n, N_ACC))
    status = np.zeros(n, dtype=np.int64)
    t_end = np.zeros(n)
    rows = np.zeros(n, dtype=np.int64)
    rot = np.full((n, ROTOR_OUT.size), np.nan)
    groups = {}
    for i, comp in enumerate(compositions):
        groups.setdefault(comp, []).append(i)
    tables = _tables(scenarios)
    sig_base, sig_stride, sig_table = _signals(scenarios, tables)   # one for every composition
    calls = []
    for comp, idx in groups.items():
        cls = get_controller(comp.controller)
        p = _pack([scenarios[i] for i in idx], cls, [tables[i] for i in idx], sig_stride[idx])
        m = len(idx)
        out_cols = np.array([column[o] for o in (*cls.outputs, *stage_columns(comp))],
                            dtype=np.int64)
        outputs = [np.zeros((m, N_ACC)), np.full((m, n_rows, len(names)), np.nan),
                   np.zeros(m, dtype=np.int64), np.zeros(m), np.zeros(m, dtype=np.int64),
                   np.full((m, ROTOR_OUT.size), np.nan)]
        per_run = [p["x0"], p["veh"], p["fp"], p["tp"], p["p"], p["table"], p["lim"], p["dt"],
                   p["n_steps"], p["control_every"], p["transient"], p["sp"], p["wp"],
                   sig_base[idx], sig_stride[idx]]
        calls.append((build_kernel(comp), m, per_run, (trace_every, out_cols, sig_table),
                      outputs))
    _precompile([(comp, call) for comp, call in zip(groups, calls)])
    _run_calls(calls)
    for idx, call in zip(groups.values(), calls):
        g_acc, g_trace, g_status, g_t_end, g_rows, g_rot = call[4]
        acc[idx], status[idx], t_end[idx], rows[idx] = g_acc, g_status, g_t_end, g_rows
        rot[idx] = g_rot
        if n_rows:
            trace[idx] = g_trace
    dt = np.array([s.dt for s in scenarios])
    step_like = np.array([s.trajectory.kind == "hover" for s in scenarios], dtype=bool)
    return SimResult(
        scenarios=scenarios,
        controllers=controllers,
        status=np.array([STATUS[c] for c in status], dtype=object),
        t_end=t_end,
        metrics=finalize(acc, dt, step_like, rot),
        traces=trace if traces else None,
        trace_rows=rows,
        trace_names=names,
    )


def compare(scenario, controllers=None, **options):
    """One scenario under several controllers (default: every registered one), as one batch.

    Returns
    -------
    SimResult
        Run ``i`` is ``controllers[i]``.
    """
    from .controllers import controller_names

    controllers = controller_names() if controllers is None else list(controllers)
    return simulate([scenario] * len(controllers), controllers, **options)


def closed_loop_step(scenario, controller):
    """Python-level pieces of the sampled-data closed loop of one run, for reference solvers.

    Returns ``(control, plant, cs0)``: ``control(t, x, cs) -> (U, u)`` computes the commands at a
    control instant and advances the controller state ``cs`` (start from a copy of ``cs0``, the
    zero state of the controller's layout followed by its work slots, whose values are not
    state: integrate ``cs[:cls.state.size]`` only) by the control period;
    ``plant(t, x, u) -> x'`` is the plant's right-hand side with the scenario's disturbances.
    Used by tests and benchmarks to integrate the same loop with ``scipy.integrate.solve_ivp``
    or python-control.
    """
    cls = get_controller(controller)
    p = _pack([scenario], cls)
    veh, fp, tp, gains, table = p["veh"][0], p["fp"][0], p["tp"][0], p["p"][0], p["table"][0]
    dt = float(p["dt"][0]) * int(p["control_every"][0])
    out, ref, d = np.full(cls.outputs.size, np.nan), np.empty(N_REF), np.empty(6)
    u_index = [cls.outputs[f"U{i}"] for i in range(1, 5)]

    def control(t, x, cs):
        reference(t, tp, ref)
        cls.step(t, np.ascontiguousarray(x, dtype=np.float64), ref, cs, gains, veh, dt, out)
        U = out[u_index].copy()
        u = np.empty(4)
        apply_fault(t, U, fp, u)
        return U, u

    def plant(t, x, u):
        evaluate(t, table, d)
        xdot = np.empty(N_STATES)
        plant_rhs(np.ascontiguousarray(x, dtype=np.float64), u, d, veh, xdot)
        return xdot

    return control, plant, np.zeros(cls.state.size + cls.work.size)
