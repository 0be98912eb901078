"""The numeric right-hand side against the paper's equations worked out by hand."""

import math
import re

import numpy as np
import pytest

from ftcanalysis._jit import njit
from ftcanalysis.model.block import (BLOCK, LANES, _rk4, clear_lane, get_state, hold_inputs,
                                     load_vehicle, put_disturbance, put_state, rk4_block)
from ftcanalysis.model.dynamics import rhs
from ftcanalysis.model.state import N_STATES, STATE_INDEX
from ftcanalysis.params import PAPER_VEHICLE, VehicleParams


def paper_equations(x, u, d, p):
    """The paper's six equations (first display of paper.md), written out term by term."""
    X, Y, Z, phi, th, psi, vx, vy, vz, dphi, dth, dpsi = x
    u1, u2, u3, u4 = u
    m = p.mass
    return [
        vx, vy, vz, dphi, dth, dpsi,
        -p.K1 / m * vx + u1 / m * (math.cos(phi) * math.sin(th) * math.cos(psi)
                                   + math.sin(phi) * math.sin(psi)) + d[0],
        -p.K2 / m * vy + u1 / m * (math.cos(phi) * math.sin(th) * math.sin(psi)
                                   - math.sin(phi) * math.cos(psi)) + d[1],
        -p.K3 / m * vz + u1 / m * math.cos(phi) * math.cos(th) - p.g + d[2],
        (p.Iy - p.Iz) / p.Ix * dth * dpsi - p.K4 / p.Ix * dphi + u2 / p.Ix + d[3],
        (p.Iz - p.Ix) / p.Iy * dphi * dpsi - p.K5 / p.Iy * dth + u3 / p.Iy + d[4],
        (p.Ix - p.Iy) / p.Iz * dphi * dth - p.K6 / p.Iz * dpsi + u4 / p.Iz + d[5],
    ]


def test_rhs_matches_paper_equations_at_random_batch_states():
    rng = np.random.default_rng(1)
    n = 50
    x = rng.uniform(-1.2, 1.2, (n, N_STATES))
    u = rng.uniform([0, -0.5, -0.5, -0.5], [25, 0.5, 0.5, 0.5], (n, 4))
    d = rng.normal(0, 0.3, (n, 6))
    got = rhs(x, u, d)
    want = np.array([paper_equations(x[i], u[i], d[i], PAPER_VEHICLE) for i in range(n)])
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_rhs_per_run_vehicles():
    heavy = VehicleParams(mass=2.0, Ix=0.02)
    x = np.zeros((2, N_STATES))
    got = rhs(x, [[10.0, 0.01, 0, 0]] * 2, vehicle=[PAPER_VEHICLE, heavy])
    # hand values: z'' = u1/m - g; roll'' = u2 / Ix
    assert got[0, 8] == pytest.approx(10.0 / 1.2 - 9.8, abs=1e-14)
    assert got[1, 8] == pytest.approx(10.0 / 2.0 - 9.8, abs=1e-14)
    assert got[0, 9] == pytest.approx(0.01 / 0.0091, rel=1e-14)
    assert got[1, 9] == pytest.approx(0.01 / 0.02, rel=1e-14)


def test_hover_is_an_equilibrium():
    x = np.zeros((3, N_STATES))
    x[:, :3] = [[0, 0, 0], [1, -2, 5], [3, 3, 3]]
    x[:, STATE_INDEX["yaw"]] = [0.0, 0.7, -2.0]   # any heading
    u = [PAPER_VEHICLE.mass * PAPER_VEHICLE.g, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(rhs(x, u), 0.0, atol=1e-14)


_ROWS, _B = BLOCK.size, BLOCK.at


@njit
def _block_steps(x0, u, dh, de, d0, veh, dt, n_lanes, n_steps):
    """``n_steps`` RK4 steps of ``n_lanes`` lanes of a block, inputs and disturbances held."""
    w = np.zeros(_ROWS * LANES)
    for j in range(LANES):
        clear_lane(w, j)
    for j in range(n_lanes):
        put_state(w, j, x0[j])
        load_vehicle(w, j, veh[j], dt[j])
        hold_inputs(w, j, u[j])
        put_disturbance(w, j, _B.d_x, d0[j])
        put_disturbance(w, j, _B.dhalf_x, dh[j])
        put_disturbance(w, j, _B.dend_x, de[j])
    for _ in range(n_steps):
        rk4_block(w, np.int64(n_lanes))
    out = np.empty((n_lanes, N_STATES))
    for j in range(n_lanes):
        get_state(w, j, out[j])
    return out


@pytest.mark.parametrize("n_lanes", [1, 3, 5, 8])   # the step of one, four, eight lanes
def test_the_block_rk4_is_the_classical_rk4_of_the_model(n_lanes):
    """Reference: the textbook RK4 of :func:`rhs` (the paper's equations, libm's sin and cos)
    with the disturbances of t, t + dt/2 and t + dt, lanes with different vehicles and steps.
    The block uses ``fastmath.sincos`` (within one ulp of libm's): after 200 steps the states
    agree within 1e-13 relative. Under ``FTC_STRICT_MATH=1`` the two are the same bits (checked
    on every built-in scenario by ``bench/identical.py --strict-math``)."""
    rng = np.random.default_rng(3)
    x0 = 0.3 * rng.normal(size=(n_lanes, N_STATES))
    vehicles = [VehicleParams(mass=PAPER_VEHICLE.mass * (1 + 0.1 * j),
                              Ix=PAPER_VEHICLE.Ix * (1 + 0.05 * j)) for j in range(n_lanes)]
    veh = np.array([v.pack() for v in vehicles])
    u = np.column_stack([veh[:, 0] * 9.81 * (1 + 0.02 * rng.normal(size=n_lanes)),
                         0.01 * rng.normal(size=(n_lanes, 3))])
    d0, dh, de = (0.2 * rng.normal(size=(n_lanes, 6)) for _ in range(3))
    dt = 1e-3 * (1 + np.arange(n_lanes))
    got = _block_steps(x0, u, dh, de, d0, veh, dt, n_lanes, 200)
    x = x0.copy()
    for _ in range(200):
        k1 = rhs(x, u, d0, vehicles)
        k2 = rhs(x + 0.5 * dt[:, None] * k1, u, dh, vehicles)
        k3 = rhs(x + 0.5 * dt[:, None] * k2, u, dh, vehicles)
        k4 = rhs(x + dt[:, None] * k3, u, de, vehicles)
        x = x + dt[:, None] / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    assert np.abs(got - x).max() <= 1e-13 * np.abs(x).max()


def test_a_lane_gets_the_same_bits_whatever_angles_its_neighbours_have():
    """The block takes an angle's sines and cosines without the reduction by pi/2 when every
    lane's value is below pi/4, else reduces that angle of every lane: a lane's bits must not
    depend on which (``fastmath.sincos_unreduced`` gives ``sincos``' bits there). Eight lanes,
    one with a yaw past pi/4 and one with a roll and pitch past it, against each lane alone,
    and against the lanes all below pi/4 without those two."""
    rng = np.random.default_rng(8)
    x0 = 0.05 * rng.normal(size=(LANES, N_STATES))
    x0[2, STATE_INDEX["yaw"]] = 2.0
    x0[5, STATE_INDEX["roll"]], x0[5, STATE_INDEX["pitch"]] = -0.9, 1.2
    veh = np.array([PAPER_VEHICLE.pack()] * LANES)
    u = np.column_stack([veh[:, 0] * 9.81 * np.ones(LANES), 0.01 * rng.normal(size=(LANES, 3))])
    d0, dh, de = (0.2 * rng.normal(size=(LANES, 6)) for _ in range(3))
    dt = np.full(LANES, 1e-3)
    together = _block_steps(x0, u, dh, de, d0, veh, dt, LANES, 50)
    for j in range(LANES):
        alone = _block_steps(x0[j:j + 1], u[j:j + 1], dh[j:j + 1], de[j:j + 1], d0[j:j + 1],
                             veh[j:j + 1], dt[j:j + 1], 1, 50)
        assert together[j].tobytes() == alone[0].tobytes(), j
    small = [j for j in range(LANES) if j not in (2, 5)]
    rest = _block_steps(x0[small], u[small], dh[small], de[small], d0[small], veh[small],
                        dt[small], len(small), 50)
    assert together[small].tobytes() == rest.tobytes()


@njit
def _full_block_step(w):
    """The block's step of every lane (``rk4_block`` for more than half of them)."""
    _rk4(w, LANES)


def test_the_block_is_vector_code():
    """Every arithmetic operation and every load and store of the block's RK4 step of all its
    lanes is on vectors of lanes (LLVM vectorised each loop over the lanes): the loops' form
    keeps it so (``ftcanalysis.model.block.rk4_block``'s docstring). With a run-time lane
    count, or a loop LLVM unrolled before vectorising, this IR had scalar ``double``
    operations (96 scalar copies, 32 divisions, a final update of 384 scalar additions), and
    the block took about twice as long (``bench/plant_lanes.py``). (The step of half the lanes,
    for a batch's last runs, has loops of four that LLVM unrolls, some of it scalar; a single
    run's step of one lane is scalar code.)"""
    w = np.zeros(_ROWS * LANES)
    for j in range(LANES):
        clear_lane(w, j)
    _full_block_step(w)
    ir = _full_block_step.inspect_llvm(_full_block_step.signatures[0])
    vector = {op: len(re.findall(rf"= {op} <\d+ x double>", ir)) for op in ("fadd", "fmul")}
    assert min(vector.values()) > 100, vector
    # (the stage's weight, a scalar of a constant table indexed by the stage, is loaded once
    # and broadcast)
    scalar = [line for line in ir.splitlines() if re.search(
        r"= (?:fadd|fsub|fmul|fdiv) double |store double |load double, ptr (?!%switch\.gep)", line)
        and not line.lstrip().startswith("%switch.load")]
    assert scalar == [], f"{len(scalar)} scalar operations, e.g. {scalar[:3]}"
