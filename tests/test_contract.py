"""The component contract: layouts, the registry, plugins, the example controller, the control
rate, and the kernel per composition against the previous kernel's results."""

import json
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import ftcanalysis
from ftcanalysis.cli import main
from ftcanalysis.components import REQUIRED_OUTPUTS, Controller, Layout, njit, param
from ftcanalysis.controllers import controller_names, get_controller, register_controller
from ftcanalysis.fastmath import STRICT
from ftcanalysis.metrics import nested
from ftcanalysis.model.state import N_STATES, STATE_NAMES
from ftcanalysis.scenarios import ConfigError, load_scenario
from ftcanalysis.simulator import closed_loop_step, compare, simulate

pytestmark = pytest.mark.usefixtures("isolated_registry")

ROOT = Path(__file__).resolve().parent.parent
LQR = ROOT / "examples" / "controllers" / "lqr.py"
BUILTINS = ("pid", "smc", "ndo-smc")


# --- layouts ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Inner:
    a: float = param(1.0)
    kind: str = param("two", choices=("one", "two"))


@dataclass(frozen=True)
class _Outer:
    inner: _Inner = _Inner()
    v: tuple[float, ...] = param((3.0, 4.0), length=2)
    on: bool = param(True)


def test_layout_of_a_dataclass_flattens_in_declaration_order():
    layout = Layout.of(_Outer)
    assert layout.names == ("inner_a", "inner_kind", "v_1", "v_2", "on")
    assert layout.at.v_2 == layout["v_2"] == 3
    # strings pack as the index of their choice, booleans as 0 / 1
    np.testing.assert_array_equal(layout.pack(_Outer()), [1.0, 1.0, 3.0, 4.0, 1.0])
    both = Layout.of(_Inner, "first_") + layout
    assert both.names[:2] == ("first_a", "first_kind") and both["on"] == 6
    np.testing.assert_array_equal(both.pack(_Inner(a=7.0, kind="one"), _Outer())[:3],
                                  [7.0, 0.0, 1.0])


def test_layout_rejects_repeated_and_non_identifier_names():
    with pytest.raises(ValueError, match="repeated: a"):
        Layout(("a", "b", "a"))
    with pytest.raises(ValueError, match="identifiers"):
        Layout(("a b",))


def test_layout_constants_are_compile_time_constants_in_numba():
    layout = Layout(("p", "q", "r"))
    at = layout.at

    @njit
    def pick(v):
        return v[at.r] - v[at.p]

    assert pick(np.array([1.0, 2.0, 5.0])) == 4.0


# --- registry and contract -------------------------------------------------------------------

def test_builtins_are_registered_components_with_their_own_layouts():
    assert controller_names()[:3] == list(BUILTINS)
    sizes = {}
    for name in BUILTINS:
        cls = get_controller(name)
        assert issubclass(cls, Controller)
        assert set(REQUIRED_OUTPUTS) <= set(cls.outputs.names)
        sizes[name] = (cls.state.size, cls.work.size, cls.layout().size)
    # no run carries another controller's state or gains: PID has integrators and no observer,
    # SMC neither, NDO-SMC the observer's 12 states, its 22 work slots (the twelve tanh
    # arguments, four zeros after them and the six drifts) and 6 gain quotients after its 24
    # gains; both sliding-mode laws carry the drift's 9 vehicle quotients after their gains (13
    # and 24)
    assert sizes == {"pid": (11, 0, 10), "smc": (5, 0, 22), "ndo-smc": (17, 22, 39)}
    assert "Dhat_x" in get_controller("ndo-smc").outputs
    assert "Dhat_x" not in get_controller("smc").outputs
    assert "s_x" not in get_controller("pid").outputs


def test_unknown_controller_is_an_error_with_the_closest_name():
    with pytest.raises(ConfigError, match=r"ndo-smx: unknown controller .*did you mean 'ndo-smc'"):
        get_controller("ndo-smx")
    s = load_scenario("paper-nominal", ["duration=1"])
    with pytest.raises(ConfigError, match="did you mean 'pid'"):
        simulate(s, "pdi")
    from ftcanalysis.analysis.linear import linear_analysis

    with pytest.raises(ConfigError, match="did you mean 'smc'"):
        linear_analysis(s, ["smx"])


def test_register_controller_enforces_the_contract():
    class Broken(Controller):
        name = "broken"
        Params = _Inner
        outputs = Layout(("U1", "U2"))
        step = None

    with pytest.raises(ConfigError) as err:
        register_controller(Broken)
    text = "\n".join(err.value.problems)
    assert "outputs lacks U3, U4, roll_cmd, pitch_cmd, yaw_cmd" in text
    assert "step must be a compiled function" in text
    assert "broken" not in controller_names()

    class Taken(Controller):
        name = "pid"
        Params = _Inner
        outputs = Layout(REQUIRED_OUTPUTS)
        step = get_controller("pid").step

    with pytest.raises(ConfigError, match="already registered"):
        register_controller(Taken)
    assert get_controller("pid").__name__ == "PID"


def test_scenario_controller_tables_follow_the_registry(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\n[controllers.ndosmc.observer]\nsign = "printed"\n')
    with pytest.raises(ConfigError, match=r"controllers\.ndosmc: unknown controller .*"
                                          r"did you mean 'ndo-smc'"):
        load_scenario(str(bad))
    s = load_scenario("paper-nominal", ["controllers.pid.position.kp=2.5"])
    assert s.controllers["pid"].position.kp == 2.5
    assert s.controllers["smc"] == get_controller("smc").Params()


# --- the API and the kernel ------------------------------------------------------------------

def test_simulate_is_the_function_not_the_module():
    from ftcanalysis import compare as compare_api
    from ftcanalysis import simulate as simulate_api

    assert callable(simulate_api) and simulate_api is simulate
    assert compare_api is compare
    import ftcanalysis.simulator  # noqa: F401 - importing the module does not rebind the name

    assert ftcanalysis.simulate is simulate


def test_every_builtin_scenario_equals_the_reference_results():
    """Regression reference for the kernel (and for any faster kernel that replaces it).

    Reference: ``tests/data/compare_reference.json``, ``ftc compare --json`` of every built-in
    scenario. It was first written by the integer-coded kernel of commit 3b6d6ff, which the
    kernel per composition matched to the bit; it was rewritten once, when the command filter
    was made to start at the measured attitude (issue 12), the only intended change of results;
    rotor-loss and rotor-out were added with the rotor chain (issue 11).
    Tolerance 1e-12 relative with libm's functions (``FTC_STRICT_MATH=1``: the kernels that
    wrote it). With the vectorised ones (:mod:`ftcanalysis.fastmath`) 1e-9, and 1e-6 for
    step-nominal under NDO-SMC, whose unexcited yaw channel is rounding noise
    (``tests/test_fastmath.py`` measures both).
    """
    ref = json.loads((Path(__file__).parent / "data" / "compare_reference.json").read_text())
    for scenario, runs in ref["runs"].items():
        result = compare(load_scenario(scenario), [r["controller"] for r in runs], traces=False)
        for i, want in enumerate(runs):
            got = result.run_json(i)
            assert got["status"] == want["status"], (scenario, want["controller"])
            assert got["t_end"] == pytest.approx(want["t_end"], rel=1e-12)
            rel = 1e-12 if STRICT else (
                1e-6 if (scenario, want["controller"]) == ("step-nominal", "ndo-smc") else 1e-9)
            _assert_close(got["metrics"], want["metrics"], f"{scenario}/{want['controller']}",
                          rel)


def _assert_close(got, want, where, rel):
    if isinstance(want, dict):
        # metrics added since the reference (the rotor metrics) do not apply to its runs
        assert set(want) <= set(got), where
        for k in set(got) - set(want):
            assert _all_none(got[k]), f"{where}.{k}"
        for k in want:
            _assert_close(got[k], want[k], f"{where}.{k}", rel)
    elif want is None:
        assert got is None, where
    else:
        assert got == pytest.approx(want, rel=rel, abs=0), where


def _all_none(doc):
    return all(_all_none(v) for v in doc.values()) if isinstance(doc, dict) else doc is None


def test_control_rate_holds_the_commands_between_control_instants():
    """control.rate = 100 Hz with dt = 1 ms: the controller runs every 10 steps.

    Reference: the same sampled-data loop with the controller called every 10 ms (control
    period 0.01 s) and the plant integrated between steps by DOP853 at rtol 1e-10, atol 1e-12.
    """
    scenario = load_scenario("paper-fault-accel", ["duration=2.0", "control.rate=100"])
    assert scenario.control_every == 10
    result = simulate(scenario, "ndo-smc", traces=True, trace_every=1)
    tr = result.trace(0)
    states = np.column_stack([tr[n] for n in STATE_NAMES])
    U1 = tr["U1"]
    control, plant, cs = closed_loop_step(scenario, "ndo-smc")
    x, dt = np.zeros(N_STATES), scenario.dt
    worst = 0.0
    for k in range(scenario.n_steps):
        t = k * dt
        if k % 10 == 0:
            U, u = control(t, x, cs)
        assert U1[k] == pytest.approx(U[0], rel=1e-6)
        worst = max(worst, np.max(np.abs(x - states[k])))
        sol = solve_ivp(lambda tt, xx: plant(tt, xx, u), (t, t + dt), x, method="DOP853",
                        rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
    assert worst < 1e-6, worst
    # held: the commanded thrust changes only at control instants
    changes = np.nonzero(np.diff(U1[:scenario.n_steps]))[0] + 1
    assert len(changes) > 0 and np.all(changes % 10 == 0)
    # and it is a different closed loop than control at every step
    fast = simulate(load_scenario("paper-fault-accel", ["duration=2.0"]), "ndo-smc")
    assert fast.metrics["rmse_x"][0] != result.metrics["rmse_x"][0]


def test_control_rate_must_divide_the_integration_rate(capsys):
    code = main(["simulate", "--scenario", "paper-nominal", "--controller", "pid",
                 "--set", "control.rate=300"])
    err = capsys.readouterr().err
    assert code == 2 and "control.rate: must make the control period 1 / rate a whole" in err
    assert len(err.strip().splitlines()) == 1


def test_a_step_is_compiled_into_the_kernel_only_when_its_options_are_the_kernels():
    """``ftcanalysis._jit.inlined``: a step compiled with the contract's ``njit`` is inlined
    at numba's level (the same function, the same value in a compiled caller); one with
    options of its own (fast-math, Python's error model, bounds checks) is called as it was
    compiled, since inlined it would take the kernel's."""
    import numba

    from ftcanalysis._jit import inlined

    def f(x):
        return 1.0 / x + 0.1

    plain = njit(f)
    inline = inlined(plain)
    assert inline.targetoptions["inline"] == "always" and inline.py_func is f

    @numba.njit(error_model="numpy")
    def caller(x):
        return inline(x), plain(x)

    assert caller(3.0)[0] == caller(3.0)[1] == f(3.0)
    for own in (numba.njit(fastmath=True, error_model="numpy")(f), numba.njit(f),
                numba.njit(error_model="numpy", boundscheck=True)(f)):
        assert inlined(own) is own


# --- the example plugin ----------------------------------------------------------------------

def _compare_json(capsys, *args):
    assert main(["compare", "--json", *args]) == 0
    return json.loads(capsys.readouterr().out)


def test_example_plugin_imports_nothing_private():
    text = LQR.read_text()
    imports = re.findall(r"^\s*(?:from|import)\s+([\w.]+)", text, flags=re.M)
    ours = [m for m in imports if m.startswith("ftcanalysis")]
    assert ours and all("._" not in m and not m.startswith("ftcanalysis._") for m in ours)
    assert "ftcanalysis.controllers.cascade" not in text


def test_example_lqr_runs_through_compare_and_differs_from_every_builtin(capsys):
    doc = _compare_json(capsys, "--scenario", "paper-nominal", "--plugin", str(LQR),
                        "--controllers", "pid,smc,ndo-smc,lqr")
    runs = {r["controller"]: r for r in doc["runs"]}
    lqr = runs["lqr"]
    assert lqr["status"] == "ok"
    # it flies the helix (position RMSE well under the 0.5 m sweep failure threshold) ...
    assert max(lqr["metrics"]["rmse"][c] for c in "xyz") < 0.2
    # ... and is none of the built-ins
    for name in BUILTINS:
        assert lqr["metrics"]["rmse"]["x"] != pytest.approx(
            runs[name]["metrics"]["rmse"]["x"], rel=1e-3), name
    assert "lqr" in controller_names()


def test_example_lqr_through_simulate_writes_its_traces(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "--scenario", "paper-fault-accel", "--plugin", str(LQR),
                 "--controller", "lqr", "--set", "duration=4", "--out", str(out),
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["controller"] == "lqr" and doc["status"] == "ok"
    header = (out / "traces.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["t", "x", "y", "z"] and "U1" in header and "Dhat_x" in header
    assert json.loads((out / "metrics.json").read_text()) == doc


def test_controllers_command_lists_names_and_descriptions(capsys):
    assert main(["controllers", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows][:3] == list(BUILTINS)
    assert all(set(r) == {"name", "description"} and r["description"] for r in rows)
    assert main(["controllers", "--plugin", str(LQR)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^lqr\s+full-state LQR", out, flags=re.M)


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--scenario", "paper-nominal", "--controller", "ndo-smx"],
     "--controller: ndo-smx: unknown controller (choose from pid, smc, ndo-smc"),
    (["compare", "--scenario", "paper-nominal", "--controllers", "pid,lqx"],
     "--controllers: lqx: unknown controller"),
    (["linear", "--controllers", "pdi"], "did you mean 'pid'?"),
    (["report", "--controllers", "smx", "--scenario", "paper-nominal"], "did you mean 'smc'?"),
])
def test_unknown_controller_exits_2_on_every_command(argv, message, capsys, tmp_path):
    if argv[0] == "report":
        argv = argv + ["--out", str(tmp_path / "r")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()


def test_unknown_controller_in_a_sweep_file(tmp_path, capsys):
    sweep = tmp_path / "s.toml"
    sweep.write_text('name = "s"\ncontrollers = ["pid", "ndosmc"]\n[axes]\n"seed" = [0]\n')
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "controllers[1]: unknown controller 'ndosmc'" in err and "did you mean 'ndo-smc'" in err


@pytest.mark.parametrize("text, message", [
    ("def broken(:\n", "cannot be loaded (SyntaxError"),
    ("x = 1\n", "registers no controller"),
    ("raise RuntimeError('no')\n", "cannot be loaded (RuntimeError: no)"),
])
def test_bad_plugins_exit_2_with_one_line(text, message, tmp_path, capsys):
    path = tmp_path / "plugin.py"
    path.write_text(text)
    assert main(["controllers", "--plugin", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(path) in err and len(err.strip().splitlines()) == 1


def test_plugin_from_an_installed_entry_point(tmp_path):
    """A package that declares the entry point ``ftcanalysis.controllers`` is found on its own."""
    (tmp_path / "lqr_plugin.py").write_text(LQR.read_text())
    info = tmp_path / "lqr_plugin-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: lqr-plugin\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[ftcanalysis.controllers]\nlqr = lqr_plugin:LQR\n")
    code = ("import sys; sys.path.insert(0, sys.argv[1]);"
            "from ftcanalysis.controllers import controller_names; print(controller_names())")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True,
                         text=True, check=True).stdout
    assert "'lqr'" in out


def test_example_lqr_in_a_process_sweep(tmp_path, capsys):
    """Worker processes load the plugin too (they are fresh interpreters)."""
    sweep = tmp_path / "lqr.toml"
    sweep.write_text(f'name = "lqr"\nbase = "paper-fault-accel"\ncontrollers = ["pid", "lqr"]\n'
                     f'plugins = ["{LQR.as_posix()}"]\n[set]\nduration = 3.0\n'
                     '[axes]\n"faults.rho[1]" = [0.6, 1.0]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--executor", "process",
                 "--workers", "2", "--chunk-size", "1", "--format", "json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["controllers"]["lqr"]["runs"] == 2
    rows = (out / "results.csv").read_text().splitlines()
    assert sum(",lqr," in r for r in rows) == 2


@pytest.mark.slow
def test_example_lqr_in_a_report(tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["report", "--scenario", "paper-nominal", "--plugin", str(LQR),
                 "--controllers", "pid,lqr", "--out", str(out)]) == 0
    page = (out / "index.html").read_text()
    assert "lqr" in page and "no linear model" in page
    doc = json.loads((out / "metrics.json").read_text())
    assert "lqr" in json.dumps(doc)


def test_linear_reports_no_linear_model_for_a_controller_without_the_hook(capsys):
    assert main(["linear", "--json", "--plugin", str(LQR), "--controllers", "pid,lqr"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["loops"]["x"]["lqr"] == {"linear_model": False, "note": "no linear model"}
    assert doc["loops"]["x"]["pid"]["linear_model"] is True


def test_metrics_of_a_plugin_run_are_the_standard_document():
    ftcanalysis.load_plugin(LQR)
    r = simulate(load_scenario("step-nominal", ["duration=6"]), "lqr")
    doc = nested(r.metrics, 0)
    assert doc["overshoot_percent"]["x"] is not None and r.status[0] == "ok"
    # its outputs are the required ones, all of them fixed trace columns: no extra column
    from ftcanalysis.simulator import TRACE_NAMES

    assert r.trace_names == TRACE_NAMES
    assert np.all(np.isnan(r.trace(0)["Dhat_x"])) and np.all(np.isfinite(r.trace(0)["D_x"]))


@pytest.mark.parametrize("rate", ["5e-324", "0.001"])
def test_control_rate_slower_than_the_run_is_refused(rate, capsys):
    code = main(["simulate", "--scenario", "paper-nominal", "--controller", "pid",
                 "--set", f"control.rate={rate}"])
    err = capsys.readouterr().err
    assert code == 2 and "control.rate: must be at least 1 / duration = 0.025 Hz" in err
