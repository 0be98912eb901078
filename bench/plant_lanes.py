"""The plant's RK4 step one run at a time (the kernels' form) against runs advanced together.

A measurement for the block kernel that ``docs/performance.md`` describes (not used by the
package): the same RK4 step of the paper's plant with the inputs and disturbances held, over
4,096 runs of 1,000 steps, (1) as the kernels run it, one run at a time with libm's ``sin`` and
``cos``, and (2) eight runs at a time, every quantity a row of eight in one flat array (so that
LLVM proves the rows apart without run-time checks) with a branch-free polynomial ``sincos``,
and (3) the same with separate arrays per quantity. Prints nanoseconds per run-step (one
core), the lanes' speed-up and the largest state difference after 1 s.

Usage: ``python bench/plant_lanes.py [--runs 4096] [--steps 1000]``
"""

import argparse
import time

import numba
import numpy as np

from ftcanalysis.model.dynamics import VEHICLE, plant_rhs
from ftcanalysis.model.state import STATE
from ftcanalysis.params import PAPER_VEHICLE

LANES = 8
_S = STATE.at


def njit(func=None, **options):
    """numba with the toolkit's error model (the Python one's division check stops the
    vectoriser)."""
    decorate = numba.njit(error_model="numpy", nogil=True, **options)
    return decorate if func is None else decorate(func)


# Cody-Waite reduction by pi/2 with fdlibm's constants, fdlibm's sin and cos kernels.
_PIO2_1, _PIO2_2, _PIO2_2T = 1.57079632673412561417e+00, 6.07710050630396597660e-11, \
    2.02226624879595063154e-21
_PIO2_1T = 6.07710050650619224932e-11
_INVPIO2, _ROUND = 6.36619772367581382433e-01, 6755399441055744.0
_S1, _S2, _S3, _S4, _S5, _S6 = (-1.66666666666666324348e-01, 8.33333333332248946124e-03,
                                -1.98412698298579493134e-04, 2.75573137070700676789e-06,
                                -2.50507602534068634195e-08, 1.58969099521155010221e-10)
_C1, _C2, _C3, _C4, _C5, _C6 = (4.16666666666666019037e-02, -1.38888888888741095749e-03,
                                2.48015872894767294178e-05, -2.75573143513906633035e-07,
                                2.08757232129817482790e-09, -1.13596475577881948265e-11)


@njit(inline="always")
def sincos(x):
    """``(sin x, cos x)`` without branches (moderate |x|: the two-step reduction)."""
    n = (x * _INVPIO2 + _ROUND) - _ROUND
    t = x - n * _PIO2_1
    w = n * _PIO2_2
    r = t - w
    w = n * _PIO2_2T - ((t - r) - w)
    y = r - w
    yy = (r - y) - w
    z = y * y
    v = z * y
    s = y - ((z * (0.5 * yy - v * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
              - yy) - v * _S1)
    hz = 0.5 * z
    ww = 1.0 - hz
    c = ww + (((1.0 - ww) - hz)
              + (z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
                 - y * yy))
    q = n - 4.0 * np.floor(n * 0.25)
    odd = q == 1.0 or q == 3.0
    sn, cs = (c if odd else s), (s if odd else c)
    return (-sn if q >= 2.0 else sn), (-cs if (q == 1.0 or q == 2.0) else cs)


# flat block: rows of LANES at these offsets (state, stage state, k1..k4, inputs, disturbances,
# vehicle in the order mass, Ix, Iy, Iz, K1..K6, g)
_X, _XT, _K1, _K2, _K3, _K4, _U, _D, _V = (i * 12 * LANES for i in range(9))
_VEH = ("mass", "Ix", "Iy", "Iz", "K1", "K2", "K3", "K4", "K5", "K6", "g")


@njit(inline="always")
def _rhs_lanes(w, ox, ok):
    for j in range(LANES):
        m, ix, iy, iz = (w[_V + j], w[_V + LANES + j], w[_V + 2 * LANES + j],
                         w[_V + 3 * LANES + j])
        p, q, r = w[ox + 9 * LANES + j], w[ox + 10 * LANES + j], w[ox + 11 * LANES + j]
        sph, cph = sincos(w[ox + 3 * LANES + j])
        sth, cth = sincos(w[ox + 4 * LANES + j])
        sps, cps = sincos(w[ox + 5 * LANES + j])
        a = w[_U + j] / m
        for i in range(6):
            w[ok + i * LANES + j] = w[ox + (6 + i) * LANES + j]
        w[ok + 6 * LANES + j] = (-w[_V + 4 * LANES + j] / m * w[ox + 6 * LANES + j]
                                 + (a * (cph * sth * cps + sph * sps) + w[_D + j]))
        w[ok + 7 * LANES + j] = (-w[_V + 5 * LANES + j] / m * w[ox + 7 * LANES + j]
                                 + (a * (cph * sth * sps - sph * cps) + w[_D + LANES + j]))
        w[ok + 8 * LANES + j] = ((-w[_V + 6 * LANES + j] / m * w[ox + 8 * LANES + j]
                                  - w[_V + 10 * LANES + j])
                                 + (a * cph * cth + w[_D + 2 * LANES + j]))
        w[ok + 9 * LANES + j] = (((iy - iz) / ix * q * r - w[_V + 7 * LANES + j] / ix * p)
                                 + (w[_U + LANES + j] / ix + w[_D + 3 * LANES + j]))
        w[ok + 10 * LANES + j] = (((iz - ix) / iy * p * r - w[_V + 8 * LANES + j] / iy * q)
                                  + (w[_U + 2 * LANES + j] / iy + w[_D + 4 * LANES + j]))
        w[ok + 11 * LANES + j] = (((ix - iy) / iz * p * q - w[_V + 9 * LANES + j] / iz * r)
                                  + (w[_U + 3 * LANES + j] / iz + w[_D + 5 * LANES + j]))


@njit
def lanes(x0, u, d, veh, n_steps, dt):
    """RK4 of blocks of LANES runs in one flat array (``veh`` columns in :data:`_VEH` order)."""
    out = np.empty_like(x0)
    w = np.zeros(9 * 12 * LANES)
    n = 12 * LANES
    for b in range(x0.shape[0] // LANES):
        for j in range(LANES):
            r = b * LANES + j
            for i in range(12):
                w[_X + i * LANES + j] = x0[r, i]
            for i in range(4):
                w[_U + i * LANES + j] = u[r, i]
            for i in range(6):
                w[_D + i * LANES + j] = d[r, i]
            for i in range(11):
                w[_V + i * LANES + j] = veh[r, i]
        for _ in range(n_steps):
            _rhs_lanes(w, _X, _K1)
            for i in range(n):
                w[_XT + i] = w[_X + i] + 0.5 * dt * w[_K1 + i]
            _rhs_lanes(w, _XT, _K2)
            for i in range(n):
                w[_XT + i] = w[_X + i] + 0.5 * dt * w[_K2 + i]
            _rhs_lanes(w, _XT, _K3)
            for i in range(n):
                w[_XT + i] = w[_X + i] + dt * w[_K3 + i]
            _rhs_lanes(w, _XT, _K4)
            for i in range(n):
                w[_X + i] += dt / 6.0 * (w[_K1 + i] + 2.0 * w[_K2 + i] + 2.0 * w[_K3 + i]
                                         + w[_K4 + i])
        for j in range(LANES):
            for i in range(12):
                out[b * LANES + j, i] = w[_X + i * LANES + j]
    return out


@njit(inline="always")
def _rhs_arrays(x, u, d, v, k):
    for j in range(LANES):
        m, ix, iy, iz = v[0, j], v[1, j], v[2, j], v[3, j]
        p, q, r = x[9, j], x[10, j], x[11, j]
        sph, cph = sincos(x[3, j])
        sth, cth = sincos(x[4, j])
        sps, cps = sincos(x[5, j])
        a = u[0, j] / m
        for i in range(6):
            k[i, j] = x[6 + i, j]
        k[6, j] = -v[4, j] / m * x[6, j] + (a * (cph * sth * cps + sph * sps) + d[0, j])
        k[7, j] = -v[5, j] / m * x[7, j] + (a * (cph * sth * sps - sph * cps) + d[1, j])
        k[8, j] = (-v[6, j] / m * x[8, j] - v[10, j]) + (a * cph * cth + d[2, j])
        k[9, j] = ((iy - iz) / ix * q * r - v[7, j] / ix * p) + (u[1, j] / ix + d[3, j])
        k[10, j] = ((iz - ix) / iy * p * r - v[8, j] / iy * q) + (u[2, j] / iy + d[4, j])
        k[11, j] = ((ix - iy) / iz * p * q - v[9, j] / iz * r) + (u[3, j] / iz + d[5, j])


@njit
def lanes_arrays(x0, u, d, veh, n_steps, dt):
    """As :func:`lanes` with one (12, LANES) array per quantity."""
    out = np.empty_like(x0)
    x, xt = np.empty((12, LANES)), np.empty((12, LANES))
    k1, k2, k3, k4 = (np.empty((12, LANES)), np.empty((12, LANES)), np.empty((12, LANES)),
                      np.empty((12, LANES)))
    ub, db, vb = np.empty((4, LANES)), np.empty((6, LANES)), np.empty((11, LANES))
    for b in range(x0.shape[0] // LANES):
        for j in range(LANES):
            r = b * LANES + j
            for i in range(12):
                x[i, j] = x0[r, i]
            for i in range(4):
                ub[i, j] = u[r, i]
            for i in range(6):
                db[i, j] = d[r, i]
            for i in range(11):
                vb[i, j] = veh[r, i]
        for _ in range(n_steps):
            _rhs_arrays(x, ub, db, vb, k1)
            for i in range(12):
                for j in range(LANES):
                    xt[i, j] = x[i, j] + 0.5 * dt * k1[i, j]
            _rhs_arrays(xt, ub, db, vb, k2)
            for i in range(12):
                for j in range(LANES):
                    xt[i, j] = x[i, j] + 0.5 * dt * k2[i, j]
            _rhs_arrays(xt, ub, db, vb, k3)
            for i in range(12):
                for j in range(LANES):
                    xt[i, j] = x[i, j] + dt * k3[i, j]
            _rhs_arrays(xt, ub, db, vb, k4)
            for i in range(12):
                for j in range(LANES):
                    x[i, j] += dt / 6.0 * (k1[i, j] + 2.0 * k2[i, j] + 2.0 * k3[i, j]
                                           + k4[i, j])
        for j in range(LANES):
            for i in range(12):
                out[b * LANES + j, i] = x[i, j]
    return out


@njit
def scalar(x0, u, d, veh, n_steps, dt):
    """The kernels' form: one run at a time, :func:`plant_rhs` with libm."""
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
    ap.add_argument("--runs", type=int, default=4096, help="a multiple of 8")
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
    by_name = np.stack([veh[:, VEHICLE[name]] for name in _VEH], axis=1)
    forms = {"scalar (kernels)": (scalar, veh), "8 lanes, one array": (lanes, by_name),
             "8 lanes, an array each": (lanes_arrays, by_name)}
    ends = {k: f(x0, u, d, v, args.steps, dt) for k, (f, v) in forms.items()}   # compile
    best = dict.fromkeys(forms, np.inf)
    for _ in range(3):
        for k, (f, v) in forms.items():
            t0 = time.perf_counter()
            f(x0, u, d, v, args.steps, dt)
            best[k] = min(best[k], time.perf_counter() - t0)
    base = best["scalar (kernels)"]
    print(f"plant RK4 step, {n} runs x {args.steps} steps, one core, best of 3")
    for k in forms:
        diff = np.abs(ends[k] - ends["scalar (kernels)"]).max()
        print(f"  {k:24s} {best[k] / (n * args.steps) * 1e9:6.1f} ns a run-step   "
              f"x{base / best[k]:.2f}   max |state difference| {diff:.1e}")


if __name__ == "__main__":
    main()
