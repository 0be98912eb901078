"""Tracking and control metrics, streamed during a run or computed from traces (layer L5).

Samples are the control instants ``t_k = k dt`` before divergence. Each metric is given over the
whole run and after the transient (``t >= transient``, 10 s by default; JSON ``after_transient``,
flat names prefixed ``after_transient_``):

* ``rmse`` of x, y, z (against the reference) and roll, pitch, yaw (against the commanded,
  filtered attitude references), m and rad; ``rmse_3d``, the root of the summed squared x, y, z
  RMSE (m);
* ``max_error`` of x, y, z (m);
* ``control_effort``: ``sum_k U_i(t_k)^2 dt`` of the commanded inputs (N^2 s, N^2 m^2 s);
* ``chattering``: total variation of each commanded input per second, ``sum |dU_i| / T``;
* for step-like (hover) references only, of x, y, z: ``overshoot`` (% of the step),
  ``settling_time`` (s, last exit from the 2 % band) and ``rise_time`` (s, from 10 % to 90 % of
  the step); ``None`` where there is no step or the run never settles or never rises.

The after-transient window starts at the scenario's ``transient``, or at the fault onset when
there is a fault and it starts later (:attr:`Scenario.steady_from`).

The streaming accumulators are compiled (:func:`accumulate`), so memory does not grow with the
duration; :func:`from_traces` computes the same numbers with NumPy from recorded traces and is the
reference they are tested against.
"""

import numpy as np

from ._jit import njit
from .layout import Layout
from .model.state import CHANNELS, INPUT_NAMES

__all__ = ["accumulate", "finalize", "from_traces", "nested", "METRIC_NAMES", "ROTOR_METRICS",
           "ROTOR_ACCUMULATORS",
           "N_ACC", "AFTER",
           "ACCUMULATORS", "SETTLING_BAND", "RISE_FRACTION"]

SETTLING_BAND = 0.02

_POS = CHANNELS[:3]


def _window_slots(prefix):
    return ([f"{prefix}count"] + [f"{prefix}sq_{c}" for c in CHANNELS]
            + [f"{prefix}max_{c}" for c in _POS] + [f"{prefix}effort_{u}" for u in INPUT_NAMES]
            + [f"{prefix}tv_{u}" for u in INPUT_NAMES])


#: Accumulators of a run: two windows (the whole run, ``t >= transient``) of sample count, sums
#: of squared errors, largest position errors, effort and total variation, then the step-response
#: state (largest overshoot, last time outside the settling band, step size, first times at
#: 10 % and 90 % of the step) of x, y, z.
ACCUMULATORS = Layout(_window_slots("all_") + _window_slots("steady_")
                      + [f"overshoot_{c}" for c in _POS] + [f"last_out_{c}" for c in _POS]
                      + [f"step_{c}" for c in _POS] + [f"at10_{c}" for c in _POS]
                      + [f"at90_{c}" for c in _POS])
N_ACC = ACCUMULATORS.size
_A = ACCUMULATORS.at
# offsets inside a window, and of the second window
_COUNT, _SQ, _MAX = 0, _A.all_sq_x - _A.all_count, _A.all_max_x - _A.all_count
_EFF, _TV = _A.all_effort_u1 - _A.all_count, _A.all_tv_u1 - _A.all_count
_WINDOW = _A.steady_count - _A.all_count
_OVER, _LAST_OUT, _STEP = _A.overshoot_x, _A.last_out_x, _A.step_x
_AT10, _AT90 = _A.at10_x, _A.at90_x
#: Rise time: from this fraction of the step to one minus it.
RISE_FRACTION = 0.1


def _window_names(prefix):
    return ([f"{prefix}rmse_{c}" for c in CHANNELS] + [f"{prefix}rmse_3d"]
            + [f"{prefix}max_error_{c}" for c in _POS]
            + [f"{prefix}control_effort_{u}" for u in INPUT_NAMES]
            + [f"{prefix}chattering_{u}" for u in INPUT_NAMES])


#: Prefix of the flat names of the after-transient window (``after_transient`` in JSON).
AFTER = "after_transient_"
#: Flat metric names (the columns of sweep tables); ``rmse_3d`` is the root of the summed squared
#: x, y, z RMSE (the failure criterion of sweeps and what the report ranks by).
#: Per-run rotor accumulators of the kernels: steps counted, saturated steps of rotors 1-4,
#: peak delivered thrusts of rotors 1-4 (N).
ROTOR_ACCUMULATORS = Layout(["steps"] + [f"saturated_{i}" for i in range(1, 5)]
                            + [f"peak_{i}" for i in range(1, 5)])
_RA = ROTOR_ACCUMULATORS.at
#: Rotor metrics (runs with ``vehicle.rotors``; NaN otherwise): the fraction of the run's
#: steps each rotor's command lies outside ``[0, thrust_max]``, and its peak delivered thrust.
ROTOR_METRICS = tuple(f"rotor_saturated_fraction_{i}" for i in range(1, 5)) + tuple(
    f"rotor_thrust_peak_{i}" for i in range(1, 5))
METRIC_NAMES = tuple(_window_names("") + [f"overshoot_{c}" for c in _POS]
                     + [f"settling_time_{c}" for c in _POS] + [f"rise_time_{c}" for c in _POS]
                     + _window_names(AFTER)) + ROTOR_METRICS


@njit(inline="always")
def accumulate(acc, t, dt, err, U, U_prev, steady, first):
    """Add one sample to a run's accumulators.

    Parameters
    ----------
    acc : ndarray, shape (N_ACC,)
        Accumulators of the run (zero at the start).
    t, dt : float
        Sample time and period (s).
    err : ndarray, shape (6,)
        Errors of x, y, z (reference - state) and roll, pitch, yaw (command - state).
    U, U_prev : ndarray, shape (4,)
        Commanded inputs at this and the previous sample.
    steady : bool
        Whether ``t`` is past the transient.
    first : bool
        Whether this is the run's first sample (it defines the step of step-like references).
    """
    # Branches inside the loops, not loops inside branches: numba's reference-count pruning
    # then removes every incref / decref of the arguments (atomic, on arrays both threads share).
    for i in range(3):
        if first:
            acc[_STEP + i] = err[i]
            acc[_OVER + i] = -np.inf
            acc[_LAST_OUT + i] = -1.0
            acc[_AT10 + i] = -1.0
            acc[_AT90 + i] = -1.0
    for w in range(2 if steady else 1):
        o = w * _WINDOW
        moved = acc[o + _COUNT] > 0
        for i in range(4):
            if moved:
                acc[o + _TV + i] += abs(U[i] - U_prev[i])
        acc[o + _COUNT] += 1.0
        for i in range(6):
            acc[o + _SQ + i] += err[i] * err[i]
        for i in range(3):
            acc[o + _MAX + i] = max(acc[o + _MAX + i], abs(err[i]))
        for i in range(4):
            acc[o + _EFF + i] += U[i] * U[i] * dt
    for i in range(3):
        step = acc[_STEP + i]
        if step != 0.0:
            acc[_OVER + i] = max(acc[_OVER + i], -err[i] * np.sign(step))
            if abs(err[i]) > SETTLING_BAND * abs(step):
                acc[_LAST_OUT + i] = t
            progress = 1.0 - err[i] / step        # fraction of the step covered
            if acc[_AT10 + i] < 0.0 and progress >= RISE_FRACTION:
                acc[_AT10 + i] = t
            if acc[_AT90 + i] < 0.0 and progress >= 1.0 - RISE_FRACTION:
                acc[_AT90 + i] = t


def finalize(acc, dt, step_like, rotors=None):
    """Metric arrays from accumulators.

    Parameters
    ----------
    acc : ndarray, shape (n, N_ACC)
    dt : ndarray, shape (n,)
        Sample periods (s).
    step_like : ndarray of bool, shape (n,)
        Runs whose reference is a set-point (overshoot and settling time apply).
    rotors : ndarray, shape (n, ROTOR_ACCUMULATORS.size), optional
        The kernels' rotor accumulators (:data:`ROTOR_ACCUMULATORS`; NaN rows for runs without
        rotors).

    Returns
    -------
    dict of str to ndarray, shape (n,)
        Keys :data:`METRIC_NAMES`; NaN where a metric does not apply.
    """
    acc = np.asarray(acc, dtype=np.float64)
    out = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        for w, prefix in ((0, ""), (1, AFTER)):
            o = w * _WINDOW
            count = acc[:, o + _COUNT]
            valid = count > 0
            for i, c in enumerate(CHANNELS):
                out[f"{prefix}rmse_{c}"] = np.where(valid, np.sqrt(acc[:, o + _SQ + i] / count),
                                                    np.nan)
            out[f"{prefix}rmse_3d"] = np.sqrt(sum(out[f"{prefix}rmse_{c}"] ** 2 for c in _POS))
            for i, c in enumerate(_POS):
                out[f"{prefix}max_error_{c}"] = np.where(valid, acc[:, o + _MAX + i], np.nan)
            span = (count - 1) * dt
            for i, u in enumerate(INPUT_NAMES):
                out[f"{prefix}control_effort_{u}"] = np.where(valid, acc[:, o + _EFF + i], np.nan)
                out[f"{prefix}chattering_{u}"] = np.where(count > 1, acc[:, o + _TV + i] / span,
                                                          np.nan)
            if w == 0:
                for i, c in enumerate(_POS):
                    step = np.abs(acc[:, _STEP + i])
                    applies = step_like & (step > 0) & valid
                    over = 100.0 * np.maximum(acc[:, _OVER + i], 0.0) / step
                    out[f"overshoot_{c}"] = np.where(applies, over, np.nan)
                    last = acc[:, _LAST_OUT + i]
                    last_sample = (count - 1) * dt
                    settled = applies & (last < last_sample - 0.5 * dt)
                    out[f"settling_time_{c}"] = np.where(
                        settled, np.where(last < 0.0, 0.0, last + dt), np.nan)
                    lo, hi = acc[:, _AT10 + i], acc[:, _AT90 + i]
                    out[f"rise_time_{c}"] = np.where(applies & (lo >= 0) & (hi >= 0), hi - lo,
                                                     np.nan)
        rot = (np.full((acc.shape[0], ROTOR_ACCUMULATORS.size), np.nan) if rotors is None
               else np.asarray(rotors, dtype=np.float64))
        for i in range(4):
            out[f"rotor_saturated_fraction_{i + 1}"] = (rot[:, _RA.saturated_1 + i]
                                                        / rot[:, _RA.steps])
            out[f"rotor_thrust_peak_{i + 1}"] = rot[:, _RA.peak_1 + i]
    return {name: out[name] for name in METRIC_NAMES}


def from_traces(t, err, U, dt, transient, step_like=False, rotors=None):
    """The same metrics from the traces of one run (NumPy reference of the streaming form).

    Parameters
    ----------
    t : ndarray, shape (k,)
        Every control instant of the run (s).
    err : ndarray, shape (k, 6)
        Errors as in :func:`accumulate`.
    U : ndarray, shape (k, 4)
        Commanded inputs.
    dt, transient : float
        Sample period and start of the steady part (s).
    step_like : bool
        Whether the reference is a set-point.
    rotors : (ndarray, ndarray, float), optional
        Delivered and commanded rotor thrusts (each shape (k, 4), N) and ``thrust_max`` (N),
        for runs with ``vehicle.rotors`` (the rotor metrics are NaN without).

    Returns
    -------
    dict of str to float
    """
    out = {}
    for i in range(4):
        if rotors is None:
            out[f"rotor_saturated_fraction_{i + 1}"] = out[f"rotor_thrust_peak_{i + 1}"] = np.nan
            continue
        T, T_cmd, tmax = rotors
        out[f"rotor_saturated_fraction_{i + 1}"] = float(
            np.mean((T_cmd[:, i] < 0.0) | (T_cmd[:, i] > tmax)))
        out[f"rotor_thrust_peak_{i + 1}"] = float(np.max(T[:, i]))
    for prefix, mask in (("", np.ones_like(t, dtype=bool)), (AFTER, t >= transient)):
        e, u = err[mask], U[mask]
        ok = len(e) > 0
        for i, c in enumerate(CHANNELS):
            out[f"{prefix}rmse_{c}"] = float(np.sqrt(np.mean(e[:, i] ** 2))) if ok else np.nan
        out[f"{prefix}rmse_3d"] = float(np.sqrt(np.mean(np.sum(e[:, :3] ** 2, axis=1)))) \
            if ok else np.nan
        for i, c in enumerate(_POS):
            out[f"{prefix}max_error_{c}"] = float(np.max(np.abs(e[:, i]))) if ok else np.nan
        for i, name in enumerate(INPUT_NAMES):
            out[f"{prefix}control_effort_{name}"] = float(np.sum(u[:, i] ** 2) * dt) if ok \
                else np.nan
            out[f"{prefix}chattering_{name}"] = (float(np.sum(np.abs(np.diff(u[:, i])))
                                                       / ((len(u) - 1) * dt))
                                                 if len(u) > 1 else np.nan)
    for i, c in enumerate(_POS):
        step = err[0, i]
        over = settle = np.nan
        if step_like and step != 0.0:
            over = 100.0 * max(float(np.max(-err[:, i] * np.sign(step))), 0.0) / abs(step)
            outside = np.nonzero(np.abs(err[:, i]) > SETTLING_BAND * abs(step))[0]
            if len(outside) == 0:
                settle = 0.0
            elif outside[-1] < len(t) - 1:
                settle = float(t[outside[-1]] + dt)
        rise = np.nan
        if step_like and step != 0.0:
            progress = 1.0 - err[:, i] / step
            lo = np.nonzero(progress >= RISE_FRACTION)[0]
            hi = np.nonzero(progress >= 1.0 - RISE_FRACTION)[0]
            if len(lo) and len(hi):
                rise = float(t[hi[0]] - t[lo[0]])
        out[f"overshoot_{c}"] = over
        out[f"settling_time_{c}"] = settle
        out[f"rise_time_{c}"] = rise
    return {name: out[name] for name in METRIC_NAMES}


def _value(v):
    v = float(v)
    return None if not np.isfinite(v) else v


def nested(flat, i):
    """JSON form of run ``i``'s metrics: ``{"rmse": {"x": ...}, ..., "after_transient": {...}}``.

    NaN (a metric that does not apply) becomes ``None``.
    """
    def window(prefix):
        return {
            "rmse": {c: _value(flat[f"{prefix}rmse_{c}"][i]) for c in CHANNELS},
            "rmse_3d": _value(flat[f"{prefix}rmse_3d"][i]),
            "max_error": {c: _value(flat[f"{prefix}max_error_{c}"][i]) for c in _POS},
            "control_effort": {u: _value(flat[f"{prefix}control_effort_{u}"][i])
                               for u in INPUT_NAMES},
            "chattering": {u: _value(flat[f"{prefix}chattering_{u}"][i]) for u in INPUT_NAMES},
        }

    doc = window("")
    doc["overshoot_percent"] = {c: _value(flat[f"overshoot_{c}"][i]) for c in _POS}
    doc["settling_time"] = {c: _value(flat[f"settling_time_{c}"][i]) for c in _POS}
    doc["rise_time"] = {c: _value(flat[f"rise_time_{c}"][i]) for c in _POS}
    doc["after_transient"] = window(AFTER)
    doc["rotors"] = {
        "saturated_fraction": {str(k): _value(flat[f"rotor_saturated_fraction_{k}"][i])
                               for k in range(1, 5)},
        "thrust_peak": {str(k): _value(flat[f"rotor_thrust_peak_{k}"][i]) for k in range(1, 5)}}
    return doc
