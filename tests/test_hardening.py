"""Extreme but valid scenarios, interrupts, output folders, determinism of the store."""

import csv
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ftcanalysis.analysis.cached import check, linear_numbers
from ftcanalysis.cli import main
from ftcanalysis.metrics import METRIC_NAMES
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import STATUS, compare

ROOT = Path(__file__).resolve().parents[1]

EXTREMES = {
    "no thrust": ["faults.rho=[0.0, 1.0, 1.0, 1.0]"],
    "no roll moment": ["faults.rho=[1.0, 0.0, 1.0, 1.0]"],
    "no yaw moment": ["faults.rho=[1.0, 1.0, 1.0, 0.0]"],
    "all dead": ["faults.rho=[0.0, 0.0, 0.0, 0.0]"],
    "huge biases": ["faults.bias=[1e6, 1e4, -1e4, 1e5]"],
    "huge disturbance": ["disturbance_scale=1e8"],
    "large dt": ["dt=4.0"],
    "long flight": ["duration=3000.0", "dt=0.01"],
    "late fault": ["faults.onset=35.0", "faults.bias_units='input'"],
    "tiny vehicle": ["vehicle.mass=1e-3", "vehicle.Ix=1e-7", "vehicle.Iy=1e-7",
                     "vehicle.Iz=1e-7"],
    "printed observer": ["controllers.ndo-smc.observer.sign='printed'"],
    "wild gains": ["controllers.smc.position.eps=1e3", "controllers.pid.attitude.kp=1e6",
                   "controllers.ndo-smc.observer.attitude.R=1e3"],
}


@pytest.mark.parametrize("name", sorted(EXTREMES))
def test_extreme_scenarios_end_ok_or_diverged_with_finite_metrics(name):
    s = load_scenario("paper-fault-accel", EXTREMES[name])
    r = compare(s, traces=False)
    for i in range(len(r)):
        assert r.status[i] in STATUS
        assert 0 <= r.t_end[i] <= s.duration + 1e-9
        if r.status[i] == "ok":
            for m in METRIC_NAMES:
                if not m.startswith(("overshoot", "settling", "rise", "rotor_")):
                    assert np.isfinite(r.metrics[m][i]), (name, r.controllers[i], m)
        json.dumps(r.run_json(i), allow_nan=True)


@pytest.mark.parametrize("name", ["no thrust", "all dead", "huge biases", "tiny vehicle",
                                  "printed observer"])
def test_extreme_scenarios_through_the_analyses(name):
    s = load_scenario("paper-fault-accel", EXTREMES[name])
    doc = check(s, use_cache=False)
    assert all(isinstance(c["holds"], bool) for c in doc["conditions"])
    lin = linear_numbers(s, use_cache=False)
    assert set(lin["loops"]) == {"x", "y", "z", "roll", "pitch", "yaw"}


def _cli(*args):
    return [sys.executable, str(ROOT / "cli.py"), *args]


@pytest.mark.slow
def test_sigint_during_report_leaves_the_previous_page(tmp_path):
    out = tmp_path / "report"
    args = ["report", "--scenario", "paper-fault", "--set", "duration=4.0", "--out", str(out)]
    assert subprocess.run(_cli(*args), cwd=ROOT, capture_output=True).returncode == 0
    previous = (out / "index.html").read_bytes()
    # the events: the report's own progress lines; plotting (about a second) follows each
    for stage in ("simulating", "symbolic conditions", "linear analysis", "plotting"):
        proc = subprocess.Popen(_cli(*args, "--set", "seed=3"), cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        for line in proc.stderr:
            if stage in line:
                break
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130, (stage, err)
        assert "interrupted" in err and "Traceback" not in err
        assert (out / "index.html").read_bytes() == previous
        json.loads((out / "metrics.json").read_text())
        assert not list(out.glob(".tmp-*"))


#: 600 runs of 20 s (about 5 s on one core): long enough to be interrupted twice, chunk by chunk.
SWEEP = """name = "interrupt"
base = "paper-fault-accel"
controllers = ["pid", "smc", "ndo-smc"]
[set]
duration = 20.0
[axes]
"faults.rho[1]" = { linspace = [0.3, 1.0, 200] }
"""


def _wait_for_rows(path, more_than, proc):
    """Poll the store (read-only) until it holds more than ``more_than`` runs; the run count."""
    while True:
        assert proc.poll() is None, "the sweep ended before it could be interrupted"
        try:
            db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=0.1)
            try:
                n = db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            finally:
                db.close()
        except sqlite3.Error:               # not created yet, or its table not yet
            n = 0
        if n > more_than:
            return n
        time.sleep(0.02)


def _table(path):
    db = sqlite3.connect(path)
    try:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        return sorted(db.execute("SELECT * FROM runs").fetchall())
    finally:
        db.close()


@pytest.mark.slow
@pytest.mark.parametrize("executor", ["local", "process"])
def test_sigint_during_sweep_then_resume(tmp_path, executor):
    path = tmp_path / "s.toml"
    path.write_text(SWEEP)
    ref = tmp_path / "ref"
    assert main(["sweep", str(path), "--out", str(ref), "--executor", "local"]) == 0
    out = tmp_path / "out"
    args = ["sweep", str(path), "--out", str(out), "--executor", executor, "--chunk-size", "4",
            "-q"]
    stored = 0
    for extra in ([], ["--resume"]):
        proc = subprocess.Popen(_cli(*args, *extra), cwd=ROOT, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        # the event: another chunk is in the store (so the sweep runs, and has runs left)
        stored = _wait_for_rows(out / "results.sqlite", stored, proc)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130, err
        assert "Traceback" not in err and "interrupted" in err
        stored = len(_table(out / "results.sqlite"))         # sound at every interruption
        assert stored < 600
    done = subprocess.run(_cli(*args, "--resume"), cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert _table(out / "results.sqlite") == _table(ref / "results.sqlite")
    assert (out / "results.csv").read_bytes() == (ref / "results.csv").read_bytes()


def test_output_folder_with_other_files_needs_force(tmp_path, capsys):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "thesis.tex").write_text("keep me")
    base = ["simulate", "--scenario", "paper-nominal", "--controller", "pid", "--set",
            "duration=0.5", "--out", str(folder)]
    assert main(base) == 2
    assert "use --force" in capsys.readouterr().err
    assert not (folder / "traces.csv").exists()
    assert main(base + ["--force"]) == 0
    assert (folder / "thesis.tex").read_text() == "keep me"
    assert main(["report", "--scenario", "paper-nominal", "--set", "duration=0.5", "--out",
                 str(folder)]) == 2
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main(base[:-1] + [str(afile)]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_interrupt_message_and_code(monkeypatch, capsys):
    import ftcanalysis.cli as cli

    def boom(args):
        raise KeyboardInterrupt

    monkeypatch.setitem(cli._COMMANDS, "compare", boom)
    assert main(["compare", "--scenario", "paper-nominal"]) == 130
    assert "interrupted" in capsys.readouterr().err


def test_an_interrupt_that_breaks_a_lock_is_still_an_interrupt(monkeypatch, capsys):
    """A KeyboardInterrupt inside a lock's wait can come out as "release unlocked lock"
    (seen when Ctrl-C reached a sweep while its kernel threads started): exit 130 as for the
    interrupt itself; any other RuntimeError stays an error."""
    import ftcanalysis.cli as cli

    def broken_lock(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise RuntimeError("release unlocked lock") from None

    def plain(args):
        raise RuntimeError("something else")

    monkeypatch.setitem(cli._COMMANDS, "compare", broken_lock)
    assert main(["compare", "--scenario", "paper-nominal"]) == 130
    assert "interrupted" in capsys.readouterr().err
    monkeypatch.setitem(cli._COMMANDS, "compare", plain)
    with pytest.raises(RuntimeError, match="something else"):
        main(["compare", "--scenario", "paper-nominal"])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_while_the_kernel_threads_start_comes_after_they_started(monkeypatch, sig):
    """The signal is sent from inside each thread's ``start``; it is raised once every thread
    has started (under the CLI's handlers: KeyboardInterrupt for both), and the handlers of
    before are back."""
    import threading

    import numba

    import ftcanalysis.cli as cli
    from ftcanalysis.simulator import _run_calls

    started, original = [], threading.Thread.start

    def start(self):
        if self.name == "ftc-kernel":
            os.kill(os.getpid(), sig)
            started.append(self)
        original(self)

    monkeypatch.setattr(threading.Thread, "start", start)
    before = signal.getsignal(signal.SIGTERM)
    signal.signal(signal.SIGTERM, cli._interrupt)
    try:
        runs = np.zeros((4, 1))
        with pytest.raises(KeyboardInterrupt):
            _run_calls([(lambda *views: None, 4, [runs], [], [])])
        assert len(started) == min(4, numba.get_num_threads())
        assert all(t.ident is not None for t in started)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        assert signal.getsignal(signal.SIGTERM) is cli._interrupt
    finally:
        signal.signal(signal.SIGTERM, before)


def test_help_exits_0_and_usage_errors_are_one_line(capsys):
    assert main(["--help"]) == 0
    assert main(["simulate", "--scenario"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "expected one argument" in err


def test_nothing_is_evaluated_from_input(tmp_path, capsys):
    marker = tmp_path / "pwned"
    payload = f"__import__('os').system('touch {marker}')"
    assert main(["simulate", "--scenario", "paper-nominal", "--controller", "pid", "--set",
                 f"duration={payload}"]) == 2
    assert not marker.exists()
    capsys.readouterr()


def test_cache_folders_of_old_sources_are_pruned(tmp_path, monkeypatch):
    from ftcanalysis import _cache

    monkeypatch.setenv("FTC_CACHE_DIR", str(tmp_path))
    stale, recent = tmp_path / "check-0123456789abcdef", tmp_path / "check-aaaaaaaaaaaaaaaa"
    stale.mkdir()
    recent.mkdir()
    month_ago = time.time() - 40 * 86400
    os.utime(stale, (month_ago, month_ago))
    current = _cache.cache_dir("check")
    assert Path(current).name == f"check-{_cache.source_hash()}"
    assert not stale.exists() and recent.exists()


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--scenario", "paper-nominal", "--controller", "pid", "--set", "dt=5e-324"],
     "dt: duration / dt must be at most 20000000 steps (got inf)"),
    (["simulate", "--scenario", "paper-nominal", "--controller", "pid", "--set",
      "duration=1e300"], "duration / dt must be at most"),
    (["simulate", "--scenario", "paper-nominal", "--controller", "pid", "--out", "OUT",
      "--trace-every", "99999999999999999999"], "--trace-every: must be within [1, 1000000000]"),
])
def test_numeric_extremes_of_the_command_line_exit_2(argv, message, tmp_path, capsys):
    """Each of these raised a traceback (OverflowError, numba TypingError) before."""
    argv = [str(tmp_path / "out") if a == "OUT" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_huge_sweep_seed_is_refused_before_any_run(tmp_path, capsys):
    """It overflowed SQLite's integers after the runs, leaving a store that blocked the next run;
    a scenario's own seed is bounded likewise (it becomes a sweep's seed)."""
    path = tmp_path / "s.toml"
    path.write_text('name = "s"\nseed = 99999999999999999999\n[axes]\n"faults.rho[1]" = [1.0]\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "seed: must be within [0, 4611686018427387904]" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert main(["simulate", "--scenario", "paper-nominal", "--controller", "pid", "--set",
                 "seed=99999999999999999999"]) == 2
    assert "seed: must be within [0, 9.22337e+18]" in capsys.readouterr().err


def test_user_strings_cannot_drive_the_terminal(tmp_path, capsys):
    """A scenario name with ESC[2J (clear screen), an OSC title sequence and an RTL override
    used to reach the terminal raw."""
    path = tmp_path / "evil.toml"
    path.write_text('name = "a\\u001b[2Jb"\ndescription = "\\u001b]0;title\\u0007 \\u202eevil"\n'
                    "duration = 1.0\n")
    assert main(["compare", "--scenario", str(path), "--controllers", "pid"]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\u202e" not in out and "\x07" not in out
    assert "a\\x1b[2Jb" in out and "\\u202eevil" in out
    assert main(["compare", "--scenario", str(path), "--controllers", "pid", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scenario"] == "a\x1b[2Jb"   # JSON: exact


def test_formula_cells_are_neutralised_in_results_csv(tmp_path, capsys):
    """String axis values that a spreadsheet would run (OWASP CSV injection)."""
    path = tmp_path / "csv.toml"
    path.write_text('name = "csv"\ncontrollers = ["pid"]\n[set]\nduration = 1.0\n[axes]\n'
                    '"description" = ["=HYPERLINK(\\"http://x\\")", "+cmd|\' /C calc\'!A0", '
                    '"@SUM(1)", "-2+3", "plain"]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--executor", "local",
                 "--format", "json"]) == 0
    capsys.readouterr()
    with open(out / "results.csv", newline="") as fh:
        cells = [row["description"] for row in csv.DictReader(fh)]
    assert cells == ["'=HYPERLINK(\"http://x\")", "'+cmd|' /C calc'!A0", "'@SUM(1)", "'-2+3",
                     "plain"]
    # numbers keep their sign
    with open(out / "results.csv", newline="") as fh:
        assert all(not r["t_end"].startswith("'") for r in csv.DictReader(fh))


# --- second pass (issue 15): inputs that are not files, stores, schedulers, extremes -------

SMALL_SWEEP = ('name = "h"\nbase = "paper-fault-accel"\ncontrollers = ["pid"]\n[set]\n'
         'duration = 1.0\n[axes]\n"faults.rho[1]" = [0.5, 1.0]\n')


def _one_error_line(capsys, code):
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) >= 1 and "Traceback" not in "\n".join(err), err
    return err


def test_deep_nesting_is_an_error_not_a_recursion_traceback(tmp_path, capsys):
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 600 + "]" * 600 + "\n")
    err = _one_error_line(capsys, main(["simulate", "--scenario", str(path), "--controller",
                                        "pid"]))
    assert err == [f"{path}: arrays or tables nested too deep"]
    err = _one_error_line(capsys, main(["sweep", str(path), "--out", str(tmp_path / "o")]))
    assert "nested too deep" in err[0] and not (tmp_path / "o").exists()


def test_devices_and_fifos_are_not_read(tmp_path, capsys):
    """/dev/zero would be read until memory runs out and a FIFO would block: neither is a
    regular file, which is said at once (as a scenario, as a sweep file and as a base)."""
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    for path in ("/dev/zero", str(fifo)):
        err = _one_error_line(capsys, main(["simulate", "--scenario", path, "--controller",
                                            "pid"]))
        assert err == [f"{path}: not a regular file"]
        err = _one_error_line(capsys, main(["sweep", path, "--out", str(tmp_path / "o")]))
        assert err == [f"{path}: not a regular file"]
    child = tmp_path / "child.toml"
    child.write_text('name = "c"\nbase = "/dev/zero"\n')
    err = _one_error_line(capsys, main(["simulate", "--scenario", str(child), "--controller",
                                        "pid"]))
    assert any("base:" in line for line in err)
    big = tmp_path / "big.toml"
    big.write_text("# " + "x" * (5 * 2**20) + "\n")
    err = _one_error_line(capsys, main(["simulate", "--scenario", str(big), "--controller",
                                        "pid"]))
    assert "a scenario or sweep file may have at most" in err[0]


def test_random_bytes_as_the_store_with_resume(tmp_path, capsys):
    sweep = tmp_path / "h.toml"
    sweep.write_text(SMALL_SWEEP)
    out = tmp_path / "out"
    out.mkdir()
    (out / ".ftcanalysis.json").write_text("{}")      # a folder the toolkit wrote
    (out / "results.sqlite").write_bytes(np.random.default_rng(0).bytes(4096))
    err = _one_error_line(capsys, main(["sweep", str(sweep), "--out", str(out), "--resume"]))
    assert err[0].startswith(f"{out / 'results.sqlite'}: not a results store")


def test_a_second_sweep_on_a_store_in_use_gets_a_lock_message(tmp_path, capsys):
    """The test holds the store's lock as a running sweep would (no race: the lock is taken
    before the second sweep starts)."""
    from ftcanalysis.batch.store import store_lock

    sweep = tmp_path / "h.toml"
    sweep.write_text(SMALL_SWEEP)
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--executor", "local", "-q"]) == 0
    capsys.readouterr()
    before = (out / "results.sqlite").read_bytes()
    held = store_lock(str(out / "results.sqlite"))
    try:
        for flag in ("--resume", "--force"):
            err = _one_error_line(capsys, main(["sweep", str(sweep), "--out", str(out), flag,
                                                "--executor", "local"]))
            assert err == [f"{out / 'results.sqlite'}: in use by another running sweep (wait "
                           "for it to end, or choose another --out)"]
    finally:
        held.close()
    assert (out / "results.sqlite").read_bytes() == before       # --force deleted nothing


def test_resume_refuses_a_store_of_another_version(tmp_path, capsys):
    sweep = tmp_path / "h.toml"
    sweep.write_text(SMALL_SWEEP)
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--executor", "local", "-q"]) == 0
    db = sqlite3.connect(out / "results.sqlite")
    with db:
        db.execute("UPDATE meta SET value = '0123456789abcdef' WHERE key = 'source'")
    db.close()
    capsys.readouterr()
    err = _one_error_line(capsys, main(["sweep", str(sweep), "--out", str(out), "--resume"]))
    assert "written by another version of ftcanalysis" in err[0] and "0123456789ab" in err[0]
    assert main(["sweep", str(sweep), "--out", str(out), "--force", "--executor", "local",
                 "-q"]) == 0


@pytest.mark.parametrize("override", ["vehicle.mass=1e-12",
                                      "controllers.pid.position.kp=1e308"])
def test_numerically_extreme_values_give_not_computable_entries(override, capsys):
    code = main(["linear", "--scenario", "paper-nominal", "--set", override, "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    notes = [m["note"] for by in doc["loops"].values() for m in by.values()
             if not m["linear_model"]]
    assert notes and all(n.startswith("not computable (") for n in notes)


@pytest.mark.slow
@pytest.mark.parametrize("override", ["controllers.ndo-smc.observer.attitude.R=1e308",
                                      "controllers.ndo-smc.observer.position.a1=5e-324",
                                      "controllers.ndo-smc.attitude.alpha=1e12"])
def test_extreme_observer_and_smc_gains_through_check_and_report(override, tmp_path, capsys):
    """These raised LinAlgError (roots of an infinite polynomial), brentq's ValueError and
    OverflowError in ``check``, ``linear`` and ``report``. Now the conditions that cannot be
    evaluated fail saying "not computable", and the report is written."""
    assert main(["check", "--scenario", "paper-fault", "--set", override, "--json"]) == 1
    doc = json.loads(capsys.readouterr().out)
    broken = [c for c in doc["conditions"] if "note" in c["values"]]
    assert broken and all(not c["holds"] and "not computable (" in c["detail"] for c in broken)
    out = tmp_path / "r"
    assert main(["report", "--scenario", "paper-fault", "--scenario", "paper-fault-printed",
                 "--set", "duration=1.0", "--set", override, "--out", str(out), "-q"]) == 0
    assert "not computable (" in (out / "index.html").read_text()


@pytest.mark.slow
def test_bad_dask_schedulers_end_in_one_line_and_leave_nothing(tmp_path, capsys):
    """Not an address; a closed port; a server that answers HTTP (speaks only when spoken
    to): each is exit 2 with one line, within the connect timeout, and no output folder."""
    pytest.importorskip("distributed")
    import socket
    import threading

    sweep = tmp_path / "h.toml"
    sweep.write_text(SMALL_SWEEP)
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    silent = f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    closed = socket.socket()
    closed.bind(("127.0.0.1", 0))
    refused = f"tcp://127.0.0.1:{closed.getsockname()[1]}"
    closed.close()
    stop = threading.Event()
    threading.Thread(target=lambda: stop.wait(30), daemon=True).start()
    cases = {"not a url!!": "is not a dask scheduler address",
             refused: "no dask scheduler at",
             silent: "sent nothing within"}
    try:
        for address, message in cases.items():
            out = tmp_path / f"out{len(message)}"
            err = _one_error_line(capsys, main(["sweep", str(sweep), "--out", str(out),
                                                "--executor", "dask", "--scheduler",
                                                address]))
            assert message in err[-1] and not out.exists(), (address, err)
    finally:
        stop.set()
        listener.close()


@pytest.mark.parametrize("text,message", [
    ('[axes]\n"faults.rho[0]" = { linspace = [0.1, 1, 1000] }\n'
     '"faults.rho[1]" = { linspace = [0.1, 1, 1000] }\n'
     '"faults.rho[2]" = { linspace = [0.1, 1, 1000] }\n',
     "axes: 3000000000 runs; at most 5000000 (1000000000 cases x 1 seeds x 3 controllers)"),
    ('samples = 1000000000\n[axes]\n"faults.rho[0]" = [0.5, 1.0]\n',
     "samples: 3000000000 runs; at most 5000000"),
    ('[axes]\n"faults.rho[0]" = { linspace = [0.1, 1, 1e12] }\n',
     "axes.faults.rho[0].linspace: count 1000000000000: at most 5000000 values"),
])
def test_sweep_sizes_are_checked_before_anything_is_built(tmp_path, capsys, text, message):
    """The cap is checked on the axes' lengths, before cases are built or values validated:
    each of these ends at once (they used to build 1e9 cases or allocate 7 TiB)."""
    import resource

    path = tmp_path / "big.toml"
    path.write_text('name = "big"\nbase = "paper-nominal"\n' + text)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    err = _one_error_line(capsys, main(["sweep", str(path), "--out", str(tmp_path / "o")]))
    assert err == [f"{path}: {message}"] or err[0].startswith(f"{path}: {message}")
    grown_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kib < 200 * 1024 and not (tmp_path / "o").exists()


def test_an_axis_value_checks_only_the_table_it_changes(tmp_path, monkeypatch):
    """Validating a value of ``faults.rho[1]`` checks the ``faults`` table, not the whole
    scenario again: 14 scalar checks per value (111 before, about 0.5 ms a value). Counted, not
    timed. A bad value is still found and named."""
    import ftcanalysis._config as config
    from ftcanalysis.batch import load_sweep

    calls = []
    scalar = config._check_scalar
    monkeypatch.setattr(config, "_check_scalar", lambda *a: calls.append(1) or scalar(*a))
    path = tmp_path / "many.toml"
    counts = []
    for n in (1, 501):
        path.write_text('base = "paper-fault"\n[axes]\n'
                        f'"faults.rho[1]" = {{ linspace = [0.1, 1.0, {n}] }}\n')
        calls.clear()
        load_sweep(path)
        counts.append(len(calls))
    assert (counts[1] - counts[0]) / 500 <= 20, counts
    path.write_text('base = "paper-fault"\n[axes]\n"faults.rho[1]" = [0.5, -1.0]\n')
    with pytest.raises(config.ConfigError, match=r"axes\.faults\.rho\[1\]: faults\.rho"):
        load_sweep(path)


def test_many_disturbances_and_huge_traces_are_refused_before_allocation(tmp_path, capsys):
    many = tmp_path / "many.toml"
    many.write_text('name = "m"\n' + '[[disturbances]]\nchannel = "x"\nkind = "sine"\n'
                    'amplitude = 0.1\nomega = 1.0\n' * 1001)
    err = _one_error_line(capsys, main(["simulate", "--scenario", str(many), "--controller",
                                        "pid"]))
    assert err == [f"{many}: disturbances: 1001 entries; at most 1000"]
    out = tmp_path / "t"
    err = _one_error_line(capsys, main(["simulate", "--scenario", "paper-nominal",
                                        "--controller", "pid", "--set", "duration=20000",
                                        "--trace-every", "1", "--out", str(out)]))
    assert err[0].startswith("traces: 1 runs x 20000001 rows x ") and "GiB" in err[0]
    assert "--trace-every " in err[0] and not out.exists()


def test_traces_csv_is_streamed_in_blocks(tmp_path):
    """The CSV is written a block of rows at a time (same bytes as one string)."""
    from ftcanalysis.simulator import simulate

    r = simulate(load_scenario("paper-nominal", ["duration=50.0"]), "pid", traces=True,
                 trace_every=1)
    r.to_csv(tmp_path / "a.csv")
    lines = (tmp_path / "a.csv").read_text().splitlines()
    assert len(lines) == 50_002 and lines[0].split(",")[0] == "t"
    assert lines[20_001].split(",")[0] == "20.0" and lines[-1].split(",")[0] == "50.0"


def test_an_existing_folder_is_ours_only_with_the_marker(tmp_path, capsys):
    """A folder holding only an index.html that the toolkit did not write is not overwritten
    without --force; a folder the toolkit wrote (with its marker) is."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "index.html").write_text("<p>my own page</p>")
    err = _one_error_line(capsys, main(["report", "--scenario", "paper-nominal", "--set",
                                        "duration=1.0", "--out", str(mine)]))
    assert "did not write there (index.html)" in err[0] and "--force" in err[0]
    assert (mine / "index.html").read_text() == "<p>my own page</p>"
    out = tmp_path / "ours"
    args = ["simulate", "--scenario", "paper-nominal", "--controller", "pid", "--set",
            "duration=1.0", "--out", str(out)]
    assert main(args) == 0 and (out / ".ftcanalysis.json").is_file()
    assert json.loads((out / ".ftcanalysis.json").read_text())["command"] == "ftc simulate"
    assert main(args) == 0                                    # ours: written again


def test_report_keeps_files_it_did_not_write(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["report", "--scenario", "paper-nominal", "--set", "duration=1.0", "--out",
            str(out), "-q"]
    assert main(args) == 0
    (out / ".tmp-notes.txt").write_text("mine")
    assert main(args) == 0
    assert (out / ".tmp-notes.txt").read_text() == "mine"


def test_a_store_symlink_is_replaced_not_followed(tmp_path, capsys):
    """A dangling results.sqlite link would have put the store at its target."""
    sweep = tmp_path / "h.toml"
    sweep.write_text(SMALL_SWEEP)
    out = tmp_path / "out"
    out.mkdir()
    (out / ".ftcanalysis.json").write_text("{}")
    target = tmp_path / "elsewhere.sqlite"
    os.symlink(target, out / "results.sqlite")
    err = _one_error_line(capsys, main(["sweep", str(sweep), "--out", str(out), "--resume"]))
    assert "is a symbolic link" in err[0]
    assert main(["sweep", str(sweep), "--out", str(out), "--executor", "local", "-q"]) == 0
    assert not target.exists() and not os.path.islink(out / "results.sqlite")
    assert (out / "results.sqlite").is_file()


def test_text_axis_values_are_not_mathtext(tmp_path, capsys):
    """A description axis value "$\\frac{a$" used to stop the sweep page after the runs (a
    matplotlib mathtext parse error); it is drawn as text."""
    sweep = tmp_path / "d.toml"
    sweep.write_text('name = "d"\nbase = "paper-nominal"\ncontrollers = ["pid"]\n[set]\n'
                     'duration = 1.0\n[axes]\ndescription = ["$\\\\frac{a$", "plain"]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--executor", "local", "-q"]) == 0
    assert "frac{a" in (out / "index.html").read_text()


def _cpu_seconds(pid):
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_long_compiled_run_stops_on_a_signal(sig):
    """SIGINT and SIGTERM stop one long compiled run (a 20,000 s flight, about 15 s of kernel)
    within 3 s with exit code 130. The signal is sent once the process has spent 2.5 s of CPU
    (import and kernel loading take about 1 s with the cache warm): the kernel is running."""
    cmd = [sys.executable, str(ROOT / "cli.py"), "simulate", "--scenario", "paper-nominal",
           "--controller", "ndo-smc"]
    subprocess.run(cmd + ["--set", "duration=1.0"], cwd=ROOT, check=True, capture_output=True)
    proc = subprocess.Popen(cmd + ["--set", "duration=20000"], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        while proc.poll() is None and _cpu_seconds(proc.pid) < 2.5 and time.time() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before the signal"
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=3)
    finally:
        proc.kill()
    assert proc.returncode == 130 and "interrupted" in err


def _file_limit(limit):
    """preexec_fn: files larger than ``limit`` bytes cannot be written (EFBIG, as on a full
    disk) instead of the process being killed by SIGXFSZ."""
    import resource

    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@pytest.mark.slow
def test_a_full_disk_is_one_line_and_the_store_stays_resumable(tmp_path):
    sweep = tmp_path / "df.toml"
    sweep.write_text('name = "df"\nbase = "paper-fault-accel"\nseeds = 2\n[set]\n'
                     'duration = 1.0\n[axes]\n"faults.rho[1]" = { linspace = [0.1, 1.0, 20] }\n')
    cmd = [sys.executable, str(ROOT / "cli.py"), "sweep", str(sweep), "--executor", "local",
           "-q", "--chunk-size", "8"]
    ref = tmp_path / "ref"
    subprocess.run(cmd + ["--out", str(ref)], check=True, capture_output=True)   # warm cache
    out = tmp_path / "out"
    p = subprocess.run(cmd + ["--out", str(out)], preexec_fn=_file_limit(64 * 1024),
                       capture_output=True, text=True)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert lines[0].startswith(f"{out / 'results.sqlite'}: cannot write the results (")
    assert "rollback" not in lines[0]
    again = subprocess.run(cmd + ["--out", str(out), "--resume"], capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    rows = [sorted(sqlite3.connect(d / "results.sqlite").execute("SELECT * FROM runs"))
            for d in (ref, out)]
    assert rows[0] == rows[1] and len(rows[0]) == 120


@pytest.mark.slow
def test_a_report_that_cannot_finish_leaves_the_previous_pair(tmp_path):
    """index.html (about 0.6 MB here) cannot be written under a 0.3 MB file limit, metrics.json
    (about 45 kB) can: neither is replaced, so the page and its numbers still match."""
    out = tmp_path / "out"
    cmd = [sys.executable, str(ROOT / "cli.py"), "report", "--scenario", "paper-fault", "--set",
           "duration=1.0", "--out", str(out), "-q"]
    subprocess.run(cmd, check=True, capture_output=True)
    before = {n: (out / n).read_bytes() for n in ("index.html", "metrics.json")}
    p = subprocess.run(cmd + ["--set", "seed=7", "--set", "faults.rho[1]=0.9"],
                       preexec_fn=_file_limit(300 * 1024), capture_output=True, text=True)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert {n: (out / n).read_bytes() for n in before} == before
    assert not list(out.glob(".tmp-*"))


@pytest.mark.slow
def test_a_full_cache_disk_compiles_in_memory_or_says_which_file(tmp_path):
    """A cold cache under a 64 kB file limit: the generated kernel (about 4 kB) and numba's
    index are written, numba's compiled code is not: one warning line, and the run's numbers
    are those of a normal run. Under a 1 kB limit the kernel's source itself cannot be written
    anywhere (neither the cache nor the temporary folder): exit 2, one line naming the file."""
    cmd = [sys.executable, str(ROOT / "cli.py"), "simulate", "--scenario", "paper-fault",
           "--controller", "pid", "--set", "duration=1.0", "--json"]
    env = {**os.environ, "FTC_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    normal = subprocess.run(cmd, capture_output=True, text=True, check=True)
    p = subprocess.run(cmd, env=env, preexec_fn=_file_limit(64 * 1024), capture_output=True,
                       text=True)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 0 and len(lines) == 1, p.stderr
    assert lines[0].startswith("ftc simulate: warning: cannot write numba's cache in ")
    assert "compiled for this process only" in lines[0]
    assert json.loads(p.stdout) == json.loads(normal.stdout)
    assert not list((tmp_path / "cache").rglob("*.tmp*"))
    p = subprocess.run(cmd, env={**env, "FTC_CACHE_DIR": str(tmp_path / "cold")},
                       preexec_fn=_file_limit(1024), capture_output=True, text=True)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(lines) == 1, p.stderr
    assert "cannot write the generated kernel (" in lines[0] and "kernel_" in lines[0]
    assert not list((tmp_path / "cold").rglob("*.tmp*"))
