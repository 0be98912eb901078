"""Linear analysis against hand calculations, SymPy and the nonlinear simulator."""

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.optimize import brentq

from ftcanalysis.analysis import linear as la
from ftcanalysis.analysis.cached import linear_numbers
from ftcanalysis.model import symbolic
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import simulate

ROOT = Path(__file__).resolve().parents[1]
HOVER = ["trajectory.kind='hover'", "trajectory.position=[0.0, 0.0, 0.0]"]


@pytest.fixture(scope="module")
def nominal():
    return load_scenario("paper-nominal")


@pytest.fixture(scope="module")
def analysis(nominal):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return la.linear_analysis(nominal)


def test_linearize_matches_the_sympy_jacobian(nominal):
    lin = la.linearize_hover(nominal.vehicle)
    S = symbolic.symbols()
    states = list(S["pos"]) + list(S["ang"]) + list(S["vel"]) + list(S["rates"])
    inputs = list(S["u"]) + list(S["d"])
    f = sp.Matrix(list(S["vel"]) + list(S["rates"]) + list(symbolic.derive()))
    v = nominal.vehicle
    at = {**{x: 0 for x in states}, S["u"][0]: v.mass * v.g, **{u: 0 for u in inputs[1:]},
          S["m"]: v.mass, S["g"]: v.g, S["I"][0]: v.Ix, S["I"][1]: v.Iy, S["I"][2]: v.Iz,
          **{k: getattr(v, f"K{i + 1}") for i, k in enumerate(S["K"])}}
    A = np.array(f.jacobian(states).subs(at), dtype=float)
    B = np.array(f.jacobian(inputs).subs(at), dtype=float)
    # python-control's linearize uses forward differences (step 1e-6): error ~ 1e-6 * g
    np.testing.assert_allclose(lin.A, A, atol=2e-5)
    np.testing.assert_allclose(lin.B, B, atol=2e-5)


def test_smc_position_linear_part_is_pd_with_poles_c_and_eta(nominal, analysis):
    g = nominal.controllers["smc"].position
    K = analysis.controllers["z"]["smc"]
    a = nominal.vehicle.K3 / nominal.vehicle.mass
    # U = a q' - Kd q' - Kp q with Kp = c eta, Kd = c + eta (the drift a is compensated)
    np.testing.assert_allclose(np.asarray(K.D), [[-g.c * g.eta, a - (g.c + g.eta)]])
    poles = np.sort(analysis.closed_loops["z"]["smc"].poles().real)
    np.testing.assert_allclose(poles, [-1.5, -1.2], atol=1e-12)


def test_observer_poles_and_bandwidth(analysis):
    obs = json.loads(json.dumps(analysis.numbers["observer"], default=float))
    np.testing.assert_allclose([p[0] for p in obs["position"]["poles"]], [-1.0557, -18.944],
                               atol=1e-3)
    np.testing.assert_allclose([p[0] for p in obs["attitude"]["poles"]], [-1.0233, -43.977],
                               atol=1e-3)
    for name, (k, c1) in {"position": (20.0, 20.0), "attitude": (45.0, 45.0)}.items():
        mag = lambda w: abs(k / ((1j * w) ** 2 + c1 * 1j * w + k))  # noqa: E731
        w3 = brentq(lambda w: mag(w) - 10 ** (-3 / 20), 1e-3, 100)   # numerical -3 dB crossing
        assert obs[name]["bandwidth_rad_s"] == pytest.approx(w3, rel=1e-6)


def test_pid_z_margins_against_a_hand_calculation(nominal, analysis):
    """L(s) = (kd s^2 + kp s + ki) / (s^2 (s + a)); closed loop with effectiveness rho:
    s^3 + (a + rho kd) s^2 + rho kp s + rho ki, stable (Routh) iff rho > (ki / kp - a) / kd."""
    g = nominal.controllers["pid"].position
    a = nominal.vehicle.K3 / nominal.vehicle.mass
    m = analysis.numbers["loops"]["z"]["pid"]
    rho = (g.ki / g.kp - a) / g.kd
    assert m["rho_min"] == pytest.approx(rho, rel=1e-6)
    assert m["gain_margin_lower"] == pytest.approx(rho, rel=1e-6)
    assert m["gain_margin"] == np.inf
    L = lambda w: (g.kd * (1j * w) ** 2 + g.kp * 1j * w + g.ki) / ((1j * w) ** 2 * (1j * w + a))  # noqa: E731,E501
    wc = brentq(lambda w: abs(L(w)) - 1, 0.1, 100)
    pm = 180 + np.degrees(np.angle(L(wc)))
    assert m["crossover_rad_s"] == pytest.approx(wc, rel=1e-6)
    assert m["phase_margin_deg"] == pytest.approx(pm, rel=1e-6)
    assert m["delay_margin_s"] == pytest.approx(np.radians(pm) / wc, rel=1e-6)


def test_margins_at_the_faults_against_a_hand_calculation():
    """paper-fault's thrust effectiveness 0.8 on the PID z loop: rho L(s) with the closed form
    of L above; gain margins divide by rho, the crossover solves rho |L(jw)| = 1. The healthy
    numbers stay beside them, unchanged."""
    s = load_scenario("paper-fault")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        doc = la.linear_analysis(s, ["pid"]).numbers["loops"]["z"]["pid"]
    healthy = la.linear_analysis(load_scenario("paper-nominal"), ["pid"]).numbers
    g = s.controllers["pid"].position
    a = s.vehicle.K3 / s.vehicle.mass
    rho = s.faults.rho[0]
    L = lambda w: rho * (g.kd * (1j * w) ** 2 + g.kp * 1j * w + g.ki) / ((1j * w) ** 2 * (1j * w + a))  # noqa: E731,E501
    wc = brentq(lambda w: abs(L(w)) - 1, 0.1, 100)
    f = doc["at_faults"]
    assert f["rho"] == 0.8
    assert f["crossover_rad_s"] == pytest.approx(wc, rel=1e-6)
    assert f["phase_margin_deg"] == pytest.approx(180 + np.degrees(np.angle(L(wc))), rel=1e-6)
    assert f["gain_margin_lower"] == pytest.approx(doc["gain_margin_lower"] / rho, rel=1e-9)
    assert f["gain_margin"] == np.inf
    for key in la.MARGIN_KEYS:
        assert doc[key] == pytest.approx(healthy["loops"]["z"]["pid"][key], rel=1e-12)
    assert healthy["loops"]["z"]["pid"]["at_faults"]["rho"] == 1.0


def test_printed_observer_sign_makes_the_ndo_loop_unstable(nominal):
    s = load_scenario("paper-nominal", ["controllers.ndo-smc.observer.sign='printed'"])
    doc = linear_numbers(s, use_cache=False)
    assert doc["observer"]["attitude"]["stable"] is False
    assert doc["loops"]["roll"]["ndo-smc"]["rho_min"] == np.inf   # unstable already at rho = 1


def test_predicted_sinusoidal_error_matches_the_simulator():
    """PID, hover, small sinusoids on z, x and roll: steady-state error amplitudes of the
    nonlinear simulation (last 30 s of 80 s) within 10 % of the linear prediction."""
    dists = ("disturbances=[{channel='z', kind='sine', amplitude=0.05, omega=0.4}, "
             "{channel='x', kind='sine', amplitude=0.05, omega=0.5}, "
             "{channel='roll', kind='sine', amplitude=0.05, omega=0.6}]")
    s = load_scenario("paper-nominal", HOVER + ["duration=80.0", dists])
    doc = linear_numbers(s, use_cache=False)
    tr = simulate(s, "pid", traces=True, trace_every=10).trace(0)
    late = tr["t"] >= 50.0
    for ch, w, err in (("z", "0.4", -tr["z"]), ("x", "0.5", -tr["x"]),
                       ("roll", "0.6", tr["roll_cmd"] - tr["roll"])):
        amp = (err[late].max() - err[late].min()) / 2
        assert amp == pytest.approx(doc["loops"][ch]["pid"]["predicted_error_amplitude"][w],
                                    rel=0.1), ch


def test_simulator_loses_stability_near_rho_min():
    """z under PID at hover (exactly linear there): stable 5 % above rho_min, unstable 5 %
    below. The integrator clamp is lifted so that the equilibrium exists at rho ~ 0.16."""
    sets = HOVER + ["controllers.pid.position.i_limit=200.0", "divergence.position_error=1e6",
                    "duration=300.0"]
    rho = linear_numbers(load_scenario("paper-nominal", sets),
                         use_cache=False)["loops"]["z"]["pid"]["rho_min"]
    runs = [load_scenario("paper-nominal", sets + [f"faults.rho[0]={rho * f}"])
            for f in (1.05, 0.95)]
    r = simulate(runs, "pid", traces=True, trace_every=100)
    above, below = r.trace(0), r.trace(1)
    early = (above["t"] >= 50) & (above["t"] < 100)
    assert r.status[0] == "ok"
    assert np.abs(above["z"][-500:]).max() < 0.5 * np.abs(above["z"][early]).max()
    grow = np.abs(below["z"])
    assert r.status[1] != "ok" or grow[-500:].max() > 2 * grow[early].max()


def test_cascade_rho_min_against_the_simulator():
    """y under PID through a roll actuator of effectiveness rho: 5 % above the cascade's
    rho_min a 0.3 m step settles, 5 % below it does not (it grows to a limit cycle)."""
    base = load_scenario("paper-nominal")
    rho = la.cascade_rho_min("y", "pid", base)
    assert 0.1 < rho < 0.4
    step = ["trajectory.kind='hover'", "trajectory.position=[0.0, 0.3, 0.0]", "duration=60.0"]
    runs = [load_scenario("paper-nominal", step + [f"faults.rho[1]={rho * f}"])
            for f in (1.05, 0.95)]
    r = simulate(runs, "pid", traces=True, trace_every=100)
    above, below = (np.abs(r.trace(i)["y"] - 0.3) for i in (0, 1))
    t = r.trace(0)["t"]
    early, late = (t >= 10) & (t < 20), t >= 50
    assert above[late].max() < 0.1 * above[early].max()
    assert below[late].max() > 1.5 * below[early].max()


def test_ftc_linear_json_and_bad_input():
    p = subprocess.run([sys.executable, str(ROOT / "cli.py"), "linear", "--scenario",
                        "paper-fault", "--json"], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    keys = {"gain_margin", "gain_margin_lower", "phase_margin_deg", "crossover_rad_s",
            "delay_margin_s", "bandwidth_rad_s", "peak_sensitivity", "rho_min"}
    for ch in ("x", "y", "z", "roll", "pitch", "yaw"):
        for c in ("pid", "smc", "ndo-smc"):
            assert keys <= set(doc["loops"][ch][c])
    for loop in ("position", "attitude"):
        assert {"poles", "bandwidth_rad_s", "residual_at"} <= set(doc["observer"][loop])
    assert set(doc["observer"]["attitude"]["residual_at"]) == {"0.5", "0.6", "0.7"}
    bad = subprocess.run([sys.executable, str(ROOT / "cli.py"), "linear", "--scenario",
                          "nope.toml"], capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "nope.toml" in bad.stderr


def test_help_does_not_import_python_control():
    code = ("import sys; from ftcanalysis.cli import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "assert 'control' not in sys.modules and 'sympy' not in sys.modules\n"
            "assert 'numba' not in sys.modules")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr


def test_rho_min_with_bias_and_loop_bandwidth_by_hand():
    """z on paper-fault. PID: the integrator must supply |g - (g - f1/m)/rho| <= i_limit, so
    rho >= (g - f1/m) / (g + i_limit). SMC: L = (c eta + (c + eta - a) s) / (s (s + a)), so
    T = (c eta + (c + eta - a) s) / (s^2 + (c + eta) s + c eta); its -3 dB frequency by brentq."""
    s = load_scenario("paper-fault")
    doc = linear_numbers(s, use_cache=False)["loops"]["z"]
    v, lim = s.vehicle, s.controllers["pid"].position.i_limit
    want = (v.g - 0.5 / v.mass) / (v.g + lim)
    assert doc["pid"]["rho_min_with_bias"] == pytest.approx(want, rel=1e-9)
    g = s.controllers["smc"].position
    a = v.K3 / v.mass
    T = lambda w: abs((g.c * g.eta + (g.c + g.eta - a) * 1j * w)  # noqa: E731
                      / ((1j * w) ** 2 + (g.c + g.eta) * 1j * w + g.c * g.eta))
    w3 = brentq(lambda w: T(w) - 10 ** (-3 / 20), 0.01, 100)
    assert doc["smc"]["bandwidth_rad_s"] == pytest.approx(w3, rel=1e-6)


def test_peak_sensitivity_of_the_x_cascade_by_hand():
    """x under PID: L = (kd s^2 + kp s + ki) / s * F(s) / (s (s + a)) with the command filter
    F = w^2 / (s^2 + 2 z w s + w^2); Ms = max |1 / (1 + L(jw))| on a dense grid."""
    s = load_scenario("paper-fault")
    m = linear_numbers(s, use_cache=False)["loops"]["x"]["pid"]
    g, f = s.controllers["pid"].position, s.command_filter
    a = s.vehicle.K1 / s.vehicle.mass
    w = np.logspace(-3, 3, 200001)
    jw = 1j * w
    L = ((g.kd * jw ** 2 + g.kp * jw + g.ki) / jw * f.omega ** 2
         / (jw ** 2 + 2 * f.zeta * f.omega * jw + f.omega ** 2) / (jw * (jw + a)))
    assert m["peak_sensitivity"] == pytest.approx(np.max(np.abs(1 / (1 + L))), rel=1e-4)


def test_python_control_objects_carry_names(analysis):
    """Every system of the analysis is named, with named signals (bode_plot legends read)."""
    lin = analysis.linearization
    assert lin.name == "hover"
    assert lin.input_labels == ["u1", "u2", "u3", "u4", "d1", "d2", "d3", "d4", "d5", "d6"]
    assert lin.state_labels[:4] == ["x", "y", "z", "roll"]
    L = analysis.loops["x"]["ndo-smc"]
    assert (L.name, L.input_labels, L.output_labels) == ("loop_x_ndo_smc", ["u"], ["L"])
    cl = analysis.closed_loops["roll"]["pid"]
    assert cl.name == "closed_loop_roll_pid" and cl.output_labels == ["q", "e"]
    G = analysis.observers["attitude"]
    assert (G.name, G.input_labels, G.output_labels) == ("observer_attitude", ["D"], ["Dhat"])
    assert analysis.plants["z"].name == "plant_z"


def test_python_control_margin_is_the_one_nearest_to_one(analysis):
    """docs/analysis.md: ct.margin returns the gain margin nearest to 1 on a log scale, which
    is gain_margin_lower (the one a fault eats into) for these loops; PM agrees."""
    import control as ct

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for ch, by in analysis.loops.items():
            for name, L in by.items():
                m = analysis.numbers["loops"][ch][name]
                gm, pm, _, _ = ct.margin(L)
                candidates = [g for g in (m["gain_margin"], m["gain_margin_lower"])
                              if 0 < g < np.inf]
                want = min(candidates, key=lambda g: abs(np.log(g))) if candidates else np.inf
                assert gm == pytest.approx(want, rel=1e-6), (ch, name)
                assert pm == pytest.approx(m["phase_margin_deg"], rel=1e-6), (ch, name)
                assert L.name == f"loop_{ch}_{name.replace('-', '_')}"


def test_disk_margins_against_the_sensitivity_by_hand(analysis):
    """Balanced disk margins (skew 0; Seiler, Packard and Gahinet 2020): alpha = 1 / max |S - 1/2|
    over frequency, S = 1 / (1 + L); gain margin 20 log10((1 + alpha/2) / (1 - alpha/2)) dB,
    phase margin 2 atan(alpha / 2). L(jw) = C (jwI - A)^-1 B + D from the loop's matrices with
    NumPy on a dense grid, the peak refined with SciPy. python-control evaluates a 1,200-point
    grid over 1e-3 .. 1e3 rad/s, so its alpha lies at or above the true minimum, within 1e-4."""
    from scipy.optimize import minimize_scalar

    def s_half(L, w):
        A, B, C, D = (np.asarray(m, dtype=float) for m in (L.A, L.B, L.C, L.D))
        n = A.shape[0]
        resp = np.array([(C @ np.linalg.solve(1j * x * np.eye(n) - A, B) + D)[0, 0]
                         for x in np.atleast_1d(w)])
        return np.abs(1.0 / (1.0 + resp) - 0.5)

    checked = 0
    for ch, by in analysis.loops.items():
        for name, L in by.items():
            m = analysis.numbers["loops"][ch][name]
            if m.get("disk_margin") is None:
                continue
            w = np.logspace(-3, 3, 6001)
            peak = s_half(L, w)
            k = int(np.argmax(peak))
            lo, hi = np.log10(w[max(k - 1, 0)]), np.log10(w[min(k + 1, len(w) - 1)])
            best = minimize_scalar(lambda x: -s_half(L, 10.0 ** x)[0], bounds=(lo, hi),
                                   method="bounded", options={"xatol": 1e-10})
            alpha = 1.0 / max(-best.fun, peak[k])
            assert alpha * (1 - 1e-12) <= m["disk_margin"] <= alpha * (1 + 1e-4), (ch, name)
            a = m["disk_margin"]
            assert m["disk_gain_margin"] == pytest.approx(
                20 * np.log10((1 + a / 2) / (1 - a / 2)) if a < 2 else np.inf, rel=1e-9)
            assert m["disk_phase_margin_deg"] == pytest.approx(
                np.degrees(2 * np.arctan(a / 2)), rel=1e-9), (ch, name)
            checked += 1
    assert checked >= 12


@pytest.mark.parametrize("scenario", ["paper-nominal", "paper-fault", "rotor-out"])
def test_disk_margins_equal_python_controls(scenario):
    """``la.disk_margins`` is python-control's ``disk_margins(L, omega)`` (skew 0) with its
    frequency loop batched: the same three numbers within 1e-12 relative (2e-15 seen) on every
    loop of the scenario, healthy and at its faults, and python-control's own answer where the
    loop is singular on the grid (a pole at a grid frequency)."""
    import control as ct

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = la.linear_analysis(load_scenario(scenario))
        compared = 0
        for group in (a.loops, a.faulty_loops):
            for by in group.values():
                for L in by.values():
                    got = la.disk_margins(L, la._OMEGA)
                    want = ct.disk_margins(L, la._OMEGA)
                    assert got == pytest.approx(want, rel=1e-12, abs=0), L.name
                    compared += 1
        assert compared >= 30
        w = np.array([0.5, 1.0, 2.0])              # L = 1 / (s^2 + 1): a pole at w = 1
        L = ct.ss([[0.0, 1.0], [-1.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]])
        assert la.disk_margins(L, w) == pytest.approx(ct.disk_margins(L, w), rel=1e-12)


_STUDY = """
import json, sys
from ftcanalysis.report.study import run_study
from ftcanalysis.scenarios import load_scenario
said = []
study = run_study([load_scenario(n, ["duration=0.5"]) for n in sys.argv[1:]], said.append,
                  use_cache=False)
bode = {"loops": {ch: {name: [a.tolist() for a in r] for name, r in by.items()}
                  for ch, by in study.bode["loops"].items()},
        "observer": {name: [a.tolist() for a in r] for name, r in study.bode["observer"].items()}}
print(json.dumps({"said": said, "linear": study.linear, "bode": bode, "checks": study.checks,
                  "timings": study.timings}))
"""


@pytest.mark.slow
def test_a_study_computes_the_linear_documents_of_an_analysis_per_scenario():
    """``run_study`` computes the linear analyses in a forked process, sharing the margins of
    loops its scenarios share: its documents and Bode responses equal, to the bit, those of
    one :func:`linear_analysis` per scenario with nothing shared, in this process. The symbolic
    conditions, checked in a forked process of their own, are those of ``check`` here."""
    from ftcanalysis.analysis.cached import check
    from ftcanalysis.controllers import controller_names
    from ftcanalysis.report.study import _bode

    names = ["paper-nominal", "paper-fault", "paper-fault-printed"]
    p = subprocess.run([sys.executable, "-c", _STUDY, *names], capture_output=True, text=True,
                       cwd=Path(__file__).resolve().parents[1])
    assert p.returncode == 0, p.stderr[-3000:]
    doc = json.loads(p.stdout)
    assert "linear analysis of 3 scenarios in a process of its own" in doc["said"]
    controllers = controller_names()
    alone = [la.linear_analysis(load_scenario(n, ["duration=0.5"]), controllers) for n in names]
    for got, lin in zip(doc["linear"], alone):
        assert json.dumps(got, sort_keys=True) == json.dumps(
            json.loads(json.dumps(lin.numbers, default=float)), sort_keys=True)
    assert json.dumps(doc["bode"], sort_keys=True) == json.dumps(_bode(alone[0]), sort_keys=True)
    assert "symbolic conditions of 3 scenarios in a process of its own" in doc["said"]
    here = [check(load_scenario(n, ["duration=0.5"]), use_cache=False) for n in names]
    assert json.dumps(doc["checks"], sort_keys=True) == json.dumps(here, sort_keys=True)
    assert doc["timings"]["symbolic"] > 0 and doc["timings"]["linear"] > 0
