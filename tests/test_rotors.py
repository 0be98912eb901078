"""Rotors, mixer, limits, motor lag and rotor faults against closed forms."""

import math

import numba
import numpy as np
import pytest
from conftest import one_error_line

from ftcanalysis.analysis.rotors import hover_trim
from ftcanalysis.cli import main
from ftcanalysis.faults import rotor_chain
from ftcanalysis.model.rotors import mix, mixer, unmix
from ftcanalysis.params import RotorSpec, VehicleParams
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import simulate

X_ROTORS = ['vehicle.rotors.layout="x"']


@pytest.mark.parametrize("layout", ["x", "plus"])
def test_the_mixer_and_its_inverse_are_the_identity(layout):
    v = VehicleParams(rotors=RotorSpec(layout=layout, arm=0.3, yaw_coefficient=0.02))
    M = mixer(v.rotors)
    veh = v.pack()
    rng = np.random.default_rng(1)
    for _ in range(20):
        U = rng.normal(size=4) * np.array([10.0, 0.3, 0.3, 0.05])
        T, back = np.empty(4), np.empty(4)
        unmix(U, veh, T)
        mix(T, veh, back)
        assert np.allclose(back, U, rtol=0, atol=1e-12)
        assert np.allclose(T, np.linalg.solve(M, U), rtol=0, atol=1e-12)
        assert np.allclose(M @ T, U, rtol=0, atol=1e-12)


def test_the_x_mixer_by_hand():
    """Rotor 1 front-left at (a, a) with a = arm / sqrt 2 gives +a T roll and -a T pitch
    moment (r x F with z up) and +c T yaw."""
    M = mixer(RotorSpec(layout="x", arm=math.sqrt(2.0), yaw_coefficient=0.5))
    assert M[:, 0] == pytest.approx([1.0, 1.0, -1.0, 0.5])
    assert M[:, 2] == pytest.approx([1.0, -1.0, 1.0, 0.5])


@numba.njit
def _chain(U, veh, fp, beta, n, dt):
    Tc, Tr, Ud = np.zeros(4), np.zeros(4), np.zeros(4)
    out = np.zeros((n, 4))
    sat = np.zeros(n, dtype=np.int64)
    for k in range(n):
        sat[k] = rotor_chain(k * dt, U, veh, fp, beta, False, Tc, Tr, Ud)
        out[k] = Tr
    return out, sat


def test_limits_and_motor_lag_follow_the_closed_form():
    """From 0 N toward a constant command, ``T_k = T (1 - exp(-(k + 1) dt / tau))`` at the
    steps (the exact step of a first-order lag); a command above ``thrust_max`` or below 0
    saturates there and is flagged."""
    tau, dt, tmax = 0.05, 0.001, 6.0
    v = VehicleParams(rotors=RotorSpec(layout="x", thrust_max=tmax, time_constant=tau))
    s = load_scenario("paper-nominal", X_ROTORS)
    fp = s.faults.pack(s.vehicle)
    M = mixer(v.rotors)
    wanted = np.array([3.0, 9.0, 3.0, -1.0])                 # rotors 2 and 4 saturate
    out, sat = _chain(M @ wanted, v.pack(), fp, -math.expm1(-dt / tau), 400, dt)
    k = np.arange(400) + 1
    target = np.clip(wanted, 0.0, tmax)
    expect = target[None, :] * (1.0 - np.exp(-k * dt / tau))[:, None]
    assert np.allclose(out, expect, rtol=0, atol=1e-12)
    assert set(sat.tolist()) == {0b1010}


def test_rotor_fault_profiles():
    """Loss to 0.5 ramped over 1 s from 2 s; rotor 3 intermittently off (0.25 of each 0.4 s)."""
    s = load_scenario("paper-nominal", X_ROTORS + [
        'faults.rotor=[{rotor = 1, kind = "loss", effectiveness = 0.5, profile = "ramp", '
        'onset = 2.0, duration = 1.0}, {rotor = 3, kind = "off", profile = "intermittent", '
        'onset = 1.0, period = 0.4, duty = 0.25}]'])
    fp, veh = s.faults.pack(s.vehicle), s.vehicle.pack()
    M = mixer(s.vehicle.rotors)
    U = M @ np.full(4, 3.0)
    for t, t1, t3 in ((1.0, 3.0, 0.0), (1.05, 3.0, 0.0), (1.15, 3.0, 3.0), (2.5, 2.25, 3.0),
                      (3.55, 1.5, 3.0), (3.41, 1.5, 0.0)):
        Tc, Tr, Ud = np.zeros(4), np.zeros(4), np.zeros(4)
        _one(t, U, veh, fp, Tc, Tr, Ud)
        assert Tr[0] == pytest.approx(t1, abs=1e-12) and Tr[2] == pytest.approx(t3, abs=1e-12), t


@numba.njit
def _one(t, U, veh, fp, Tc, Tr, Ud):
    rotor_chain(t, U, veh, fp, 1.0, True, Tc, Tr, Ud)


def test_an_unlimited_instant_rotor_chain_flies_like_the_virtual_inputs():
    """x rotors far from their limits, no lag, no rotor fault: the mixer's round trip only
    (relative 1e-9 of the virtual run's numbers)."""
    runs = simulate([load_scenario("paper-fault-accel"),
                     load_scenario("paper-fault-accel", X_ROTORS + [
                         "vehicle.rotors.thrust_max=1000", "vehicle.rotors.arm=1.0"])], "pid")
    for name in ("rmse_x", "rmse_z", "rmse_roll", "control_effort_u1"):
        assert runs.metrics[name][1] == pytest.approx(runs.metrics[name][0], rel=1e-9)
    assert np.isnan(runs.metrics["rotor_thrust_peak_1"][0])
    assert runs.metrics["rotor_saturated_fraction_1"][1] == 0.0


def test_hover_with_rotor_1_at_70_percent():
    """In steady state each rotor delivers m g / 4 and rotor 1 is commanded m g / (4 * 0.7),
    as ``ftc check``'s hover trim says (PID's integral action removes the offset)."""
    s = load_scenario("rotor-out", ['faults.rotor=[{rotor = 1, kind = "loss", '
                                    'effectiveness = 0.7, onset = 5.0}]', "duration=30"])
    r = simulate(s, "pid", traces=True, trace_every=10)
    assert r.status[0] == "ok"
    tr = r.trace(0)
    late = tr["t"] > 25.0
    share = s.vehicle.mass * s.vehicle.g / 4
    for i in range(1, 5):
        assert np.mean(tr[f"T{i}"][late]) == pytest.approx(share, rel=2e-3)
    assert np.mean(tr["T1_cmd"][late]) == pytest.approx(share / 0.7, rel=2e-3)
    trim = hover_trim(s)
    assert trim["feasible"] and trim["commanded"][0] == pytest.approx(share / 0.7, rel=1e-12)


def test_rotor_out_cannot_hold_yaw(capsys):
    """x layout, rotor 1 off: rotors 2 and 4 at m g / 2, rotor 3 at 0 give the thrust and zero
    roll and pitch moments, and a yaw moment of -2 c m g / 2 (by hand)."""
    assert main(["check", "--scenario", "rotor-out", "--json"]) == 1
    import json

    doc = json.loads(capsys.readouterr().out)
    failed = {c["id"]: c for c in doc["conditions"] if not c["holds"]}
    assert "rotors.yaw" in failed and "cannot hold its yaw" in failed["rotors.yaw"]["detail"]
    s = load_scenario("rotor-out")
    c, mg = s.vehicle.rotors.yaw_coefficient, s.vehicle.mass * s.vehicle.g
    assert doc["rotors"]["yaw_moment"] == pytest.approx(-c * mg, rel=1e-12)
    assert doc["rotors"]["lost"] == [1]
    assert main(["check", "--scenario", "rotor-loss"]) in (0, 1)
    out = capsys.readouterr().out
    assert "[holds] rotors.hover_trim" in out


@pytest.mark.parametrize("override, message", [
    ('faults.rotor=[{rotor = 5}]', "faults.rotor[0].rotor: must be within [1, 4] (got 5)"),
    ("vehicle.rotors.time_constant=-0.1", "vehicle.rotors.time_constant: must be >= 0"),
    ("vehicle.rotors.thrust_max=2.0", "vehicle.rotors.thrust_max: four rotors of 2 N cannot "
                                      "lift m g = 11.76 N"),
    ('vehicle.rotors.layout="h"', "vehicle.rotors.layout: must be one of none, x, plus"),
])
def test_bad_rotor_values_exit_2_naming_the_key(override, message, capsys):
    line = one_error_line(capsys, ["simulate", "--scenario", "rotor-loss", "--controller", "pid",
                                   "--set", override])
    assert message in line, line


def test_rotor_faults_need_rotors(capsys):
    assert main(["simulate", "--scenario", "paper-nominal", "--controller", "pid", "--set",
                 'faults.rotor=[{rotor = 1, kind = "off"}]']) == 2
    assert "faults.rotor: needs vehicle.rotors (layout x or plus)" in capsys.readouterr().err


@pytest.mark.parametrize("layout, expect", [("x", [0.925] * 4),
                                            ("plus", [0.925, 1.0, 0.85, 0.925])])
def test_rotor_effectiveness_seen_by_each_virtual_input(layout, expect, capsys):
    """Rotor 1 at 0.7: the diagonal of M diag(e) M^-1 is (0.7 + 3) / 4 for every input of the x
    layout; in the plus layout roll does not use rotor 1 and pitch uses rotors 1 and 3,
    (0.7 + 1) / 2. ``ftc linear`` takes it as each loop's rho at the faults."""
    from ftcanalysis.analysis.rotors import channel_effectiveness

    override = [f'vehicle.rotors.layout="{layout}"']
    s = load_scenario("rotor-loss", override)
    assert channel_effectiveness(s) == pytest.approx(expect, abs=1e-12)
    assert main(["linear", "--scenario", "rotor-loss", "--set", override[0], "--json"]) == 0
    import json

    loops = json.loads(capsys.readouterr().out)["loops"]
    assert loops["roll"]["pid"]["at_faults"]["rho"] == pytest.approx(expect[1], abs=1e-12)
    assert loops["pitch"]["pid"]["at_faults"]["rho"] == pytest.approx(expect[2], abs=1e-12)
