"""Fixed-step batch simulator of the full nonlinear faulty system (layer L4).

Every run of a batch is one lane of a compiled kernel: classic RK4 on the plant at ``dt`` with
the commands held over the step (zero-order hold), the controller and observer advanced once per
step, the disturbances evaluated at the RK4 stage times. The Python side has no loop over time
or runs; the kernel spreads the runs over the cores.

A run stops early, with a status and a time, when its state is not finite, its roll or pitch
passes the tilt limit, or its position is farther from the reference than the bound
(``[divergence]`` of the scenario); the other runs go on. Metrics are streamed (memory does not
grow with duration); traces are recorded only when asked for.
"""

from dataclasses import dataclass

import numpy as np
from numba import prange

from ._jit import cached_njit, njit
from ._output import write_atomic
from .controllers import CONTROLLERS, pack_gains
from .controllers.cascade import (
    N_COUT,
    N_CSTATE,
    N_WORK,
    OUT_BU,
    OUT_CMD,
    OUT_DHAT,
    OUT_S,
    OUT_U,
    control_step,
)
from .disturbances import N_TERM_FIELDS, evaluate, terms
from .faults import apply_fault
from .metrics import N_ACC, accumulate, finalize, nested
from .model.dynamics import plant_rhs
from .model.state import CHANNELS, INPUT_NAMES, N_STATES, STATE_NAMES
from .scenarios import ConfigError, Scenario
from .trajectory import N_REF, reference

__all__ = ["simulate", "compare", "SimResult", "STATUS", "TRACE_NAMES", "closed_loop_step"]

#: Run status by code; anything but "ok" is a divergence reason.
STATUS = ("ok", "non-finite", "tilt-limit", "position-error")

#: Columns of the traces (and of ``traces.csv``).
TRACE_NAMES = (
    ("t",) + STATE_NAMES + ("x_ref", "y_ref", "z_ref", "roll_cmd", "pitch_cmd", "yaw_cmd")
    + tuple(f"U{i}" for i in range(1, 5)) + INPUT_NAMES
    + tuple(f"D_{c}" for c in CHANNELS) + tuple(f"Dhat_{c}" for c in CHANNELS)
    + tuple(f"s_{c}" for c in CHANNELS) + tuple(f"d_{c}" for c in CHANNELS)
)
_T = 0
_STATE = 1
_REF = _STATE + N_STATES
_CMD = _REF + 3
_UCMD = _CMD + 3
_UAPP = _UCMD + 4
_D = _UAPP + 4
_DHAT = _D + 6
_S = _DHAT + 6
_DEXT = _S + 6
N_TRACE = _DEXT + 6
assert N_TRACE == len(TRACE_NAMES)

#: Traces are recorded by default for batches up to this size.
AUTO_TRACE_RUNS = 16


@njit
def _diverged(x, ref, tilt, bound):
    for i in range(N_STATES):
        if not np.isfinite(x[i]):
            return 1
    if abs(x[3]) > tilt or abs(x[4]) > tilt:
        return 2
    dx, dy, dz = x[0] - ref[0], x[1] - ref[1], x[2] - ref[2]
    if dx * dx + dy * dy + dz * dz > bound * bound:
        return 3
    return 0


@njit
def _rk4(x, u, t, dt, table, veh, k1, k2, k3, k4, xt, d):
    """One RK4 step of the plant with ``u`` held.

    ``k1`` must hold F(t, x) on entry; on return ``d`` holds the disturbances at ``t + dt``
    (the next step's ``d(t)``).
    """
    for i in range(N_STATES):
        xt[i] = x[i] + 0.5 * dt * k1[i]
    evaluate(t + 0.5 * dt, table, d)
    plant_rhs(xt, u, d, veh, k2)
    for i in range(N_STATES):
        xt[i] = x[i] + 0.5 * dt * k2[i]
    plant_rhs(xt, u, d, veh, k3)
    for i in range(N_STATES):
        xt[i] = x[i] + dt * k3[i]
    evaluate(t + dt, table, d)
    plant_rhs(xt, u, d, veh, k4)
    for i in range(N_STATES):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit
def _run_one(x, veh, fp, tp, g, table, lim, dt, n_steps, transient, every, acc, trace):
    """Simulate one run in place; returns ``(status code, t_end, trace rows written)``."""
    cs = np.zeros(N_CSTATE)
    out = np.empty(N_COUT)
    work = np.empty(N_WORK)
    ref = np.empty(N_REF)
    u = np.empty(4)
    u_prev = np.zeros(4)
    d = np.empty(6)
    err = np.empty(6)
    k1, k2, k3, k4, xt = (np.empty(N_STATES), np.empty(N_STATES), np.empty(N_STATES),
                          np.empty(N_STATES), np.empty(N_STATES))
    tracing = trace.shape[0] > 0
    rows = 0
    evaluate(0.0, table, d)   # d holds the disturbances at t throughout the loop
    for k in range(n_steps + 1):
        t = k * dt
        reference(t, tp, ref)
        status = _diverged(x, ref, lim[0], lim[1])
        if status != 0:
            return status, t, rows
        last = k == n_steps   # the final instant is traced, not counted in the metrics
        control_step(x, ref, cs, g, veh, dt, out, work)
        U = out[OUT_U:OUT_U + 4]
        apply_fault(t, U, fp, u)
        if not last:
            for i in range(3):
                err[i] = ref[i] - x[i]
                err[3 + i] = out[OUT_CMD + i] - x[3 + i]
            accumulate(acc, t, dt, err, U, u_prev, t >= transient, k == 0)
            for i in range(4):
                u_prev[i] = U[i]
        elif not tracing:
            break
        plant_rhs(x, u, d, veh, k1)
        if tracing and k % every == 0 and rows < trace.shape[0]:
            row = trace[rows]
            row[_T] = t
            for i in range(N_STATES):
                row[_STATE + i] = x[i]
            for i in range(3):
                row[_REF + i] = ref[i]
                row[_CMD + i] = out[OUT_CMD + i]
            for i in range(4):
                row[_UCMD + i] = U[i]
                row[_UAPP + i] = u[i]
            for i in range(6):
                # true lumped disturbance: q'' - f - b U, with the drift f left in work[:6]
                row[_D + i] = k1[6 + i] - work[i] - out[OUT_BU + i]
                row[_DHAT + i] = out[OUT_DHAT + i]
                row[_S + i] = out[OUT_S + i]
                row[_DEXT + i] = d[i]
            rows += 1
        if not last:
            _rk4(x, u, t, dt, table, veh, k1, k2, k3, k4, xt, d)
    return 0, n_steps * dt, rows


@cached_njit(parallel=True)
def _run_batch(x0, veh, fp, tp, g, table, lim, dt, n_steps, transient, every, acc, trace,
               status, t_end, rows):
    for r in prange(x0.shape[0]):
        x = x0[r].copy()
        status[r], t_end[r], rows[r] = _run_one(x, veh[r], fp[r], tp[r], g[r], table[r],
                                                lim[r], dt[r], n_steps[r], transient[r], every,
                                                acc[r], trace[r])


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
    traces : ndarray, shape (n, rows, len(TRACE_NAMES)) or None
        Recorded samples; rows past ``trace_rows[i]`` are NaN.
    trace_rows : ndarray of int, shape (n,)
    """

    scenarios: list
    controllers: list
    status: np.ndarray
    t_end: np.ndarray
    metrics: dict
    traces: np.ndarray | None
    trace_rows: np.ndarray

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
        return {name: data[:, j] for j, name in enumerate(TRACE_NAMES)}

    def run_json(self, i=0):
        """JSON-ready dict of run ``i``: scenario, controller, status, t_end, metrics."""
        return {
            "scenario": self.scenarios[i].name,
            "controller": self.controllers[i],
            "status": str(self.status[i]),
            "t_end": float(self.t_end[i]),
            "metrics": nested(self.metrics, i),
        }

    def to_csv(self, path, i=0):
        """Write run ``i``'s traces to ``path`` atomically (empty cells where a value is NaN)."""
        data = self.trace(i)
        lines = [",".join(TRACE_NAMES)]
        columns = [data[name] for name in TRACE_NAMES]
        for row in zip(*columns):
            lines.append(",".join("" if not np.isfinite(v) else repr(float(v)) for v in row))
        write_atomic(path, "\n".join(lines) + "\n")


def _pack(scenarios, controllers):
    n = len(scenarios)
    tables = [terms(s.scaled_disturbances, s.seed) for s in scenarios]
    n_terms = max(1, max(len(t) for t in tables))
    table = np.zeros((n, n_terms, N_TERM_FIELDS))
    table[:, :, 4] = np.inf   # padding rows never start
    for r, t in enumerate(tables):
        table[r, :len(t)] = t
    return dict(
        x0=np.zeros((n, N_STATES)),
        veh=np.array([s.vehicle.pack() for s in scenarios]),
        fp=np.array([s.faults.pack(s.vehicle) for s in scenarios]),
        tp=np.array([s.trajectory.pack() for s in scenarios]),
        g=np.array([pack_gains(s.controllers, c, s.command_filter)
                    for s, c in zip(scenarios, controllers)]),
        table=table,
        lim=np.array([[s.divergence.tilt, s.divergence.position_error] for s in scenarios]),
        dt=np.array([s.dt for s in scenarios]),
        n_steps=np.array([s.n_steps for s in scenarios], dtype=np.int64),
        transient=np.array([s.transient for s in scenarios]),
    )


def simulate(scenarios, controller, traces=None, trace_every=10):
    """Simulate a batch of scenarios, each with a controller.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        The runs (n). They may differ in every value, durations and time steps included.
    controller : str or sequence of str
        A name in :data:`ftcanalysis.controllers.CONTROLLERS` for all runs, or one per run.
    traces : bool, optional
        Record traces; by default only for batches of at most ``AUTO_TRACE_RUNS`` runs.
    trace_every : int
        Record every ``trace_every``-th control instant (1 records them all).

    Returns
    -------
    SimResult
    """
    scenarios = [scenarios] if isinstance(scenarios, Scenario) else list(scenarios)
    n = len(scenarios)
    controllers = [controller] * n if isinstance(controller, str) else list(controller)
    if len(controllers) != n:
        raise ValueError(f"got {len(controllers)} controllers for {n} scenarios")
    unknown = sorted(set(controllers) - set(CONTROLLERS))
    if unknown:
        raise ConfigError([f"controller: {name}: unknown controller (choose from "
                           f"{', '.join(CONTROLLERS)})" for name in unknown])
    if int(trace_every) < 1:
        raise ValueError("trace_every must be >= 1")
    trace_every = int(trace_every)
    if traces is None:
        traces = n <= AUTO_TRACE_RUNS
    packed = _pack(scenarios, controllers)
    n_rows = int(packed["n_steps"].max()) // trace_every + 1 if traces and n else 0
    trace = np.full((n, n_rows, N_TRACE), np.nan)
    acc = np.zeros((n, N_ACC))
    status = np.zeros(n, dtype=np.int64)
    t_end = np.zeros(n)
    rows = np.zeros(n, dtype=np.int64)
    if n:
        _run_batch(packed["x0"], packed["veh"], packed["fp"], packed["tp"], packed["g"],
                   packed["table"], packed["lim"], packed["dt"], packed["n_steps"],
                   packed["transient"], trace_every, acc, trace, status, t_end, rows)
    step_like = np.array([s.trajectory.kind == "hover" for s in scenarios], dtype=bool)
    return SimResult(
        scenarios=scenarios,
        controllers=controllers,
        status=np.array([STATUS[c] for c in status], dtype=object),
        t_end=t_end,
        metrics=finalize(acc, packed["dt"], step_like),
        traces=trace if traces else None,
        trace_rows=rows,
    )


def compare(scenario, controllers=tuple(CONTROLLERS), **options):
    """One scenario under several controllers, as one batch.

    Returns
    -------
    SimResult
        Run ``i`` is ``controllers[i]``.
    """
    controllers = list(controllers)
    return simulate([scenario] * len(controllers), controllers, **options)


def closed_loop_step(scenario, controller):
    """Python-level pieces of the sampled-data closed loop of one run, for reference solvers.

    Returns ``(control, plant)``: ``control(t, x, cs) -> (U, u)`` computes the commands at a
    control instant and advances the controller state ``cs`` (shape ``(N_CSTATE,)``, start at
    zeros) by ``dt``; ``plant(t, x, u) -> x'`` is the plant's right-hand side with the
    scenario's disturbances. Used by tests and benchmarks to integrate the same loop with
    ``scipy.integrate.solve_ivp`` or python-control.
    """
    p = _pack([scenario], [controller])
    veh, fp, tp, g, table = p["veh"][0], p["fp"][0], p["tp"][0], p["g"][0], p["table"][0]
    dt = float(p["dt"][0])
    out, work, ref = np.empty(N_COUT), np.empty(N_WORK), np.empty(N_REF)
    d = np.empty(6)

    def control(t, x, cs):
        reference(t, tp, ref)
        control_step(np.ascontiguousarray(x, dtype=np.float64), ref, cs, g, veh, dt, out, work)
        U = out[OUT_U:OUT_U + 4].copy()
        u = np.empty(4)
        apply_fault(t, U, fp, u)
        return U, u

    def plant(t, x, u):
        evaluate(t, table, d)
        xdot = np.empty(N_STATES)
        plant_rhs(np.ascontiguousarray(x, dtype=np.float64), u, d, veh, xdot)
        return xdot

    return control, plant
