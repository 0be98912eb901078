"""The plant's RK4 step one run at a time (the kernels' form before the blocks) against the
block of ``ftcanalysis.model.block`` that the kernels use, which advances LANES runs together.

Over 4,096 runs of 1,000 steps with the inputs and disturbances held: (1) one run at a time,
``plant_rhs`` with libm's ``sin`` and ``cos``; (2) the block, LANES runs at a time in one flat
array (``fastmath.sincos``, vectorised across the lanes). Prints nanoseconds per run-step (one
core), the speed-up and the largest state difference after 1 s.

Usage: ``python bench/plant_lanes.py [--runs 4096] [--steps 1000]``
"""

import argparse
import time

import numba
import numpy as np

from ftcanalysis._jit import njit
from ftcanalysis.model.block import (BLOCK, LANES, get_state, hold_inputs, load_vehicle,
                                     put_disturbance, put_state, rk4_block)
from ftcanalysis.model.dynamics import VEHICLE, plant_rhs
from ftcanalysis.params import PAPER_VEHICLE

_ROWS, _B = BLOCK.size, BLOCK.at


@njit
def lanes(x0, u, d, veh, n_steps, dt):
    """The kernels' block: LANES runs at a time."""
    out = np.empty_like(x0)
    w = np.zeros(_ROWS * LANES)
    for b in range(x0.shape[0] // LANES):
        for j in range(LANES):
            r = b * LANES + j
            put_state(w, j, x0[r])
            load_vehicle(w, j, veh[r], dt)
            hold_inputs(w, j, u[r])
            for row in (_B.d_x, _B.dhalf_x, _B.dend_x):
                put_disturbance(w, j, row, d[r])
        for _ in range(n_steps):
            rk4_block(w, np.int64(LANES))
        for j in range(LANES):
            get_state(w, j, out[b * LANES + j])
    return out


@njit
def scalar(x0, u, d, veh, n_steps, dt):
    """One run at a time, :func:`plant_rhs` with libm."""
    out = np.empty_like(x0)
    k1, k2, k3, k4, xt = (np.empty(12), np.empty(12), np.empty(12), np.empty(12),
                          np.empty(12))
    for r in range(x0.shape[0]):
        x = x0[r].copy()
        ur, dr, vr = u[r], d[r], veh[r]
        for _ in range(n_steps):
            plant_rhs(x, ur, dr, vr, k1)
            for i in range(12):
                xt[i] = x[i] + 0.5 * dt * k1[i]
            plant_rhs(xt, ur, dr, vr, k2)
            for i in range(12):
                xt[i] = x[i] + 0.5 * dt * k2[i]
            plant_rhs(xt, ur, dr, vr, k3)
            for i in range(12):
                xt[i] = x[i] + dt * k3[i]
            plant_rhs(xt, ur, dr, vr, k4)
            for i in range(12):
                x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        out[r] = x
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=4096, help=f"a multiple of {LANES}")
    ap.add_argument("--steps", type=int, default=1000)
    args = ap.parse_args()
    numba.set_num_threads(1)
    n, dt = args.runs - args.runs % LANES, 1e-3
    rng = np.random.default_rng(1)
    x0 = 0.1 * rng.normal(size=(n, 12))
    veh = np.tile(PAPER_VEHICLE.pack(), (n, 1))
    u = np.zeros((n, 4))
    u[:, 0] = veh[:, VEHICLE["mass"]] * veh[:, VEHICLE["g"]] * (1 + 0.01 * rng.normal(size=n))
    u[:, 1:] = 0.01 * rng.normal(size=(n, 3))
    d = 0.1 * rng.normal(size=(n, 6))
    forms = {"one run at a time": scalar, f"block of {LANES} lanes": lanes}
    ends = {k: f(x0, u, d, veh, args.steps, dt) for k, f in forms.items()}   # compile
    best = dict.fromkeys(forms, np.inf)
    for _ in range(3):
        for k, f in forms.items():
            t0 = time.perf_counter()
            f(x0, u, d, veh, args.steps, dt)
            best[k] = min(best[k], time.perf_counter() - t0)
    base = best["one run at a time"]
    print(f"plant RK4 step, {n} runs x {args.steps} steps, one core, best of 3")
    for k in forms:
        diff = np.abs(ends[k] - ends["one run at a time"]).max()
        print(f"  {k:20s} {best[k] / (n * args.steps) * 1e9:6.1f} ns a run-step   "
              f"x{base / best[k]:.2f}   max |state difference| {diff:.1e}")


if __name__ == "__main__":
    main()
