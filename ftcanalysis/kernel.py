"""One compiled batch kernel per composition of components (layer L4).

A *composition* is the set of components a run is made of: its controller (any registered
one), its measurement stage (``ideal``: the controller reads the true state; ``sensors``: noise,
bias and delay), its actuator stage (``virtual``: the virtual-input fault only; ``rotors``: the
mixer, rotor limits, rotor faults and motor lag before it) and its environment (``still`` air or
``wind``). The simulator groups the runs of a batch by composition and calls one kernel per
group; a stage that is off generates no code, so the round-one compositions run as before.

Each kernel is **generated source**: a small Python module written into the cache folder, whose
``run_batch`` is the time loop with the composition's component functions called by name and
its layout indices written in as literal constants (so that the compiler sees a fixed loop with
no branch on which controller runs and no gains of another controller). Generated source was
chosen over a numba closure because numba can cache a function to disk only when it lives in a
real file with stable globals: a closure's captured functions are not part of numba's cache key,
so two compositions would collide. The file's name is a hash of the template, the composition
and the content of every file that defines its components (:meth:`Controller.source_files`),
inside a folder keyed by the package's own sources; a changed plugin therefore gets a new kernel
and an unchanged one loads from the cache without compiling.

A kernel advances its runs in **lanes**: :data:`~ftcanalysis.model.block.LANES` runs at a time,
each lane taking the next run when its run ends (diverged or done), so that runs of different
lengths and divergence times keep every lane busy. At each step the lanes' scalar part (the
reference, the divergence check, the controller's step, the stages, the metrics, the trace) runs
one lane after another, and the plant's RK4 step advances all lanes together in one flat array
(:mod:`ftcanalysis.model.block`), which LLVM vectorises across the lanes. The lanes read their
rows of the batch through :func:`ftcanalysis._borrow.row` (views that are not reference counted:
``tests/test_kernel_ir.py``). A run's results do not depend on its lane or its neighbours.

Every kernel is compiled without the GIL; the simulator spreads a batch over the cores by
calling it from threads on contiguous slices of the runs. This gives the same throughput as
numba's ``prange`` and saves its parallel-loop compilation (about 1.3 s per kernel), which
matters now that a report compiles one kernel per controller. :func:`diverged` and
:func:`disturbances` are compiled here.
"""

import contextlib
import hashlib
import importlib.util
import os
import sys
import tempfile
from dataclasses import dataclass

import numpy as np

from ._jit import njit
from .layout import Layout
from .metrics import ROTOR_ACCUMULATORS as ROTOR_OUT
from .scenarios import DivergenceLimits
from .controllers import get_controller, source_key
from .disturbances import evaluate
from .model.block import BLOCK
from .model.dynamics import VEHICLE
from .sensors import MEASURED
from .timeline import SIGNAL
from .wind import WIND_TRACE
from .model.state import CHANNELS, INPUT_NAMES, N_STATES, STATE, STATE_NAMES
from .trajectory import N_REF, REFERENCE

__all__ = ["Composition", "build_kernel", "kernel_path", "diverged", "disturbances", "STATUS",
           "TRACE_BASE", "MEASUREMENTS", "ACTUATORS", "ROTOR_TRACE", "ROTOR_OUT",
           "MEASURED_TRACE", "ENVIRONMENTS", "STAGE_COLUMNS", "stage_columns"]

#: Run status by code; anything but "ok" is a divergence reason.
STATUS = ("ok", "non-finite", "tilt-limit", "position-error")
#: Measurement stages: name -> what the controller reads.
MEASUREMENTS = {"ideal": "the true plant state",
                "sensors": "noisy, biased, delayed position, attitude and rates (sensors)"}
#: Trace columns every composition writes; the controller's outputs (``U1..U4``, the attitude
#: commands, ...) fill the columns of their names.
TRACE_BASE = (("t",) + STATE_NAMES + ("x_ref", "y_ref", "z_ref", "roll_cmd", "pitch_cmd",
                                      "yaw_cmd")
              + tuple(f"U{i}" for i in range(1, 5)) + INPUT_NAMES
              + tuple(f"D_{c}" for c in CHANNELS) + tuple(f"Dhat_{c}" for c in CHANNELS)
              + tuple(f"s_{c}" for c in CHANNELS) + tuple(f"d_ext_{c}" for c in CHANNELS))
_TEMPLATE_VERSION = "15"
#: The packed divergence limits of a run (``Scenario.divergence``): tilt (rad), position (m).
LIMITS = Layout.of(DivergenceLimits)
_S, _R, _SG = STATE.at, REFERENCE.at, SIGNAL.at


@njit(inline="always")
def diverged(x, ref, tilt, bound):
    """Status code (:data:`STATUS`) of a state against its reference and the limits.

    One exit and no branch around a loop, so that numba's reference-count pruning removes the
    incref / decref of the arrays once this is inlined into a kernel's time loop (the checks
    come in reverse order of precedence instead).
    """
    code = 0
    dx, dy, dz = x[_S.x] - ref[_R.x], x[_S.y] - ref[_R.y], x[_S.z] - ref[_R.z]
    if dx * dx + dy * dy + dz * dz > bound * bound:
        code = 3
    if abs(x[_S.roll]) > tilt or abs(x[_S.pitch]) > tilt:
        code = 2
    for i in range(N_STATES):
        if not np.isfinite(x[i]):
            code = 1
    return code


@njit(inline="always")
def disturbances(t, table, signal, row, col, dw, d):
    """``d``: the disturbances at ``t`` (s) of a run's term ``table``, plus those of the
    precomputed ``signal``'s ``row`` from column ``col`` (one of the two is zero), plus the
    wind's drag acceleration ``dw`` (x, y, z; zeros in still air)."""
    evaluate(t, table, d)
    for i in range(6):
        d[i] += signal[row, col + i]
    for i in range(3):
        d[i] += dw[i]


#: Actuator stages: name -> what lies between the commanded and the delivered inputs.
ACTUATORS = {"virtual": "the virtual-input fault only (no rotors)",
             "rotors": "mixer, rotor limits, rotor faults and motor lag (vehicle.rotors), then "
                       "the virtual-input fault"}
#: Trace columns of the sensor stage: what the controller read (held between control instants).
MEASURED_TRACE = tuple(f"{n}_meas" for states in MEASURED.values() for n in states)
#: Trace columns of the rotor stage: delivered and commanded rotor thrusts (N).
ROTOR_TRACE = tuple(f"T{i}" for i in range(1, 5)) + tuple(f"T{i}_cmd" for i in range(1, 5))
#: Environment stages: name -> what the vehicle flies in besides the disturbances.
ENVIRONMENTS = {"still": "still air", "wind": "mean wind and Dryden turbulence (wind)"}
#: Every trace column a stage can add, in the order a kernel writes them after the controller's
#: outputs, with the kernel variable it comes from.
_STAGE_VALUES = {
    **{f"T{i + 1}": f"Tr[{i}]" for i in range(4)},
    **{f"T{i + 1}_cmd": f"Tc[{i}]" for i in range(4)},
    **{f"{n}_meas": f"y[{STATE[n]}]" for states in MEASURED.values() for n in states},
    **{name: f"wnd[{j}]" for j, name in enumerate(WIND_TRACE)},
}
STAGE_COLUMNS = tuple(_STAGE_VALUES)


def stage_columns(comp):
    """The trace columns ``comp``'s stages add (a subsequence of :data:`STAGE_COLUMNS`)."""
    on = ((ROTOR_TRACE if comp.actuator == "rotors" else ())
          + (MEASURED_TRACE if comp.measurement == "sensors" else ())
          + (WIND_TRACE if comp.environment == "wind" else ()))
    return tuple(c for c in STAGE_COLUMNS if c in on)


@dataclass(frozen=True)
class Composition:
    """The components of a run: the controller's registered name, the measurement stage
    (:data:`MEASUREMENTS`), the actuator stage (:data:`ACTUATORS`) and the environment
    (:data:`ENVIRONMENTS`)."""

    controller: str
    measurement: str = "ideal"
    actuator: str = "virtual"
    environment: str = "still"

    def key(self):
        """Hash of the template, the composition and every file that defines its components."""
        text = (f"{_TEMPLATE_VERSION}|{self.controller}|{source_key(self.controller)}|"
                f"{self.measurement}|{self.actuator}|{self.environment}")
        return hashlib.sha256(text.encode()).hexdigest()[:20]


_SOURCE = '''"""Generated by ftcanalysis.kernel for {label}.

Do not edit: the file's name is the hash of what it was generated from.
"""
import numpy as np

from ftcanalysis._borrow import row as row_of
from ftcanalysis._jit import cached_njit, inlined
from ftcanalysis.controllers import get_controller
from ftcanalysis.disturbances import evaluate
from ftcanalysis.faults import apply_fault, rotor_chain
from ftcanalysis.kernel import disturbances, diverged
from ftcanalysis.wind import start_wind, wind_step
from ftcanalysis.metrics import accumulate
from ftcanalysis.sensors import history_rows, measure, start_sensors
from ftcanalysis.model.block import (LANES, clear_lane, get_state, hold_inputs, load_vehicle,
                                     put_disturbance, put_state, rk4_block)
from ftcanalysis.model.dynamics import drift, plant_rhs
from ftcanalysis.trajectory import reference

control_step = inlined(get_controller({controller!r}).step)   # compiled into the loop
N_STATES = {n_states}
N_CSTATE = {n_cstate}
N_OUT = {n_out}


@cached_njit()
def run_batch(x0, veh_runs, fp_runs, tp_runs, p_runs, table_runs, lim_runs, dt_runs,
              n_steps_runs, control_every_runs, transient_runs, sp_runs, wp_runs, sig_base_runs,
              sig_stride_runs, every, out_cols, signal, acc_runs, trace_runs, status, t_end,
              rows_written, rotor_runs):
    n_runs = x0.shape[0]
    n_lanes = min(LANES, n_runs)
    # the plant of LANES runs (ftcanalysis.model.block); per lane, what a run keeps between steps
    w = np.empty({n_block} * LANES)
    for ln in range(LANES):
        clear_lane(w, ln)
    lane_run = np.full(LANES, -1, np.int64)     # the run in each lane (-1: idle)
    lane_k = np.zeros(LANES, np.int64)          # its step
    lane_rows = np.zeros(LANES, np.int64)       # its trace rows written
    X, CS, OUT = np.zeros((LANES, N_STATES)), np.zeros((LANES, N_CSTATE)), np.zeros((LANES, N_OUT))
    U_CMD, U_PREV = np.zeros((LANES, 4)), np.zeros((LANES, 4))   # commanded (held), previous
    D = np.zeros((LANES, 6))                    # d(t) without the wind
    DW = np.zeros((LANES, 3))                   # the wind's drag acceleration (zeros in still air)
    ref = np.empty({n_ref})
    u = np.empty(4)
    err = np.empty(6)
    dh = np.empty(6)
    k1 = np.empty(N_STATES)                     # F(t, x) of a traced step
{generic_alloc}{stage_alloc}    next_run = 0
    busy = 1                                    # lanes 0..busy-1 hold the runs in flight
    while busy > 0:
        busy = 0
        for ln in range(n_lanes):
            if lane_run[ln] < 0 and next_run < n_runs:
                r = next_run
                next_run += 1
                lane_run[ln], lane_k[ln], lane_rows[ln] = r, 0, 0
                put_state(w, ln, row_of(x0, r))
                load_vehicle(w, ln, row_of(veh_runs, r), dt_runs[r])
                row_of(CS, ln)[:] = 0.0
                row_of(OUT, ln)[:] = np.nan
                row_of(U_PREV, ln)[:] = 0.0
                d = row_of(D, ln)
                evaluate(0.0, row_of(table_runs, r), d)   # d: the disturbances at t throughout
                for i in range(6):
                    d[i] += signal[sig_base_runs[r], {g_half} + i]   # the signal's row 0: d(0)
{lane_init}            r = lane_run[ln]
            if r < 0:
                continue
            busy = ln + 1
            x, cs, out = row_of(X, ln), row_of(CS, ln), row_of(OUT, ln)
            d, dw, U, u_prev = row_of(D, ln), row_of(DW, ln), row_of(U_CMD, ln), row_of(U_PREV, ln)
{lane_views}            veh, fp = row_of(veh_runs, r), row_of(fp_runs, r)
            tp, p, table = row_of(tp_runs, r), row_of(p_runs, r), row_of(table_runs, r)
            lim, acc, trace = row_of(lim_runs, r), row_of(acc_runs, r), row_of(trace_runs, r)
            dt, n_steps, control_every = dt_runs[r], n_steps_runs[r], control_every_runs[r]
            sig_base, sig_stride = sig_base_runs[r], sig_stride_runs[r]
            k, rows = lane_k[ln], lane_rows[ln]
            tracing = trace.shape[0] > 0
            get_state(w, ln, x)
            t = k * dt
            for i in range({n_ref}):
                ref[i] = signal[sig_base + k * sig_stride, {g_ref} + i]
            for _ in range(1 if sig_stride == 0 else 0):   # no signal: evaluated (a loop of
                reference(t, tp, ref)                      # one or no pass: see diverged)
            code = diverged(x, ref, lim[{l_tilt}], lim[{l_bound}])
            last = k == n_steps   # the final instant is traced, not counted in the metrics
            if code == 0:
                if k % control_every == 0:
{measure}                    control_step(t, {y}, ref, cs, p, veh, dt * control_every, out)
{copy_u}{actuate}                if not last:
                    for i in range(3):
                        err[i] = ref[{r_x} + i] - x[{s_x} + i]
{errors}                    accumulate(acc, t, dt, err, U, u_prev, t >= transient_runs[r], k == 0)
                    for i in range(4):
                        u_prev[i] = U[i]
            if code == 0 and (tracing or not last):
{wind_pre}                if tracing and k % every == 0 and rows < trace.shape[0]:
                    plant_rhs(x, u, d, veh, k1)
                    row = row_of(trace, rows)
                    row[{c_t}] = t
                    for i in range(N_STATES):
                        row[{c_state} + i] = x[i]
                    for i in range(3):
                        row[{c_ref} + i] = ref[{r_x} + i]
                    for i in range(4):
                        row[{c_u} + i] = u[i]
                    for j in range(N_OUT):
                        row[out_cols[j]] = out[j]
{lumped}                    for i in range(6):
                        row[{c_dext} + i] = d[i]
{stage_trace}                    rows += 1
            if code != 0 or last:
                status[r], t_end[r], rows_written[r] = code, t if code != 0 else n_steps * dt, rows
                lane_run[ln] = -1
                clear_lane(w, ln)
            else:
                # the step's held inputs and the disturbances at t, t + dt/2 and t + dt (d then
                # holds the next step's d(t), without the wind)
                hold_inputs(w, ln, u)
                put_disturbance(w, ln, {b_d}, d)
                row = sig_base + 1 + k * sig_stride
                disturbances(t + 0.5 * dt, table, signal, row, {g_half}, dw, dh)
                put_disturbance(w, ln, {b_dhalf}, dh)
                disturbances(t + dt, table, signal, row, {g_end}, dw, d)
                put_disturbance(w, ln, {b_dend}, d)
                for i in range(3):
                    d[i] -= dw[i]
                lane_k[ln], lane_rows[ln] = k + 1, rows
        # the lanes up to the last busy one, in a half or all of them (an idle lane holds
        # finite numbers nothing reads); not in a branch, where numba counted the references
        # to w around the block's call; busy as an int64, not the literal 0 of its first
        # assignment (numba compiled the block for both)
        rk4_block(w, np.int64(busy))
'''

_ACTUATE = {
    "virtual": "                apply_fault(t, U, fp, u)\n",
    "rotors": '''                mask = rotor_chain(t, U, veh, fp, beta[ln], k == 0, Tc, Tr, Ud)
                apply_fault(t, Ud, fp, u)
                if not last:
                    rot[{r_steps}] += 1.0
                    for i in range(4):
                        if mask & (1 << i):
                            rot[{r_sat} + i] += 1.0
                        if Tr[i] > rot[{r_peak} + i]:
                            rot[{r_peak} + i] = Tr[i]
''',
}
_STAGE_ALLOC = {
    "rotors": "    TC, TR, UD = np.zeros((LANES, 4)), np.zeros((LANES, 4)), np.zeros((LANES, 4))\n"
              "    beta = np.zeros(LANES)\n",
    "sensors": '''    Y = np.zeros((LANES, N_STATES))             # what the controller read (held)
    NOISE = np.zeros((LANES, 1), np.uint64)     # the lanes' generators
    max_rows = 1
    for r in range(n_runs):
        max_rows = max(max_rows, history_rows(row_of(sp_runs, r)))
    HIST = np.zeros((LANES, max_rows, N_STATES))
''',
    "wind": "    WND, WZ = np.zeros((LANES, 3)), np.zeros((LANES, 5))\n"
            "    GUSTS = np.zeros((LANES, 1), np.uint64)\n",
}
_LANE_INIT = {
    "rotors": '''                tau = veh_runs[r, {v_tau}]
                beta[ln] = 1.0 if tau == 0.0 else -np.expm1(-dt_runs[r] / tau)
                row_of(rotor_runs, r)[:] = 0.0
''',
    "sensors": '''                start_sensors(row_of(sp_runs, r), row_of(NOISE, ln))
                row_of(HIST, ln)[:, :] = 0.0
''',
    "wind": "                start_wind(row_of(wp_runs, r), row_of(WZ, ln), row_of(GUSTS, ln))\n",
}
_LANE_VIEWS = {
    "rotors": "            Tc, Tr, Ud = row_of(TC, ln), row_of(TR, ln), row_of(UD, ln)\n"
              "            rot = row_of(rotor_runs, r)\n",
    "sensors": "            y, sp = row_of(Y, ln), row_of(sp_runs, r)\n"
               "            sensor_noise = row_of(NOISE, ln)\n"
               "            hist = row_of(HIST, ln)[:history_rows(sp)]\n",
    "wind": "            wnd, wz, gusts = row_of(WND, ln), row_of(WZ, ln), row_of(GUSTS, ln)\n"
            "            wp = row_of(wp_runs, r)\n",
}
_MEASURE = {
    "ideal": "",
    "sensors": "                    measure(x, sp, hist, k // control_every, y, sensor_noise)\n",
}
_WIND_PRE = '''                wind_step(wp, wz, dt, k == 0, wnd, gusts)
                for i in range(3):
                    dw[i] = veh[{v_k1} + i] / veh[{v_m}] * wnd[i]
                    d[i] += dw[i]
'''
_LUMPED_VIRTUAL = '''                    drift(x, veh, f)
                    for i in range(6):
                        # true lumped disturbance q'' - f - b U against the law's virtual control
                        row[{c_d} + i] = k1[{s_vx} + i] - f[i] - out[{o_bu} + i]
'''
_LUMPED_GENERIC = '''                    # true lumped disturbance: q'' with the applied inputs and
                    # the disturbances minus q'' with the commanded inputs and none
                    plant_rhs(x, U, zero6, veh, kc)
                    for i in range(6):
                        row[{c_d} + i] = k1[{s_vx} + i] - kc[{s_vx} + i]
'''


def _source(comp):
    cls = get_controller(comp.controller)
    o = cls.outputs
    col = {n: i for i, n in enumerate(TRACE_BASE)}
    virtual = all(f"bU_{c}" in o for c in CHANNELS) and all(
        o[f"bU_{c}"] == o["bU_x"] + i for i, c in enumerate(CHANNELS))
    lumped = (_LUMPED_VIRTUAL.format(c_d=col["D_x"], o_bu=o["bU_x"], s_vx=STATE["vx"])
              if virtual else _LUMPED_GENERIC.format(c_d=col["D_x"], s_vx=STATE["vx"]))
    copy_u = "".join(f"                    U[{i}] = out[{o[f'U{i + 1}']}]\n" for i in range(4))
    errors = "".join(f"                    err[{3 + j}] = out[{o[f'{a}_cmd']}] - x[{STATE[a]}]\n"
                     for j, a in enumerate(("roll", "pitch", "yaw")))
    stages = [name for name, on in (("rotors", comp.actuator == "rotors"),
                                     ("sensors", comp.measurement == "sensors"),
                                     ("wind", comp.environment == "wind")) if on]
    # the stages' columns follow the controller's outputs in out_cols (see the simulator)
    stage_trace = "".join(f"                    row[out_cols[N_OUT + {j}]] = {_STAGE_VALUES[c]}\n"
                          for j, c in enumerate(stage_columns(comp)))
    return _SOURCE.format(
        stage_trace=stage_trace,
        stage_alloc="".join(_STAGE_ALLOC[n] for n in stages),
        lane_init="".join(_LANE_INIT[n] for n in stages).format(
            v_tau=VEHICLE["rotors_time_constant"]),
        lane_views="".join(_LANE_VIEWS[n] for n in stages),
        wind_pre=(_WIND_PRE.format(v_k1=VEHICLE["K1"], v_m=VEHICLE["mass"])
                  if "wind" in stages else ""),
        measure=_MEASURE[comp.measurement],
        y="y" if comp.measurement == "sensors" else "x",
        label=(f"controller {comp.controller!r}, measurement {comp.measurement!r}, actuator "
               f"{comp.actuator!r}, environment {comp.environment!r}"),
        actuate=_ACTUATE[comp.actuator].format(r_steps=ROTOR_OUT["steps"],
                                               r_sat=ROTOR_OUT["saturated_1"],
                                               r_peak=ROTOR_OUT["peak_1"]),
        controller=comp.controller,
        n_states=N_STATES, n_cstate=cls.state.size + cls.work.size, n_out=o.size, n_ref=N_REF,
        n_block=BLOCK.size,
        generic_alloc=("    f = np.empty(6)\n" if virtual
                       else "    kc = np.empty(N_STATES)\n    zero6 = np.zeros(6)\n"),
        copy_u=copy_u, errors=errors, lumped=lumped,
        c_t=col["t"], c_state=col[STATE_NAMES[0]], c_ref=col["x_ref"], c_u=col["u1"],
        c_dext=col["d_ext_x"], g_half=SIGNAL["half_x"], g_end=SIGNAL["end_x"],
        g_ref=SIGNAL["ref_x"], b_d=BLOCK["d_x"], b_dhalf=BLOCK["dhalf_x"],
        b_dend=BLOCK["dend_x"], r_x=REFERENCE["x"], s_x=STATE["x"], l_tilt=LIMITS["tilt"],
        l_bound=LIMITS["position_error"])


_KERNELS = {}


def _folders():
    """Where generated kernels go: the cache folder, then a private temporary folder."""
    from ._cache import cache_dir

    import numba

    folder = cache_dir(f"kernels-numba{numba.__version__}")
    if folder is not None:
        yield folder
    if "folder" not in _FALLBACK:
        import atexit
        import shutil

        _FALLBACK["folder"] = tempfile.mkdtemp(prefix="ftcanalysis-kernels-")
        atexit.register(shutil.rmtree, _FALLBACK["folder"], ignore_errors=True)
    yield _FALLBACK["folder"]


_FALLBACK = {}


def _write_if_changed(path, text):
    try:
        with open(path, encoding="utf-8") as fh:
            if fh.read() == text:
                return
    except OSError:
        pass
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def kernel_path(comp):
    """Path of the generated source of a composition, written if it is missing or stale.

    The file is rewritten only when its content differs, so that numba's cache of it (keyed by
    the file's time stamp) stays valid across processes. When the cache folder cannot take it
    (a full disk, say) a private temporary folder does.

    Raises
    ------
    ConfigError
        Neither folder can take the file (one line naming it).
    """
    if comp.measurement not in MEASUREMENTS:
        raise ValueError(f"unknown measurement stage {comp.measurement!r}")
    if comp.actuator not in ACTUATORS:
        raise ValueError(f"unknown actuator stage {comp.actuator!r}")
    if comp.environment not in ENVIRONMENTS:
        raise ValueError(f"unknown environment {comp.environment!r}")
    source = _source(comp)
    failed = None
    try:
        for folder in _folders():
            path = os.path.join(folder, f"kernel_{comp.key()}.py")
            try:
                _write_if_changed(path, source)
                return path
            except OSError as exc:
                failed = (path, exc)
    except OSError as exc:                  # no temporary folder either
        failed = failed or (tempfile.gettempdir(), exc)
    from ._config import ConfigError

    path, exc = failed
    raise ConfigError([f"{path}: cannot write the generated kernel ({exc.strerror or exc}); "
                       "free some space or set FTC_CACHE_DIR to another folder"])


def build_kernel(comp):
    """The compiled ``run_batch`` of a composition (generated, cached on disk, once a process).

    Parameters
    ----------
    comp : Composition

    Returns
    -------
    numba dispatcher
        ``run_batch(x0, veh, fp, tp, p, table, lim, dt, n_steps, control_every, transient, sp,
        wp, sig_base, sig_stride, every, out_cols, signal, acc, trace, status, t_end, rows,
        rotors)``; see :mod:`ftcanalysis.simulator`.
        It compiles (or loads from numba's cache) on its first call.
    """
    key = comp.key()
    if key in _KERNELS:
        return _KERNELS[key]
    path = kernel_path(comp)
    name = f"ftcanalysis_kernel_{key}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    _KERNELS[key] = module.run_batch
    return module.run_batch
