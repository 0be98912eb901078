"""The plant's RK4 step for :data:`LANES` runs at a time, laid out so that LLVM vectorises it
across the runs (layer L1).

A kernel (:mod:`ftcanalysis.kernel`) advances its runs in blocks of :data:`LANES`: the
controllers and the stages stay scalar code, one run at a time, while the plant integrates the
whole block in one flat array ``w`` of :data:`BLOCK` rows, each row holding one quantity of
every lane (``w[BLOCK[name] * LANES + lane]``; one array, so that LLVM proves the rows apart
without run-time checks). Every quantity of the step that depends only on values held during it
(the vehicle's quotients, the inputs divided by mass and inertia) is computed once, not at each
of the four stages.

The arithmetic is :func:`ftcanalysis.model.dynamics.plant_rhs` and the classical RK4, operation
for operation; only ``sin`` and ``cos`` come from :func:`ftcanalysis.fastmath.sincos` (libm's
under ``FTC_STRICT_MATH``, which therefore gives the bits of the kernels that ran one run at a
time, before the blocks: ``bench/identical.py --strict-math``). Each stage takes them without
the reduction by pi/2 (:func:`~ftcanalysis.fastmath.sincos_unreduced`, the same bits below
pi/4) and reduces an angle only when one of its lanes' values needs it, so that a stage of
small angles costs less (NDO-SMC's kernel about 1.1 times as fast, ``docs/performance.md``)
and a lane's bits do not depend on its neighbours.
"""

from .._jit import njit
from ..fastmath import sincos, sincos_unreduced, unreduced
from ..layout import Layout
from .dynamics import VEHICLE
from .state import CHANNELS, N_STATES, STATE, STATE_NAMES

__all__ = ["LANES", "BLOCK", "load_vehicle", "hold_inputs", "put_state", "get_state",
           "put_disturbance", "clear_lane", "rk4_block"]

#: Runs a block advances together (8 float64: one AVX-512 or two AVX2 registers a row).
LANES = 8
_STAGES = ("x", "xt", "k1", "k2", "k3", "k4")
#: Rows of a block: the state, the stage state and the four slopes (``<row>_<state>``), the
#: held inputs and their quotients by mass or inertia, the disturbances of the three RK4 times
#: (``d_`` at t, ``dhalf_`` at t + dt/2, ``dend_`` at t + dt), the vehicle's mass, inertias and
#: quotients, the time step and its sixth, the sines and cosines of the stage state's angles.
BLOCK = Layout([f"{s}_{n}" for s in _STAGES for n in STATE_NAMES]
               + [f"u{i}" for i in range(1, 5)]
               + ["accel", "torque_roll", "torque_pitch", "torque_yaw"]
               + [f"{p}_{c}" for p in ("d", "dhalf", "dend") for c in CHANNELS]
               + ["mass", "Ix", "Iy", "Iz"]
               + ["drag_vx", "drag_vy", "drag_vz", "g", "gyro_roll", "damp_roll", "gyro_pitch",
                  "damp_pitch", "gyro_yaw", "damp_yaw", "dt", "dt6"]
               + [f"{f}_{a}" for f in ("sin", "cos") for a in ("roll", "pitch", "yaw")])
_B, _V, _S = BLOCK.at, VEHICLE.at, STATE.at
_N_ROWS = BLOCK.size
_L = LANES


@njit(inline="always")
def load_vehicle(w, j, veh, dt):
    """Lane ``j``'s vehicle (``VehicleParams.pack()``) and time step (s)."""
    m, ix, iy, iz = veh[_V.mass], veh[_V.Ix], veh[_V.Iy], veh[_V.Iz]
    w[_B.mass * _L + j], w[_B.Ix * _L + j], w[_B.Iy * _L + j], w[_B.Iz * _L + j] = m, ix, iy, iz
    w[_B.drag_vx * _L + j] = -veh[_V.K1] / m
    w[_B.drag_vy * _L + j] = -veh[_V.K2] / m
    w[_B.drag_vz * _L + j] = -veh[_V.K3] / m
    w[_B.g * _L + j] = veh[_V.g]
    w[_B.gyro_roll * _L + j] = (iy - iz) / ix
    w[_B.damp_roll * _L + j] = veh[_V.K4] / ix
    w[_B.gyro_pitch * _L + j] = (iz - ix) / iy
    w[_B.damp_pitch * _L + j] = veh[_V.K5] / iy
    w[_B.gyro_yaw * _L + j] = (ix - iy) / iz
    w[_B.damp_yaw * _L + j] = veh[_V.K6] / iz
    w[_B.dt * _L + j] = dt
    w[_B.dt6 * _L + j] = dt / 6.0


@njit(inline="always")
def hold_inputs(w, j, u):
    """Lane ``j``'s applied inputs ``u`` (N, N*m) for the step, and their quotients by the mass
    and the inertias (here, in the lanes' scalar part: in the block, a loop of divisions small
    enough for LLVM to unroll before it vectorises stayed scalar code)."""
    for i in range(4):          # u1 / mass, u2 / Ix, ...: the rows are in the same order
        w[(_B.u1 + i) * _L + j] = u[i]
        w[(_B.accel + i) * _L + j] = u[i] / w[(_B.mass + i) * _L + j]


@njit(inline="always")
def put_state(w, j, x):
    """Lane ``j``'s state from ``x`` (shape (12,))."""
    for i in range(N_STATES):
        w[(_B.x_x + i) * _L + j] = x[i]


@njit(inline="always")
def get_state(w, j, x):
    """Lane ``j``'s state into ``x``."""
    for i in range(N_STATES):
        x[i] = w[(_B.x_x + i) * _L + j]


@njit(inline="always")
def put_disturbance(w, j, row, d):
    """Lane ``j``'s disturbances ``d`` (shape (6,)) into the rows from ``row`` (``d_x``,
    ``dhalf_x`` or ``dend_x``)."""
    for i in range(6):
        w[(row + i) * _L + j] = d[i]


@njit(inline="always")
def _rhs(w, lanes, src, dst, dist):
    """Slopes of lanes ``0..lanes-1`` at the state of the rows from ``src`` (``x_`` or
    ``xt_``) into the rows from ``dst``, with the disturbances of the rows from ``dist`` (the
    arithmetic of ``plant_rhs``)."""
    # the sines and cosines of the three angles' rows without the reduction by pi/2 (the same
    # bits when it changes nothing, as for small angles), then reduced for an angle of which
    # a lane needs it; one inlined copy of each (each copy of sincos took seconds to compile).
    # Three flags, each and-ed with `small | (a != k)`, not one bit mask: with the mask LLVM
    # left the loop scalar (tests/test_dynamics.py counts its vector operations)
    roll, pitch, yaw = True, True, True
    for j in range(lanes):
        for a in range(3):
            x = w[(src + _S.roll + a) * _L + j]
            w[(_B.sin_roll + a) * _L + j], w[(_B.cos_roll + a) * _L + j] = sincos_unreduced(x)
            small = unreduced(x)
            roll &= small | (a != 0)
            pitch &= small | (a != 1)
            yaw &= small | (a != 2)
    for a in range(3):
        if not (roll if a == 0 else (pitch if a == 1 else yaw)):
            for j in range(lanes):
                w[(_B.sin_roll + a) * _L + j], w[(_B.cos_roll + a) * _L + j] = sincos(
                    w[(src + _S.roll + a) * _L + j])
    for j in range(lanes):
        sph, cph = w[_B.sin_roll * _L + j], w[_B.cos_roll * _L + j]
        sth, cth = w[_B.sin_pitch * _L + j], w[_B.cos_pitch * _L + j]
        sps, cps = w[_B.sin_yaw * _L + j], w[_B.cos_yaw * _L + j]
        p, q = w[(src + _S.roll_rate) * _L + j], w[(src + _S.pitch_rate) * _L + j]
        r = w[(src + _S.yaw_rate) * _L + j]
        a = w[_B.accel * _L + j]
        w[(dst + 6) * _L + j] = (w[_B.drag_vx * _L + j] * w[(src + _S.vx) * _L + j]
                                 + (a * (cph * sth * cps + sph * sps) + w[dist * _L + j]))
        w[(dst + 7) * _L + j] = (w[_B.drag_vy * _L + j] * w[(src + _S.vy) * _L + j]
                                 + (a * (cph * sth * sps - sph * cps) + w[(dist + 1) * _L + j]))
        w[(dst + 8) * _L + j] = ((w[_B.drag_vz * _L + j] * w[(src + _S.vz) * _L + j]
                                  - w[_B.g * _L + j])
                                 + (a * cph * cth + w[(dist + 2) * _L + j]))
        w[(dst + 9) * _L + j] = ((w[_B.gyro_roll * _L + j] * q * r - w[_B.damp_roll * _L + j] * p)
                                 + (w[_B.torque_roll * _L + j] + w[(dist + 3) * _L + j]))
        w[(dst + 10) * _L + j] = ((w[_B.gyro_pitch * _L + j] * p * r
                                   - w[_B.damp_pitch * _L + j] * q)
                                  + (w[_B.torque_pitch * _L + j] + w[(dist + 4) * _L + j]))
        w[(dst + 11) * _L + j] = ((w[_B.gyro_yaw * _L + j] * p * q - w[_B.damp_yaw * _L + j] * r)
                                  + (w[_B.torque_yaw * _L + j] + w[(dist + 5) * _L + j]))
        for i in range(6):
            w[(dst + i) * _L + j] = w[(src + _S.vx + i) * _L + j]


@njit(inline="always")
def _stage(w, lanes, weight, k):
    """``xt = x + weight * dt * k`` for lanes ``0..lanes-1``."""
    for j in range(lanes):
        h = weight * w[_B.dt * _L + j]
        for i in range(N_STATES):
            w[(_B.xt_x + i) * _L + j] = w[(_B.x_x + i) * _L + j] + h * w[(k + i) * _L + j]


#: The four RK4 stages: the rows of their slopes and disturbances, the weight of the next
#: stage state (the fourth's, zero, is never read: the next step starts from its state).
_SLOPES = (_B.k1_x, _B.k2_x, _B.k3_x, _B.k4_x)
#: The state each stage's slopes are taken at (the first's is the state itself: no copy).
_SOURCES = (_B.x_x, _B.xt_x, _B.xt_x, _B.xt_x)
_TIMES = (_B.d_x, _B.dhalf_x, _B.dhalf_x, _B.dend_x)
_WEIGHTS = (0.5, 0.5, 1.0, 0.0)
#: The states of each loop of the final update (two loops of six: one of twelve, with its five
#: rows read a state, had too many dependences for LLVM's loop vectoriser, which left it
#: unrolled scalar code).
_HALF = N_STATES // 2


@njit(inline="always")
def _rk4(w, lanes):
    """One RK4 step of lanes ``0..lanes-1`` (``lanes`` a constant: see :func:`rk4_block`)."""
    for s in range(4):      # one inlined copy of the slopes' code, not four
        _rhs(w, lanes, _SOURCES[s], _SLOPES[s], _TIMES[s])
        _stage(w, lanes, _WEIGHTS[s], _SLOPES[s])
    for half in range(2):
        for j in range(lanes):
            h = w[_B.dt6 * _L + j]
            for i0 in range(_HALF):
                i = half * _HALF + i0
                w[(_B.x_x + i) * _L + j] += h * (
                    w[(_B.k1_x + i) * _L + j] + 2.0 * w[(_B.k2_x + i) * _L + j]
                    + 2.0 * w[(_B.k3_x + i) * _L + j] + w[(_B.k4_x + i) * _L + j])


@njit(internal=True)
def rk4_block(w, n):
    """One RK4 step of lanes ``0..n-1``: the state rows advance by ``dt`` with the held inputs
    and the disturbances of the ``d_``, ``dhalf_`` and ``dend_`` rows; ``k1_`` holds F(t, x)
    after.

    The step computes every lane when more than half of them are busy, the first half when ``n``
    is at most half (a batch's last runs) and the first lane alone when ``n`` is at most one (a
    single run), each with loops over a constant number of lanes, outermost, the rows inside:
    LLVM vectorises a loop over the lanes only when it knows its trip count (with the run-time
    count ``n``, at most eight, it ran the loops' scalar remainders) and only if it has not
    unrolled the loop first (numba leaves LLVM's SLP vectoriser off, so a loop unrolled first
    stays scalar code). An idle lane (:func:`clear_lane`) costs what a busy one does, which in
    vector code is nothing more. Loops of four lanes are partly unrolled into scalar code, so a
    single run's step of one lane is scalar code that does a quarter of the work (about 220 ns a
    step against 320 for four lanes and 446 for eight, one core of the AMD machine of
    ``docs/performance.md``); every lane's arithmetic is the same in each, bit for bit.
    """
    if n > _L // 2:
        _rk4(w, _L)
    elif n > 1:
        _rk4(w, _L // 2)
    else:
        _rk4(w, 1)


@njit(inline="always")
def clear_lane(w, j):
    """Zero every row of lane ``j`` but its mass and inertias (one): an idle lane's steps
    compute finite numbers that nothing reads."""
    for i in range(_N_ROWS):
        w[i * _L + j] = 0.0
    for i in range(4):
        w[(_B.mass + i) * _L + j] = 1.0     # mass, Ix, Iy, Iz
