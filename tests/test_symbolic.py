"""Symbolic layer: the derivation, the Lyapunov identities, the observer checks, ``ftc check``."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import quad, solve_ivp

from ftcanalysis.analysis import lyapunov as ly
from ftcanalysis.analysis.cached import check
from ftcanalysis.model import symbolic
from ftcanalysis.model.dynamics import rhs
from ftcanalysis.params import (
    PAPER_ATTITUDE_OBSERVER,
    ObserverGains,
    SMCAttitudeGains,
    VehicleParams,
)
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import simulate

ROOT = Path(__file__).resolve().parents[1]


def test_newton_euler_derivation_equals_the_paper():
    assert symbolic.difference() == (0,) * 6


def test_generated_rhs_matches_the_numeric_model():
    rng = np.random.default_rng(5)
    n = 200
    x = rng.uniform(-1.3, 1.3, (n, 12))
    u = rng.uniform(-20, 20, (n, 4))
    d = rng.normal(0, 1, (n, 6))
    p = VehicleParams(mass=0.9, Ix=0.02, Iy=0.011, Iz=0.05, K4=0.01)
    a = symbolic.numeric_rhs()(x, u, d, p)
    b = rhs(x, u, d, vehicle=p)
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_position_loop_reduces_to_the_exponential_reaching_identity():
    P = ly.position_loop()
    s, Dt, eps, eta = P["s"], P["Dtilde"], P["eps"], P["eta"]
    assert sp.simplify(P["s_dot"] - (-eps * sp.sign(s) - eta * s - Dt)) == 0
    # V' = -eps|s| - eta s^2 - s D~ (paper's e = q_d - q; + s D~ with D~ = Dhat - D)
    assert sp.simplify(P["V_dot"] - (-eps * sp.Abs(s) - eta * s ** 2 - s * Dt)) == 0


def test_attitude_loop_v_dot_m_and_fixed_time_bound():
    A = ly.attitude_loop()
    s, Dt = A["s"], A["Dtilde"]
    k1, k2, al, be = A["k1"], A["k2"], A["alpha"], A["beta"]
    want = -k1 * sp.Abs(s) ** (al + 1) - k2 * sp.Abs(s) ** (be + 1) - s * Dt
    assert sp.simplify(A["V_dot"] - want) == 0
    assert sp.simplify(A["reaching_time"] - (1 / (k1 * (al - 1)) + 1 / (k2 * (1 - be)))) == 0
    paper = {k1: 1.0, k2: 0.8, al: 1.5, be: 0.5}
    # hand: r* = (0.8 * 0.5 / (1 * 0.5))^(1/1) = 0.8, M = 2 (0.8^0.5 + 0.8 * 0.8^-0.5)
    assert float(A["r_star"].subs(paper)) == pytest.approx(0.8, rel=1e-14)
    assert float(A["M"].subs(paper)) == pytest.approx(4 * np.sqrt(0.8), rel=1e-14)
    assert float(A["reaching_time"].subs(paper)) == pytest.approx(4.5, rel=1e-14)
    rng = np.random.default_rng(0)
    for _ in range(20):   # M is the minimum of h(r) = -2 V'/s^2 over r > 0
        vals = {k1: rng.uniform(0.1, 5), k2: rng.uniform(0.1, 5), al: rng.uniform(1.1, 3),
                be: rng.uniform(0.1, 0.9)}
        h = sp.lambdify(A["r"], A["h"].subs(vals))
        r = np.logspace(-6, 6, 200001)
        assert float(A["M"].subs(vals)) == pytest.approx(h(r).min(), rel=1e-6)
        assert float(A["dh_dr"].subs(vals).subs(A["r"], A["r_star"].subs(vals))) == \
            pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("s0", [0.05, 1.0, 30.0, 1e4])
def test_reaching_law_reaches_zero_within_the_fixed_time_bound(s0):
    g = SMCAttitudeGains()
    f = lambda t, s: [-(g.k1 * abs(s[0]) ** g.alpha + g.k2 * abs(s[0]) ** g.beta)  # noqa: E731
                      * np.sign(s[0])]
    hit = lambda t, s: s[0] - 1e-9  # noqa: E731
    hit.terminal = True
    sol = solve_ivp(f, (0, 10), [s0], events=hit, rtol=1e-10, atol=1e-12)
    assert sol.t_events[0].size == 1 and sol.t_events[0][0] < 4.5


def test_observer_polynomial_routh_and_printed_sign():
    L = ly.observer_linearisation()
    R, a1, a2, w1, w2 = L["symbols"]
    lam = L["lam"]
    assert sp.expand(L["stable_poly"] - (lam ** 2 + R * a2 * w2 * lam + R * a1 * w1)) == 0
    assert L["printed_unstable"]                    # -R a2 w2 < 0 for every positive gain
    assert sp.simplify(L["trace"] - L["sigma"] * R * a2 * w2) == 0
    doc = check(load_scenario("paper-nominal"), use_cache=False)
    poles = doc["observer"]["position"]["poles"], doc["observer"]["attitude"]["poles"]
    np.testing.assert_allclose([p[0] for p in poles[0]], [-1.0557, -18.944], atol=1e-3)
    np.testing.assert_allclose([p[0] for p in poles[1]], [-1.0233, -43.977], atol=1e-3)
    assert doc["observer"]["printed_sign_stable"] is False


@pytest.mark.parametrize("gains", [ObserverGains(), PAPER_ATTITUDE_OBSERVER,
                                   ObserverGains(R=5, a1=2.0, a2=1.0, w1=1, w2=3),
                                   ObserverGains(R=5, a1=1.0, a2=2.0, w1=1, w2=3)])
def test_reach_time_closed_form_and_inverse(gains):
    """T(D) = integral of 1 / (R^2 (a1 - a2 tanh(w2 x / R))) from 0 to D, by quadrature."""
    for D in (0.1, 1.0, 7.0):
        limit = np.inf if gains.a1 >= gains.a2 else gains.R / gains.w2 * np.arctanh(
            gains.a1 / gains.a2)
        if D >= limit:
            assert ly.reach_time(D, gains) == np.inf
            continue
        want, _ = quad(lambda x: 1 / (gains.R ** 2 * (gains.a1 - gains.a2 * np.tanh(
            gains.w2 * x / gains.R))), 0, D)
        assert ly.reach_time(D, gains) == pytest.approx(want, rel=1e-9)
        if np.isclose(gains.a1, gains.a2):
            E = ly.reach_time_expr()
            R, a1, w2 = E["symbols"]
            sym = float(E["T"].subs({R: gains.R, a1: gains.a1, w2: gains.w2, E["D"]: D}))
            assert sym == pytest.approx(want, rel=1e-9)
    rng = ly.reachable_range(40.0, gains)
    if gains.a1 < gains.a2:   # T grows only logarithmically near the asymptote
        assert rng == pytest.approx(limit, rel=1e-9)
    else:
        assert ly.reach_time(rng, gains) == pytest.approx(40.0, rel=1e-9)


def test_attitude_range_for_the_paper_gains():
    # DESIGN.md reading 3: 0.3 N*m / 0.0091 kg m^2 / 0.7 = 47.1 rad/s^2 needed; in 40 s
    # ((exp(2Y) - 1) / 4 + Y / 2) / 45 = 40 gives Y = 4.44, D = 6 Y = 26.6 rad/s^2
    assert ly.reachable_range(40.0, PAPER_ATTITUDE_OBSERVER) == pytest.approx(26.64, abs=0.01)
    doc = check(load_scenario("paper-fault"), use_cache=False)
    assert doc["required"]["constant"]["roll"] == pytest.approx(0.3 / 0.0091 / 0.7, rel=1e-12)
    failed = {c["id"] for c in doc["conditions"] if not c["holds"]}
    assert {"observer.roll.range", "observer.pitch.range"} <= failed
    assert "observer.yaw.range" not in failed and "observer.z.range" not in failed


def test_v_dot_formula_along_a_simulated_flight():
    """V' from the symbolic formula with the trace's s and D~ = D - Dhat against the forward
    difference of s^2/2, where s keeps its sign and |V'| > 0.1, in the reaching phase of a
    hover that meets constant disturbances (x: 2 m/s^2, pitch: 4 rad/s^2) from t = 0. The
    difference is the O(dt) error of the finite difference: it halves with dt (measured: 0.033
    and 0.20 at dt = 1 ms for x and pitch, half of that at 0.5 ms)."""
    P, A = ly.position_loop(), ly.attitude_loop()
    hover = ["trajectory.kind='hover'", "trajectory.position=[0.0, 0.0, 0.0]", "duration=3.0",
             "disturbances=[{channel='x', kind='constant', amplitude=2.0}, "
             "{channel='pitch', kind='constant', amplitude=4.0}]"]
    worst = {}
    for dt in (0.001, 0.0005):
        s = load_scenario("paper-nominal", hover + [f"dt={dt}"])
        tr = simulate(s, "ndo-smc", traces=True, trace_every=1).trace(0)
        g = s.controllers["ndo-smc"]
        for ch, loop in (("x", P), ("pitch", A)):
            S, Dt = tr[f"s_{ch}"], tr[f"D_{ch}"] - tr[f"Dhat_{ch}"]
            if loop is P:
                subs = {P["eps"]: g.position.eps, P["eta"]: g.position.eta}
            else:
                subs = {A["k1"]: g.attitude.k1, A["k2"]: g.attitude.k2,
                        A["alpha"]: g.attitude.alpha, A["beta"]: g.attitude.beta}
            vdot = sp.lambdify((loop["s"], loop["Dtilde"]), loop["V_dot"].subs(subs))(S, Dt)
            num = (S[1:] ** 2 - S[:-1] ** 2) / (2 * dt)
            ok = (np.sign(S[1:]) == np.sign(S[:-1])) & (np.abs(vdot[:-1]) > 0.1)
            assert ok.sum() > 0.5 * len(S)
            worst[ch, dt] = np.max(np.abs(num[ok] - vdot[:-1][ok]) / np.abs(vdot[:-1][ok]))
    for ch in ("x", "pitch"):
        assert worst[ch, 0.001] < 0.25
        assert worst[ch, 0.0005] / worst[ch, 0.001] == pytest.approx(0.5, abs=0.15)


def test_reachable_range_against_simulation():
    """A constant yaw disturbance inside the range is estimated in time, one far outside is not;
    the simulated estimate never exceeds the bound curve reachable_range(t)."""
    hover = ["trajectory.kind='hover'", "trajectory.position=[0.0, 0.0, 0.0]"]
    gains = PAPER_ATTITUDE_OBSERVER
    inside, outside = 10.0, 60.0
    assert ly.reach_time(inside, gains) < 0.2 and ly.reach_time(outside, gains) > 1e5
    for D, duration in ((inside, 10.0), (outside, 40.0)):
        s = load_scenario("paper-nominal", hover + [
            f"duration={duration}",
            f"disturbances=[{{channel='yaw', kind='constant', amplitude={D}}}]"])
        tr = simulate(s, "ndo-smc", traces=True, trace_every=10).trace(0)
        t, dhat = tr["t"], tr["Dhat_yaw"]
        bound = np.array([ly.reachable_range(tk, gains) if tk > 0 else 0.0 for tk in t[::20]])
        assert np.all(dhat[::20] <= bound * 1.01 + 1e-9)
        if D == inside:
            assert dhat[-1] == pytest.approx(D, rel=1e-3)
        else:
            assert dhat[-1] < ly.reachable_range(duration, gains) < 0.5 * D


def _check_cli(*args):
    return subprocess.run([sys.executable, str(ROOT / "cli.py"), "check", *args],
                          capture_output=True, text=True, cwd=ROOT)


def test_ftc_check_exit_codes_and_json():
    ok = _check_cli("--scenario", "paper-nominal", "--json")
    assert ok.returncode == 0, ok.stderr
    doc = json.loads(ok.stdout)
    assert all(c["holds"] for c in doc["conditions"])
    for c in doc["conditions"]:
        assert {"id", "holds", "expression", "detail", "latex", "mathml"} <= set(c)
    for loop in ("position", "attitude"):
        assert {"poles", "stable", "rate_bound", "reachable_range"} <= set(doc["observer"][loop])
    assert doc["observer"]["printed_sign_stable"] is False
    assert doc["attitude_smc"]["M"] == pytest.approx(3.5777, abs=1e-4)
    assert doc["attitude_smc"]["reaching_time_bound_s"] == pytest.approx(4.5)
    assert set(doc["position_smc"]["eps_required"]) == {"x", "y", "z"}
    bad = _check_cli("--scenario", "paper-fault")
    assert bad.returncode == 1 and "FAILS" in bad.stdout and "observer.roll.range" in bad.stdout
    printed = _check_cli("--scenario", "paper-nominal", "--set",
                         "controllers.ndo-smc.observer.sign=printed")
    assert printed.returncode == 1 and "[FAILS] observer.attitude.hurwitz" in printed.stdout
    usage = _check_cli("--scenario", "paper-nominal", "--set", "controllers.ndo-smc.R=1")
    assert usage.returncode == 2 and usage.stderr.count("\n") == 1


def test_cached_check_equals_a_fresh_one():
    s = load_scenario("paper-fault-accel")
    assert check(s) == check(s, use_cache=False) == check(s)


def test_eps_required_from_the_observer_analysis_by_hand():
    """paper-fault, x: d1 = 0.1 sin(0.5 t) through a thrust of effectiveness 0.8 needs
    D = 0.1 / 0.8 sin(0.5 t) (the 0.5 N bias cancels in the ratio of actual to commanded thrust
    at hover); the observer leaves |1 - G(0.5 j)|, G = 20 / (s^2 + 20 s + 20), of it."""
    doc = check(load_scenario("paper-fault"), use_cache=False)
    s = 0.5j
    residual = abs(1 - 20 / (s * s + 20 * s + 20))
    assert doc["position_smc"]["eps_required"]["x"] == pytest.approx(0.1 / 0.8 * residual,
                                                                    rel=1e-12)
    # z: hover thrust U1 = m (g - f1 / m) / rho1, so D_z = g - (g - f1 / m) / rho1
    assert doc["required"]["constant"]["z"] == pytest.approx(9.8 - (9.8 - 0.5 / 1.2) / 0.8,
                                                             rel=1e-12)
