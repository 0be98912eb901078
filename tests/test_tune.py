"""ftc tune: the search machinery against a known minimum, constraints before simulation,
round trips of the tuned file, determinism, Ctrl-C."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ftcanalysis.analysis.linear import fault_margins, linear_analysis
from ftcanalysis.cli import main
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.tune import Free, minimise
from ftcanalysis.tune.run import DIVERGED, INFEASIBLE

ROOT = Path(__file__).resolve().parents[1]


def test_the_search_finds_the_minimum_of_a_quadratic():
    """Known minimum (0.3, -1.2, 2.0, 0.7): found within 0.02 in 1500 evaluations, each
    generation one call of the objective (batch-first)."""
    target = np.array([0.3, -1.2, 2.0, 0.7])
    calls = []

    def objective(Z):
        calls.append(Z.shape)
        return ((Z - target) ** 2).sum(axis=1)

    x, f = minimise(objective, [(-3.0, 3.0)] * 4, 1500, seed=3)
    assert np.max(np.abs(x - target)) < 0.02 and f < 1e-3
    assert all(shape == calls[0] for shape in calls) and calls[0][1] == 4
    assert sum(shape[0] for shape in calls) <= 1500


def test_a_log_box_reaches_its_ends_and_stays_inside():
    f = Free("controllers.pid.position.kp", 0.1, 1000.0)
    assert f.log and f.bounds == (-1.0, 3.0)
    assert f.value(-1.0) == pytest.approx(0.1) and f.value(3.0) == pytest.approx(1000.0)
    assert f.value(9.0) == 1000.0 and isinstance(f.value(np.float64(0.5)), float)
    assert not Free("command_filter.omega", 0.0, 5.0).log


@pytest.mark.parametrize("name", ["pid", "smc", "ndo-smc"])
def test_fault_margins_are_those_of_the_whole_linear_analysis(name):
    """The tuner's lean margins against ``ftc linear``'s ``at_faults`` entries (computed
    through ``loop_margins`` on the full analysis): equal to 1e-9."""
    scenario = load_scenario("paper-fault")
    lean = fault_margins(scenario, name)
    cache = {}
    assert fault_margins(scenario, name, cache) == lean and len(cache) == len(lean)
    assert fault_margins(scenario, name, cache) == lean         # from the cache
    full = linear_analysis(scenario, [name]).numbers["loops"]
    for ch, m in lean.items():
        ref = full[ch][name]["at_faults"]
        assert m["phase_margin_deg"] == pytest.approx(ref["phase_margin_deg"], rel=1e-9)
        assert m["gain_margin"] == pytest.approx(ref["gain_margin"], rel=1e-9)


@pytest.mark.parametrize("free, message", [
    ("controllers.ndo-smc.observer.attitude.R=[5,1]", "must be KEY=[lo,hi] with finite lo < hi"),
    ("controllers.ndo-smc.observer.attitude.Q=[1,5]", "unknown key"),
    ("controllers.ndo-smc.observer.attitude.R=[-1,5]", "must be > 0"),
    ("controllers.ndo-smc.observer.attitude.R", "must be KEY=[lo,hi]"),
])
def test_bad_free_keys_exit_2_in_one_line(free, message, tmp_path, capsys):
    out = tmp_path / "t"
    code = main(["tune", "--scenario", "paper-fault", "--controller", "ndo-smc", "--free", free,
                 "--out", str(out), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("--free: ") and message in err[0]
    assert not out.exists()


def test_an_infeasible_box_ends_with_exit_1_naming_the_condition(tmp_path, capsys):
    """R within [1, 2]: the attitude observer's rate bound R² a₁ cannot reach the 47-56 rad/s²
    of the paper's faults in the run, for every candidate: nothing is simulated, no tuned file
    is written, and the message names the observer's range condition."""
    out = tmp_path / "t"
    code = main(["tune", "--scenario", "paper-fault", "--controller", "ndo-smc", "--free",
                 "controllers.ndo-smc.observer.attitude.R=[1,2]", "--budget", "20",
                 "--out", str(out), "--json"])
    captured = capsys.readouterr()
    assert code == 1
    doc = json.loads(captured.out)
    assert doc["best"] is None and doc["feasible"] == 0
    assert doc["timings"]["simulated_runs"] == 0
    assert all(r["objective"] >= INFEASIBLE and not r["runs"] for r in doc["candidates"])
    assert "no candidate of 20 meets the conditions; most often failed: observer." in \
        captured.err and ".range" in captured.err
    assert (out / "tune.json").exists() and not (out / "tuned.toml").exists()


def _tune(out, *extra):
    cmd = [sys.executable, str(ROOT / "cli.py"), "tune", "--scenario", "paper-fault",
           "--controller", "ndo-smc", "--budget", "112", "--verify-seeds", "1", "--out",
           str(out), "-q", *extra]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads((out / "tune.json").read_text())


@pytest.mark.slow
def test_tuned_gains_round_trip_through_check_and_compare_and_repeat(tmp_path, capsys):
    """The issue's 'done when', at a small budget: the tuned file passes ``ftc check`` (exit 0);
    ``ftc compare`` flies it with the very RMSE of tune.json, NDO-SMC ok and below PID; the
    same seed gives the same search, candidate by candidate."""
    first = _tune(tmp_path / "a")
    tuned = tmp_path / "a" / "tuned.toml"
    assert main(["check", "--scenario", str(tuned)]) == 0
    capsys.readouterr()
    assert main(["compare", "--scenario", str(tuned), "--controllers", "ndo-smc,pid",
                 "--json"]) == 0
    runs = {r["controller"]: r for r in json.loads(capsys.readouterr().out)["runs"]}
    best = first["best"]["runs"][0]
    assert runs["ndo-smc"]["status"] == "ok" and best["status"] == "ok"
    assert runs["ndo-smc"]["metrics"]["after_transient"]["rmse_3d"] == \
        best["rmse_3d_after_transient"]
    assert best["rmse_3d_after_transient"] < runs["pid"]["metrics"]["after_transient"]["rmse_3d"]
    assert first["before"]["runs"][0]["status"] == "tilt-limit"
    assert first["verification"][0]["runs"] == 16
    second = _tune(tmp_path / "b")
    strip = [{k: r[k] for k in ("values", "feasible", "objective", "failed")}
             for r in first["candidates"]]
    assert strip == [{k: r[k] for k in ("values", "feasible", "objective", "failed")}
                     for r in second["candidates"]]
    assert first["best"]["values"] == second["best"]["values"]
    assert (tmp_path / "a" / "tuned.toml").read_text() == \
        (tmp_path / "b" / "tuned.toml").read_text()
    page = (tmp_path / "a" / "index.html").read_text()
    assert "Before and after" in page and "tuned.toml" in page


@pytest.mark.slow
def test_ctrl_c_writes_the_best_candidate_found(tmp_path):
    """SIGINT after the first generation's progress line (the event, not a time): exit 130,
    tune.json marked interrupted with the best feasible candidate so far, and its tuned file."""
    out = tmp_path / "t"
    proc = subprocess.Popen(
        [sys.executable, str(ROOT / "cli.py"), "tune", "--scenario", "paper-fault",
         "--controller", "ndo-smc", "--budget", "100000", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in proc.stderr:
        if "generation 1:" in line:
            break
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    doc = json.loads((out / "tune.json").read_text())
    assert doc["interrupted"] and doc["best"] is not None and doc["best"]["feasible"]
    assert doc["best"]["objective"] < DIVERGED and doc["verification"] == []
    assert (out / "tuned.toml").exists() and not list(out.glob(".tmp-*"))
    assert os.path.isfile(out / "index.html")


def test_report_tuned_needs_an_ftc_tune_folder(tmp_path, capsys):
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "tune.json").write_text("[1, 2")
    for folder, message in ((tmp_path / "none", "no such file"),
                            (tmp_path / "bad", "not a tune.json")):
        code = main(["report", "--scenario", "paper-nominal", "--tuned", str(folder), "--out",
                     str(tmp_path / "r"), "-q"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and message in err[0], err
        assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_report_with_tuned_gains_flies_the_tuned_files(tmp_path, capsys):
    """``ftc tune --controllers`` then ``ftc report --tuned``: the twins of both readings fly
    each controller with its tuned.toml's gains (the twin's NDO-SMC RMSE is the one ``ftc
    compare`` gives for the tuned file), and the page has the section."""
    tuned = tmp_path / "t"
    subprocess.run([sys.executable, str(ROOT / "cli.py"), "tune", "--scenario", "paper-fault",
                    "--controllers", "pid,smc,ndo-smc", "--budget", "60", "--verify-seeds", "1",
                    "--out", str(tuned), "-q"], check=True, capture_output=True)
    out = tmp_path / "r"
    assert main(["report", "--scenario", "paper-nominal", "--tuned", str(tuned), "--out",
                 str(out), "-q"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    names = [s["scenario"] for s in doc["scenarios"]]
    assert names == ["paper-nominal", "paper-fault", "paper-fault-accel", "paper-fault-tuned",
                     "paper-fault-accel-tuned"]
    rows = doc["tuned"]["rows"]
    assert len(rows) == 6 and {r["controller"] for r in rows} == {"pid", "smc", "ndo-smc"}
    capsys.readouterr()
    for c in ("pid", "ndo-smc"):
        assert main(["compare", "--scenario", str(tuned / c / "tuned.toml"), "--controllers", c,
                     "--json"]) == 0
        want = json.loads(capsys.readouterr().out)["runs"][0]
        row = next(r for r in rows if r["reading"] == "paper-fault" and r["controller"] == c)
        assert row["tuned"]["status"] == want["status"]
        if want["status"] == "ok":
            assert row["tuned"]["rmse_3d"] == want["metrics"]["after_transient"]["rmse_3d"]
    assert any(c["reading"] == "paper-fault" for c in doc["tuned"]["claims"])
    assert "Tuned with equal effort" in (out / "index.html").read_text()
