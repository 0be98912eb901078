"""Faults, disturbances, trajectories, allocation and switching against closed forms."""

import subprocess
import sys

import numpy as np
import pytest

from ftcanalysis.controllers.allocation import allocate
from ftcanalysis.controllers.smc import switch
from ftcanalysis.disturbances import NOISE_TERMS, Disturbance, evaluate, terms
from ftcanalysis.faults import FaultSpec, apply_fault
from ftcanalysis.params import PAPER_VEHICLE
from ftcanalysis.trajectory import TrajectorySpec, reference


def test_fault_model_before_and_after_onset():
    spec = FaultSpec(rho=(0.8, 0.7, 0.75, 0.65), bias=(0.5, 0.3, 0.4, 0.2),
                     active=(True, False, True, True), onset=2.0)
    fp = spec.pack(PAPER_VEHICLE)
    U = np.array([12.0, 0.1, -0.2, 0.05])
    u = np.empty(4)
    apply_fault(1.999, U, fp, u)
    np.testing.assert_array_equal(u, U)
    apply_fault(2.0, U, fp, u)
    # u_i = rho_i U_i + alpha_i f_i (paper), alpha_2 = 0
    np.testing.assert_allclose(u, [0.8 * 12 + 0.5, 0.7 * 0.1, 0.75 * -0.2 + 0.4,
                                   0.65 * 0.05 + 0.2], rtol=1e-15)


def test_bias_as_acceleration_is_scaled_by_mass_and_inertia():
    spec = FaultSpec(bias=(0.5, 0.3, 0.4, 0.2), bias_units="acceleration")
    p = PAPER_VEHICLE
    np.testing.assert_allclose(spec.bias_input(p), [0.5 * p.mass, 0.3 * p.Ix, 0.4 * p.Iy,
                                                    0.2 * p.Iz])


def test_deterministic_disturbances_closed_form():
    dists = [Disturbance("x", "sine", 0.1, omega=0.5),
             Disturbance("y", "cosine", 0.15, omega=0.3),
             Disturbance("z", "constant", -0.4),
             Disturbance("roll", "step", 0.2, start=3.0)]
    table = terms(dists)
    d = np.empty(6)
    for t in (0.0, 1.3, 2.999, 3.0, 17.5):
        evaluate(t, table, d)
        want = [0.1 * np.sin(0.5 * t), 0.15 * np.cos(0.3 * t), -0.4,
                0.2 if t >= 3.0 else 0.0, 0.0, 0.0]
        np.testing.assert_allclose(d, want, atol=1e-15)


def test_noise_is_seeded_band_limited_with_the_requested_rms():
    dist = [Disturbance("z", "noise", 0.3, band=4.0)]
    a, b, c = terms(dist, seed=7), terms(dist, seed=7), terms(dist, seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert len(a) == NOISE_TERMS and np.all((a[:, 2] > 0) & (a[:, 2] <= 4.0))
    t = np.arange(0, 2000, 0.05)
    d = np.empty(6)
    samples = []
    for tk in t:
        evaluate(tk, a, d)
        samples.append(d[2])
    # RMS of a sum of K sines of amplitude A sqrt(2/K) is A over a long window (2 % here)
    assert np.sqrt(np.mean(np.square(samples))) == pytest.approx(0.3, rel=0.02)


@pytest.mark.parametrize("spec", [TrajectorySpec(),
                                  TrajectorySpec(radius=2.0, period=7.0, climb_rate=-0.3,
                                                 climb_tau=0.5)])
def test_helix_derivatives_match_finite_differences(spec):
    tp = spec.pack()
    out = np.empty(12)
    h = 1e-5
    for t in (0.0 + 2 * h, 0.7, 5.0, 13.3):
        pos = []
        for tt in (t - h, t, t + h):
            reference(tt, tp, out)
            pos.append(out[:3].copy())
        reference(t, tp, out)
        np.testing.assert_allclose(out[3:6], (pos[2] - pos[0]) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(out[6:9], (pos[2] - 2 * pos[1] + pos[0]) / h ** 2, atol=1e-4)
    reference(0.0, tp, out)
    np.testing.assert_allclose(out[:3], 0.0, atol=1e-15)   # starts at the origin


def test_hover_reference_is_constant():
    tp = TrajectorySpec(kind="hover", position=(1.0, -2.0, 3.0), yaw=0.4).pack()
    out = np.empty(12)
    reference(12.0, tp, out)
    np.testing.assert_array_equal(out, [1, -2, 3, 0, 0, 0, 0, 0, 0, 0.4, 0, 0])


def test_allocation_reproduces_the_virtual_accelerations():
    """Substituting thrust and angles into the paper's translational equations gives U."""
    rng = np.random.default_rng(3)
    m = PAPER_VEHICLE.mass
    for _ in range(200):
        ux, uy = rng.normal(0, 3, 2)
        uz = rng.uniform(2, 15)
        psi = rng.uniform(-np.pi, np.pi)
        thrust, phi, th = allocate(ux, uy, uz, psi, m)
        a = thrust / m
        got = [a * (np.cos(phi) * np.sin(th) * np.cos(psi) + np.sin(phi) * np.sin(psi)),
               a * (np.cos(phi) * np.sin(th) * np.sin(psi) - np.sin(phi) * np.cos(psi)),
               a * np.cos(phi) * np.cos(th)]
        np.testing.assert_allclose(got, [ux, uy, uz], atol=1e-12)


def test_switching_functions():
    assert [switch(s, 0, 0.1) for s in (-2.0, 0.0, 0.03)] == [-1.0, 0.0, 1.0]
    assert [switch(s, 1, 0.1) for s in (-2.0, 0.05, 0.3)] == [-1.0, pytest.approx(0.5), 1.0]
    assert switch(0.05, 2, 0.1) == pytest.approx(np.tanh(0.5), rel=1e-15)


_CALL_EVERY_HELPER = r"""
import importlib, pkgutil, sys
import ftcanalysis
from numba.core.dispatcher import Dispatcher
called = 0
for info in pkgutil.walk_packages(ftcanalysis.__path__, "ftcanalysis."):
    if info.name.endswith(("__main__", "_docs")):
        continue
    module = importlib.import_module(info.name)
    for name, obj in sorted(vars(module).items()):
        if isinstance(obj, Dispatcher) and obj.targetoptions.get("no_cpython_wrapper"):
            try:
                obj()
            except TypeError as exc:
                assert "compiled for compiled callers only" in str(exc), (name, exc)
                called += 1
print(called)
"""


def test_helpers_without_a_python_wrapper_say_so_when_python_calls_them():
    """``njit(internal=True)`` helpers have no CPython wrapper (less compilation); numba's call
    of one from Python crashed the interpreter (``components.drift_terms``, exported for
    plugin authors, among them). Each must raise a TypeError that says how to call it; run in
    a subprocess, so that a crash fails this test instead of ending the suite."""
    p = subprocess.run([sys.executable, "-c", _CALL_EVERY_HELPER], capture_output=True,
                       text=True)
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])
    assert int(p.stdout.split()[-1]) >= 15, p.stdout
