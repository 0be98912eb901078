"""The command line: outputs, JSON, exit codes and one-line errors (DESIGN.md interfaces)."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ftcanalysis.cli import main
from ftcanalysis.scenarios import builtin_names

ROOT = Path(__file__).resolve().parents[1]
REQUIRED_COLUMNS = (["t", "x", "y", "z", "roll", "pitch", "yaw", "x_ref", "y_ref", "z_ref",
                     "roll_cmd", "pitch_cmd", "yaw_cmd"]
                    + [f"U{i}" for i in range(1, 5)] + [f"u{i}" for i in range(1, 5)]
                    + [f"D_{c}" for c in ("x", "y", "z", "roll", "pitch", "yaw")]
                    + [f"Dhat_{c}" for c in ("x", "y", "z", "roll", "pitch", "yaw")])


def run(*args):
    return subprocess.run([sys.executable, str(ROOT / "cli.py"), *args], capture_output=True,
                          text=True, cwd=ROOT)


def test_compare_json_is_one_document_with_the_documented_keys():
    p = run("compare", "--scenario", "paper-fault-accel", "--set", "duration=4.0", "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert [r["controller"] for r in doc["runs"]] == ["pid", "smc", "ndo-smc"]
    for r in doc["runs"]:
        assert r["scenario"] == "paper-fault-accel" and r["status"] == "ok"
        assert r["t_end"] == pytest.approx(4.0)
        m = r["metrics"]
        assert set(m["rmse"]) == {"x", "y", "z", "roll", "pitch", "yaw"}
        assert set(m["max_error"]) == {"x", "y", "z"}
        assert set(m["control_effort"]) == set(m["chattering"]) == {"u1", "u2", "u3", "u4"}


def test_compare_prints_the_table_and_reports_divergence(capsys):
    assert main(["compare", "--scenario", "paper-fault", "--set", "duration=3.0"]) == 0
    out = capsys.readouterr().out
    for word in ("pid", "smc", "ndo-smc", "rmse_x[m]", "tilt-limit", "diverged"):
        assert word in out
    assert main(["compare", "--scenario", "paper-fault", "--set", "duration=3.0",
                 "--strict"]) == 1


def test_simulate_out_writes_traces_and_metrics(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["simulate", "--scenario", "paper-fault-accel", "--controller", "ndo-smc",
                 "--set", "duration=2.0", "--out", str(out), "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert json.loads((out / "metrics.json").read_text()) == doc
    with open(out / "traces.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert set(REQUIRED_COLUMNS) <= set(rows[0])
    assert len(rows) == 201 and float(rows[-1]["t"]) == pytest.approx(2.0)
    assert float(rows[0]["Dhat_x"]) == 0.0
    code = main(["simulate", "--scenario", "paper-fault-accel", "--controller", "pid",
                 "--set", "duration=1.0", "--out", str(out)])
    with open(out / "traces.csv", newline="") as fh:
        first = next(csv.DictReader(fh))
    assert code == 0 and first["Dhat_x"] == ""   # no observer: empty cells


@pytest.mark.parametrize("controller", ["pid", "smc", "ndo-smc"])
def test_command_filter_starts_at_the_measured_attitude(controller, tmp_path):
    """A level vehicle at rest is asked for a level attitude at t = 0 (the filter starts at the
    measured roll and pitch with zero rate), although the helix asks for 0.31 m/s at once."""
    out = tmp_path / controller
    code = main(["simulate", "--scenario", "paper-nominal", "--controller", controller,
                 "--set", "duration=0.5", "--trace-every", "1", "--out", str(out)])
    with open(out / "traces.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert code == 0
    assert float(rows[0]["roll_cmd"]) == 0.0 and float(rows[0]["pitch_cmd"]) == 0.0
    assert float(rows[10]["pitch_cmd"]) != 0.0      # and then it moves towards the raw command


def test_scenarios_lists_every_builtin(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in builtin_names())


BAD_FILES = {
    "value": ('name = "bad"\n[faults]\nrho = [1.5, 1, 1, 1]\n',
              "faults.rho[0]: must be within [0, 1] (got 1.5)"),
    "unknown": ('name = "bad"\n[vehicle]\nmas = 1.0\n',
                "vehicle.mas: unknown key; did you mean 'mass'?"),
    "type": ('name = "bad"\nduration = "long"\n', "duration: must be a number"),
    "length": ('name = "bad"\n[faults]\nbias = [0.1, 0.2]\n',
               "faults.bias: must have 4 elements (got 2)"),
    "choice": ('name = "bad"\n[trajectory]\nkind = "helx"\n', "did you mean 'helix'?"),
    "nan": ('name = "bad"\ndt = nan\n', "dt: must be a finite number"),
    "disturbance": ('name = "bad"\n[[disturbances]]\nchannel = "w"\nkind = "sine"\n',
                    "disturbances[0].channel: must be one of"),
    "dt": ('name = "bad"\nduration = 1.0\ndt = 0.5\n', "dt: must be at most duration / 10"),
    "syntax": ('name = "bad\n', "not valid TOML"),
    "base": ('name = "bad"\nbase = "paper-flt"\n', "base:"),
    "bad name": ('name = 3\n', "name: must be"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scenario_file_exits_2_with_one_line_naming_file_and_key(tmp_path, capsys, case):
    text, message = BAD_FILES[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    out_dir = tmp_path / "out"
    code = main(["simulate", "--scenario", str(path), "--controller", "pid", "--out",
                 str(out_dir)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert any(line.startswith(f"{path}: ") and message in line for line in err), err
    assert not out_dir.exists()


@pytest.mark.parametrize("args,message", [
    (["--scenario", "paper-falt", "--controller", "pid"], "did you mean 'paper-fault'?"),
    (["--scenario", "paper-fault", "--controller", "ndo"], "unknown controller"),
    (["--scenario", "paper-fault", "--controller", "pid", "--set", "faults.rho[7]=1"],
     "--set: faults.rho[7]: index out of range"),
    (["--scenario", "paper-fault", "--controller", "pid", "--set", "faults.rho"],
     "must be KEY=VALUE"),
    (["--scenario", "paper-fault", "--controller", "pid", "--set", "controllers.pid.kp=1"],
     "--set: controllers.pid.kp: unknown key"),
])
def test_bad_command_line_values_exit_2(capsys, args, message):
    assert main(["simulate", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_usage_errors_exit_2():
    p = run("simulate", "--scenario", "paper-fault")
    assert p.returncode == 2 and "--controller" in p.stderr
    p = run("compare", "--scenario", "paper-fault", "--controllers", "pid,lqr")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "lqr" in p.stderr


def test_the_entry_point_exits_with_the_command_code_and_its_objects_frozen():
    """``ftc`` (``cli.run``) exits with the command's code, its output complete, after moving
    the live objects out of the collector's reach (``gc.freeze``: no cyclic collection of every
    loaded module at shutdown); ``atexit`` handlers still run."""
    code = ("import atexit, gc, sys\n"
            "atexit.register(lambda: print('frozen', gc.get_freeze_count() > 0, flush=True))\n"
            "from ftcanalysis.cli import run\n"
            "sys.argv = ['ftc', *sys.argv[1:]]\n"
            "run()\n")
    for args, expected in ((["scenarios"], 0), (["simulate"], 2)):
        p = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                           cwd=ROOT)
        assert p.returncode == expected, p.stderr
        assert p.stdout.endswith("frozen True\n"), p.stdout
        assert ("paper-fault-accel" in p.stdout) == (expected == 0)


def test_scenario_file_with_base_and_overrides(tmp_path, capsys):
    base = tmp_path / "base.toml"
    base.write_text('name = "mine"\nbase = "paper-fault-accel"\nduration = 2.0\n'
                    '[controllers.smc]\nswitching = "tanh"\n')
    child = tmp_path / "child.toml"
    child.write_text('name = "child"\nbase = "base.toml"\n[faults]\nonset = 1.0\n')
    assert main(["compare", "--scenario", str(child), "--controllers", "smc", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scenario"] == "child" and doc["runs"][0]["t_end"] == pytest.approx(2.0)


def test_version_and_module_entry_point(capsys):
    import ftcanalysis

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"ftc {ftcanalysis.__version__}"
    out = subprocess.run([sys.executable, "-m", "ftcanalysis", "scenarios", "--json"],
                         capture_output=True, text=True, check=True).stdout
    assert [s["name"] for s in json.loads(out)] == builtin_names()


@pytest.mark.skipif(sys.platform != "linux", reason="XDG_CACHE_HOME is the Linux convention")
def test_cache_follows_xdg_cache_home(tmp_path):
    """Without FTC_CACHE_DIR the cache is in the platform's cache folder (XDG on Linux)."""
    code = "from ftcanalysis._cache import cache_dir; print(cache_dir('probe'))"
    env = {k: v for k, v in os.environ.items() if k != "FTC_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out.startswith(str(tmp_path / "ftcanalysis" / "probe-"))


@pytest.mark.parametrize("name", builtin_names())
def test_scenarios_show_round_trips(name, tmp_path, capsys):
    """What ``ftc scenarios --show`` prints loads back as the same scenario."""
    from ftcanalysis.scenarios import load_scenario

    assert main(["scenarios", "--show", name]) == 0
    path = tmp_path / "shown.toml"
    path.write_text(capsys.readouterr().out)
    assert load_scenario(str(path)).to_dict() == load_scenario(name).to_dict()


def test_keys_lists_every_key_and_each_one_is_settable(capsys):
    from ftcanalysis._config import _toml_value
    from ftcanalysis.scenarios import load_scenario

    assert main(["keys", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    keys = {r["key"]: r for r in rows}
    assert keys["faults.rho"]["range"] == ">= 0, <= 1" and keys["dt"]["unit"] == "s"
    assert keys["control.rate"]["unit"] == "Hz"
    assert "controllers.ndo-smc.observer.attitude.R" in keys
    assert keys["controllers.pid.position.kp"]["default"] == 4.0
    assert "disturbances[].channel" in keys
    for key, row in keys.items():
        if "[]" in key or key == "name":
            continue
        value = row["default"]
        load_scenario("paper-nominal", [f"{key}={_toml_value(value)}"])
    assert main(["keys", "controllers.pid"]) == 0
    out = capsys.readouterr().out
    assert "controllers.pid.attitude.i_limit" in out and "controllers.smc" not in out
    assert main(["keys", "nonsense"]) == 2


def test_scenario_file_without_a_name_is_named_after_the_file(tmp_path, capsys):
    path = tmp_path / "my-hover.toml"
    path.write_text('duration = 1.0\n[trajectory]\nkind = "hover"\n')
    assert main(["compare", "--scenario", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scenario"] == "my-hover"


@pytest.mark.parametrize("key,closest", [("fault.rho[1]=0.5", "faults"),
                                         ("fault.onset=1.0", "faults"),
                                         ("vehcle.mass=1.0", "vehicle")])
def test_a_mistyped_table_is_named_with_the_closest_one(capsys, key, closest):
    code = main(["simulate", "--scenario", "paper-nominal", "--controller", "pid",
                 "--set", key])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert f"did you mean '{closest}'?" in err[0] and key.split(".")[0] in err[0]
    assert "(valid: " in err[0] and f" {closest}," in err[0]      # the table's valid keys


def test_shipped_sweeps_are_listed_and_run_by_name(tmp_path, capsys):
    assert main(["sweeps", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["name"] for r in rows} >= {"roll-effectiveness", "bias-grid", "monte-carlo"}
    assert main(["sweeps", "--show", "monte-carlo"]) == 0
    assert 'name = "monte-carlo"' in capsys.readouterr().out
    assert main(["sweep", "roll-effectivenes", "--out", str(tmp_path / "x")]) == 2
    assert "did you mean 'roll-effectiveness'?" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
