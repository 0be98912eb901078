"""What a run's time loop needs that depends on time alone, computed once for the runs that
share it (layer L2).

The disturbances (:func:`ftcanalysis.disturbances.evaluate`, twice a step: at the middle and at
the end of the RK4 step) and the reference (:func:`ftcanalysis.trajectory.reference`, at every
step) are functions of time and of the scenario's terms and trajectory only. A batch of runs that
share their terms, trajectory and time step (a sweep over faults or gains) reads them from one
precomputed *signal* instead of evaluating their sines, cosines and exponentials at every step
in every run. The kernels evaluate at ``t = k * dt``, ``t + 0.5 * dt`` and ``t + dt``, and so
does :func:`signal`: the values are the same bits.
"""

import numpy as np

from ._jit import cached_njit
from .disturbances import evaluate
from .layout import Layout
from .model.state import CHANNELS
from .trajectory import N_REF, REFERENCE, reference

__all__ = ["SIGNAL", "signal"]

#: A row of a precomputed signal (:func:`signal`): the disturbance accelerations at the middle of
#: an RK4 step and at its end (m/s^2, rad/s^2), and the reference (:data:`REFERENCE`) at the step.
SIGNAL = Layout([f"{at}_{c}" for at in ("half", "end") for c in CHANNELS]
                + [f"ref_{n}" for n in REFERENCE])
_SG = SIGNAL.at


@cached_njit()
def _signal(table, tp, dt, n_steps, out):
    d = np.empty(6)
    ref = np.empty(N_REF)
    evaluate(0.0, table, d)
    for i in range(6):
        out[0, _SG.half_x + i] = d[i]
        out[0, _SG.end_x + i] = d[i]
    for k in range(n_steps + 1):
        t = k * dt                       # the kernels' expressions, so the same bits
        reference(t, tp, ref)
        for i in range(N_REF):
            out[k, _SG.ref_x + i] = ref[i]
        if k < n_steps:
            evaluate(t + 0.5 * dt, table, d)
            for i in range(6):
                out[k + 1, _SG.half_x + i] = d[i]
            evaluate(t + dt, table, d)
            for i in range(6):
                out[k + 1, _SG.end_x + i] = d[i]


def signal(table, tp, dt, n_steps):
    """The disturbances and the reference of a run's steps, for every run that shares them.

    The kernels add a row's disturbances to what :func:`~ftcanalysis.disturbances.evaluate`
    gives for the run's own (then empty) table, which changes no bit (``0.0 + d`` is ``d``, and a
    sum that starts at ``0.0`` is never ``-0.0``), and copy its reference.

    Parameters
    ----------
    table : ndarray, shape (n_terms, 5)
        :func:`~ftcanalysis.disturbances.terms` of the run.
    tp : ndarray
        ``TrajectorySpec.pack()`` of the run.
    dt : float
        Integration step (s).
    n_steps : int

    Returns
    -------
    ndarray, shape (n_steps + 1, 24)
        Row ``k``: the reference at ``k dt``; row 0: the disturbances at ``t = 0`` (twice); row
        ``k + 1``: the disturbances at ``k dt + dt / 2`` and ``k dt + dt`` (:data:`SIGNAL`),
        evaluated as the kernels evaluate them.
    """
    out = np.empty((int(n_steps) + 1, SIGNAL.size))
    _signal(np.ascontiguousarray(table, dtype=np.float64),
            np.ascontiguousarray(tp, dtype=np.float64), float(dt), int(n_steps), out)
    return out
