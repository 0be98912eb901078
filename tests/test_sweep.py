"""``ftc sweep``: validation, the store, resume after SIGKILL, executors, crashed workers."""

import csv
import json
import shutil
import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ftcanalysis.batch import load_sweep, run_sweep
from ftcanalysis.cli import main

ROOT = Path(__file__).resolve().parents[1]

SMALL = """name = "small"
base = "paper-fault-accel"
controllers = ["pid", "smc", "ndo-smc"]
failure_threshold = 0.5
seeds = 2
[set]
duration = {duration}
disturbances = [{{ channel = "x", kind = "noise", amplitude = 0.2, band = 3.0 }}]
[axes]
"faults.rho[1]" = {{ linspace = [0.2, 1.0, {n}] }}
"faults.bias[1]" = [0.0, 0.1]
"""


def write(tmp_path, text, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def table(out):
    db = sqlite3.connect(out / "results.sqlite")
    try:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        return sorted(db.execute("SELECT * FROM runs").fetchall())
    finally:
        db.close()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted local run of the small sweep (3 s flights)."""
    tmp = tmp_path_factory.mktemp("ref")
    spec = load_sweep(write(tmp, SMALL.format(duration=3.0, n=5)))
    out = tmp / "out"
    outcome = run_sweep(spec, str(out), executor="local", chunk_size=4, html=False)
    assert outcome.ran == 5 * 2 * 2 * 3
    return table(out)


def test_results_csv_has_the_documented_columns(tmp_path, reference):
    spec = load_sweep(write(tmp_path, SMALL.format(duration=3.0, n=5)))
    out = tmp_path / "out"
    run_sweep(spec, str(out), executor="local", chunk_size=7)
    assert table(out) == reference
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 60
    for col in ("faults.rho[1]", "faults.bias[1]", "controller", "seed", "status", "rmse_x",
                "rmse_y", "max_error_z", "chattering_u1"):
        assert col in rows[0]
    assert {r["controller"] for r in rows} == {"pid", "smc", "ndo-smc"}
    html = (out / "index.html").read_text()
    assert "Fault-tolerance envelope" in html and "<svg" in html
    assert "Distribution (ECDF)" in html and "Clopper-Pearson" in html
    for name in ("results.csv", "results.sqlite", "summary.json"):
        assert f'href="{name}"' in html and (out / name).is_file()
    assert " from -" not in html and "no failure from" not in html
    assert "pid: " in html and ("no run fails" in html or "some run fails" in html)


def test_sigkill_then_resume_gives_the_uninterrupted_table(tmp_path):
    path = write(tmp_path, SMALL.format(duration=20.0, n=5))     # long enough to be caught
    ref_out = tmp_path / "ref"
    run_sweep(load_sweep(path), str(ref_out), executor="local", chunk_size=4, html=False)
    reference = table(ref_out)
    out = tmp_path / "out"
    cmd = [sys.executable, str(ROOT / "cli.py"), "sweep", str(path), "--out", str(out),
           "--executor", "local", "--chunk-size", "3"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline and _rows(out) < 12:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = table(out)
    assert 0 < len(partial) < len(reference)
    again = subprocess.run(cmd + ["--resume"], cwd=ROOT, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert table(out) == reference


@pytest.mark.slow
@pytest.mark.parametrize("executor", ["process", "dask"])
def test_executors_give_the_same_results(tmp_path, reference, executor):
    pytest.importorskip("distributed") if executor == "dask" else None
    spec = load_sweep(write(tmp_path, SMALL.format(duration=3.0, n=5)))
    out = tmp_path / executor
    run_sweep(spec, str(out), executor=executor, workers=2, chunk_size=5, html=False)
    assert table(out) == reference


def _children(pid):
    kids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and b"spawn_main" in cmdline:
            kids.append(int(entry))
    return kids


def _rows(out):
    try:
        db = sqlite3.connect(f"file:{out / 'results.sqlite'}?mode=ro", uri=True)
        try:
            return db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            db.close()
    except sqlite3.Error:
        return 0


@pytest.mark.slow
def test_a_killed_worker_loses_no_runs(tmp_path):
    text = SMALL.format(duration=40.0, n=20)
    path = write(tmp_path, text)
    ref_out = tmp_path / "ref"
    run_sweep(load_sweep(path), str(ref_out), executor="local", chunk_size=4, html=False)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, str(ROOT / "cli.py"), "sweep", str(path), "--out",
                             str(out), "--executor", "process", "--workers", "2",
                             "--chunk-size", "4"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    killed = None
    deadline = time.time() + 120
    while time.time() < deadline and killed is None and proc.poll() is None:
        kids = _children(proc.pid)
        if len(kids) >= 2 and _rows(out) >= 4:     # the workers are busy with chunks
            try:
                os.kill(kids[0], signal.SIGKILL)
                killed = kids[0]
            except ProcessLookupError:
                pass
        time.sleep(0.02)
    stdout, stderr = proc.communicate(timeout=300)
    assert killed is not None, "no worker process seen"
    assert proc.returncode == 0, stderr
    assert table(out) == table(ref_out)


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_workers_die_with_a_killed_sweep(tmp_path):
    """kill -9 of a process-pool sweep takes its workers with it, even in the middle of a long
    chunk (they used to finish it, re-parented, holding the caller's pipes). The chunks here
    are 30 runs of 2,000 s flights (tens of seconds each); the parent is killed once both
    workers have spent 1.5 s of CPU on them, and they must be gone within 5 s."""
    path = write(tmp_path, SMALL.format(duration=2000.0, n=5))
    proc = subprocess.Popen([sys.executable, str(ROOT / "cli.py"), "sweep", str(path), "--out",
                             str(tmp_path / "out"), "--executor", "process", "--workers", "2",
                             "--chunk-size", "30", "-q"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    kids = []
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        kids = _children(proc.pid)
        if len(kids) >= 2 and all(_cpu(k) > 1.5 for k in kids):
            break
        time.sleep(0.05)
    assert len(kids) >= 2 and proc.poll() is None, "no busy worker processes seen"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(k) for k in kids):
        time.sleep(0.05)
    alive = [k for k in kids if _alive(k)]
    for k in alive:
        os.kill(k, signal.SIGKILL)
    assert not alive


def _cpu(pid):
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


BAD = {
    "unknown top-level key": ('name = "b"\ncontroller = ["pid"]\n', "b.toml: controller: "
                              "unknown key; did you mean 'controllers'?"),
    "empty axis": ('name = "b"\n[axes]\n"faults.rho[1]" = []\n',
                   "b.toml: axes.faults.rho[1]: axis is empty"),
    "bad range": ('name = "b"\n[axes]\n"faults.rho[1]" = { linspace = [0.1, 1.0, 0] }\n',
                  "b.toml: axes.faults.rho[1].linspace: must be [start, stop, count]"),
    "bad form": ('name = "b"\n[axes]\n"faults.rho[1]" = { linspcae = [0.1, 1.0, 3] }\n',
                 "did you mean 'linspace'?"),
    "out of range value": ('name = "b"\n[axes]\n"faults.rho[1]" = [0.5, 1.5]\n',
                           "b.toml: axes.faults.rho[1]: faults.rho[1]: must be within [0, 1]"),
    "unknown axis key": ('name = "b"\n[axes]\n"faults.rhoo[1]" = [0.5]\n',
                         "b.toml: axes.faults.rhoo[1]: unknown key rhoo; did you mean 'rho'?"),
    "unknown controller": ('name = "b"\ncontrollers = ["pid", "lqr"]\n',
                           "b.toml: controllers[1]: unknown controller 'lqr'"),
    "bad base": ('name = "b"\nbase = "paper-faul"\n', "b.toml: base: 'paper-faul' is not"),
    "bad set": ('name = "b"\n[set]\ndt = -1.0\n', "b.toml: set.dt: must be > 0"),
    "not a slug": ('name = "../up"\n', "b.toml: name: must be a plain name"),
    "bad seeds": ('name = "b"\nseeds = 0\n', "b.toml: seeds: must be >= 1"),
    "syntax": ('name = "b\n', "b.toml: not valid TOML"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_sweep_files_exit_2_and_write_nothing(tmp_path, capsys, case):
    text, message = BAD[case]
    path = write(tmp_path, text, "b.toml")
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err, err
    assert all(line.startswith(str(path)) for line in err.strip().splitlines())
    assert not out.exists()


def test_existing_store_needs_resume_or_force_and_the_same_sweep(tmp_path, capsys):
    path = write(tmp_path, SMALL.format(duration=1.0, n=2))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--executor", "local"]) == 0
    capsys.readouterr()
    assert main(["sweep", str(path), "--out", str(out), "--executor", "local"]) == 2
    assert "use --resume" in capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(out), "--executor", "local",
                 "--resume"]) == 0
    assert "(0 run now)" in capsys.readouterr().out
    other = write(tmp_path, SMALL.format(duration=1.0, n=3), "other.toml")
    assert main(["sweep", str(other), "--out", str(out), "--executor", "local",
                 "--resume"]) == 2
    assert "different sweep" in capsys.readouterr().err
    assert main(["sweep", str(other), "--out", str(out), "--executor", "local",
                 "--force", "--format", "csv"]) == 0
    assert capsys.readouterr().out.count("\n") == 1 + 3 * 2 * 2 * 3


def test_random_samples_of_the_axes_are_seeded(tmp_path):
    text = SMALL.format(duration=1.0, n=5) + ""
    text = text.replace('seeds = 2', 'seeds = 2\nsamples = 7\nsample_seed = 3')
    a = load_sweep(write(tmp_path, text, "a.toml"))
    b = load_sweep(write(tmp_path, text, "b.toml"))
    assert len(a.cases) == 7 and a.cases == b.cases
    rho = set(dict(a.axes)["faults.rho[1]"])
    assert all(case[0] in rho and case[1] in (0.0, 0.1) for case in a.cases)
    c = load_sweep(write(tmp_path, text.replace("sample_seed = 3", "sample_seed = 4"), "c.toml"))
    assert c.cases != a.cases


def test_shipped_sweeps_are_valid():
    for name in ("roll-effectiveness", "bias-grid", "monte-carlo"):
        spec = load_sweep(ROOT / "sweeps" / f"{name}.toml")
        assert spec.runs()


def test_summary_statistics_against_numpy_and_scipy(tmp_path):
    """Failure rate, mean / median / CVaR95 and the CIs over seeds, recomputed from the CSV."""
    import numpy as np
    from scipy import stats

    spec = load_sweep(write(tmp_path, SMALL.format(duration=3.0, n=5)))
    out = run_sweep(spec, str(tmp_path / "out"), executor="local", html=False)
    with open(out.csv, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for ctrl, doc in out.summary["controllers"].items():
        mine = [r for r in rows if r["controller"] == ctrl]
        rmse = np.array([np.sqrt(sum(float(r[f"rmse_{c}"]) ** 2 for c in "xyz")) for r in mine])
        ok = np.array([r["status"] == "ok" for r in mine])
        failed = ~ok | (rmse > spec.failure_threshold)
        assert doc["failure_rate"] == pytest.approx(failed.mean())
        vals = np.sort(rmse[ok])
        assert doc["rmse_mean"] == pytest.approx(vals.mean(), rel=1e-12)
        assert doc["rmse_median"] == pytest.approx(np.median(vals), rel=1e-12)
        tail = vals[int(np.floor(0.95 * len(vals))):]
        assert doc["rmse_cvar95"] == pytest.approx(tail.mean(), rel=1e-12)
        seeds = sorted({int(r["seed"]) for r in mine})
        per_seed = [np.mean([rm for rm, r, k in zip(rmse, mine, ok) if k and int(r["seed"]) == s])
                    for s in seeds]
        lo, hi = stats.t.interval(0.95, len(seeds) - 1, loc=np.mean(per_seed),
                                  scale=stats.sem(per_seed))
        assert doc["rmse_mean_ci95"] == pytest.approx([lo, hi], rel=1e-9)
        # Clopper-Pearson from the beta quantiles (closed form at 0 and n failures)
        k, n = int(failed.sum()), len(failed)
        low = 0.0 if k == 0 else stats.beta.ppf(0.025, k, n - k + 1)
        high = 1.0 if k == n else stats.beta.ppf(0.975, k + 1, n - k)
        assert doc["failure_rate_ci95"] == pytest.approx([low, high], rel=1e-9, abs=1e-12)


def test_failure_interval_of_none_and_all_failed_is_not_a_point():
    """0 of 60 and 60 of 60 failed: the exact interval is [0, 1 - 0.025^(1/60)] and
    [0.025^(1/60), 1], not "0 to 0" and "1 to 1"."""
    from ftcanalysis.batch.summary import _binomial_ci

    edge = 0.025 ** (1 / 60)
    assert _binomial_ci(0, 60) == pytest.approx([0.0, 1 - edge], rel=1e-9)
    assert _binomial_ci(60, 60) == pytest.approx([edge, 1.0], rel=1e-9)


@pytest.mark.parametrize("axes", [
    '"faults.rho[1]" = [0.05, 1.0]\n"faults.rho[01]" = [1.0]\n',
    '"faults.rho" = [[1.0, 1.0, 1.0, 1.0]]\n"faults.rho[1]" = [0.05]\n',
    '"faults.rho[1]" = [0.05]\n"faults" = [{ rho = [1.0, 1.0, 1.0, 1.0] }]\n',
])
def test_overlapping_axes_exit_2_naming_both(axes, tmp_path, capsys):
    """Two axes that set the same value: the later one used to win silently (results.csv then
    reported rho2 = 0.05 with the RMSE of rho2 = 1)."""
    path = tmp_path / "o.toml"
    path.write_text(f'name = "o"\nbase = "paper-fault-accel"\n[axes]\n{axes}')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sets what axes." in err[0] and not out.exists()
    first, second = re.findall(r'^"([^"]+)"', axes, flags=re.M)
    assert f"axes.{second}" in err[0] and f"axes.{first}" in err[0]


@pytest.mark.parametrize("name", ["/some/folder", "../../../escaped", "a/b", "..", " x"])
def test_sweep_names_are_never_paths(name, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "n.toml"
    path.write_text(f'name = {json.dumps(name)}\n[axes]\n"faults.rho[1]" = [1.0]\n')
    assert main(["sweep", str(path)]) == 2
    err = capsys.readouterr().err
    assert "name: must be a plain name" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["n.toml"]


def test_progress_counts_runs_not_chunks(tmp_path):
    """One chunk of 144 runs reports after every PROGRESS_STEP runs; its rows come in the
    order of its items, equal to those of the same chunk without progress and of the chunk's
    items in reverse order (the chunk simulates its runs grouped by controller)."""
    from ftcanalysis.batch.run import PROGRESS_STEP, run_chunk

    spec = load_sweep(write(tmp_path, SMALL.format(duration=0.2, n=12)))
    items = [(c, s, ctrl, spec.cases[c]) for c, s, ctrl in spec.runs()]
    assert len(items) == 144 and PROGRESS_STEP == 64
    told = []
    rows = run_chunk(spec.base, spec.axis_keys, items, progress=told.append)
    assert told == [64, 64, 16]
    k = len(spec.axis_keys)     # a row: case, the axis values, controller, seed, ...
    assert [(r[0], r[1 + k], r[2 + k]) for r in rows] == [(c, ctrl, s) for c, s, ctrl, _ in items]
    assert rows == run_chunk(spec.base, spec.axis_keys, items)
    assert rows == run_chunk(spec.base, spec.axis_keys, items[::-1])[::-1]


def test_a_process_sweep_compiles_first_only_the_kernels_the_cache_lacks(tmp_path,
                                                                         monkeypatch):
    """Before its workers start, a process sweep flies its controllers in its own process
    only when numba's disk cache lacks one of their kernels (it then compiles them there, and
    the workers load them); with every kernel cached it loads nothing (the workers do)."""
    from ftcanalysis import simulator
    from ftcanalysis.batch import run
    from ftcanalysis.kernel import Composition, build_kernel
    from ftcanalysis.scenarios import load_scenario

    spec = load_sweep(write(tmp_path, SMALL.format(duration=0.2, n=2)))
    items = [(c, s, ctrl, spec.cases[c]) for c, s, ctrl in spec.runs()]
    flown = []
    monkeypatch.setattr(run, "simulate", lambda scenarios, names, **kw: flown.append(names))
    simulator.simulate([load_scenario("paper-fault-accel", ["duration=0.01"])] * 3,
                       ["pid", "smc", "ndo-smc"])            # compiled or loaded here
    run._load_kernels(spec, items, ())
    assert flown == []
    missing = build_kernel(Composition("smc"))
    monkeypatch.setattr(simulator, "_needs_compiling", lambda kernel: kernel is missing)
    run._load_kernels(spec, items, ())
    assert flown == [["pid", "smc", "ndo-smc"]]


def test_progress_lines_when_stderr_is_not_a_terminal_and_quiet(tmp_path):
    """Piped stderr gets plain progress lines (runs done, rate, time left) and a last line at
    100 %; -q gives none. The default chunk size makes at least 4 chunks per worker."""
    from ftcanalysis.batch.run import default_chunk

    assert default_chunk(180, 2) == 23 and default_chunk(10_000, 2) == 64
    assert default_chunk(3, 2) == 1
    path = write(tmp_path, SMALL.format(duration=1.0, n=3))
    runs = []
    for quiet in (False, True):
        out = tmp_path / f"out-{quiet}"
        p = subprocess.run([sys.executable, str(ROOT / "cli.py"), "sweep", str(path),
                            "--executor", "local", "--out", str(out)] + (["-q"] if quiet else []),
                           capture_output=True, text=True, cwd=ROOT)
        assert p.returncode == 0, p.stderr
        runs.append([line for line in p.stderr.splitlines() if line.startswith("ftc sweep: ")])
    assert runs[0] and "runs (100 %)" in runs[0][-1] and runs[1] == []


def test_process_executor_from_a_script_without_a_main_guard(tmp_path):
    """Spawned workers import the script: without the guard the error says so, instead of
    blaming lost workers."""
    script = tmp_path / "noguard.py"
    sweep = str(write(tmp_path, SMALL.format(duration=1.0, n=2)))
    script.write_text("from ftcanalysis import load_sweep, run_sweep\n"
                      f"spec = load_sweep({sweep!r})\n"
                      "run_sweep(spec, 'out', 'process', workers=2, html=False, progress=False)\n")
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=600)
    assert p.returncode == 1
    assert "if __name__ == \"__main__\":" in p.stderr.strip().splitlines()[-1]
    assert "lost its worker" not in p.stderr


_PRELOAD = '''
"""Test preload: log every chunk a worker starts (one line: its first run's key)."""
import os
import ftcanalysis.batch.run as run

_original = run.run_chunk


def _logged(base, axis_keys, items, *args, **kwargs):
    case, seed, ctrl, _ = items[0]
    with open(os.environ["FTC_TEST_CHUNK_LOG"], "a") as fh:
        fh.write(f"{case} {seed} {ctrl}\\n")
    return _original(base, axis_keys, items, *args, **kwargs)


run.run_chunk = _logged
'''


@pytest.mark.slow
def test_dask_worker_killed_mid_sweep_recomputes_nothing_stored(tmp_path, reference):
    """A real scheduler and two workers; one is killed (SIGKILL) once rows are in the store.
    The sweep finishes on the other with the reference table, and no chunk whose rows were
    stored before the kill is computed again (each future is released once written). The
    scheduler holds no task but the chunks (the scenario table scattered once was lost with its
    last replica's worker and cancelled the sweep, 1 CI run in 2 this session)."""
    pytest.importorskip("distributed")
    dask = shutil.which("dask") or str(Path(sys.executable).parent / "dask")
    if not os.path.exists(dask):
        pytest.skip("the dask command is not installed")
    from distributed import Client

    log = tmp_path / "chunks.log"
    (tmp_path / "preload_log.py").write_text(_PRELOAD)
    env = {**os.environ, "FTC_TEST_CHUNK_LOG": str(log),
           "PYTHONPATH": os.pathsep.join([str(tmp_path), str(ROOT)])}
    sched_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([dask, "scheduler", "--scheduler-file", str(sched_file),
                               "--port", "0", "--no-dashboard"], env=env, cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.time() + 60
        while not sched_file.exists() and time.time() < deadline:
            time.sleep(0.05)
        address = json.loads(sched_file.read_text())["address"]
        workers = [subprocess.Popen([dask, "worker", address, "--nthreads", "1",
                                     "--nworkers", "1", "--no-dashboard",
                                     "--preload", "preload_log"], env=env, cwd=tmp_path,
                                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                   for _ in range(2)]
        procs += workers
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        path = write(tmp_path, SMALL.format(duration=3.0, n=5))
        out = tmp_path / "out"
        sweep = subprocess.Popen([sys.executable, str(ROOT / "cli.py"), "sweep", str(path),
                                  "--out", str(out), "--executor", "dask", "--scheduler",
                                  address, "--chunk-size", "2", "-q"], cwd=ROOT, env=env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 300
        while time.time() < deadline and _rows(out) < 8:
            time.sleep(0.02)
        # nothing the chunks need lives on a worker alone: scattered data did (dask's memory
        # manager keeps one replica), and losing its worker cancelled every chunk left
        with Client(address, timeout=60) as client:
            keys = client.run_on_scheduler(lambda dask_scheduler: list(dask_scheduler.tasks))
        assert keys and all(str(k).startswith("run_chunk-") for k in keys), keys
        workers[0].send_signal(signal.SIGKILL)
        workers[0].wait()
        db = sqlite3.connect(f"file:{out / 'results.sqlite'}?mode=ro", uri=True)
        stored = {tuple(map(str, r)) for r in
                  db.execute('SELECT "case", seed, controller FROM runs')}
        db.close()
        _, err = sweep.communicate(timeout=600)
        assert sweep.returncode == 0, err
        assert table(out) == reference
        starts = log.read_text().split("\n")[:-1]
        again = {s for s in starts if starts.count(s) > 1}
        assert 0 < len(stored) < len(reference)     # the kill came mid-sweep
        assert not {tuple(s.split()) for s in again} & stored
    finally:
        for p in procs:
            p.kill()
            p.wait()


@pytest.mark.slow
def test_ctrl_c_under_the_dask_executor_is_one_line(tmp_path):
    """SIGINT to the whole process group (what Ctrl-C does) once rows are stored: exit 130 and
    one line (besides the dashboard address when bokeh is installed), no worker tracebacks."""
    pytest.importorskip("distributed")
    path = write(tmp_path, SMALL.format(duration=40.0, n=20))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, str(ROOT / "cli.py"), "sweep", str(path), "--out",
                             str(out), "--executor", "dask", "--workers", "2", "-q",
                             "--chunk-size", "2"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and proc.poll() is None and _rows(out) < 4:
            time.sleep(0.05)
        assert proc.poll() is None and _rows(out) >= 4, "the sweep did not run"
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    lines = [ln for ln in err.strip().splitlines() if "dask dashboard at" not in ln]
    assert proc.returncode == 130 and len(lines) == 1, err
    assert "interrupted" in lines[0] and "Traceback" not in err


def test_ecdf_steps_thin_a_large_sample_within_a_step_of_the_full_ecdf():
    """The sweep page's ECDF: every point for a small sample; for 10,000 values 800 corners,
    the first and the last kept, and the step function they draw (``where="post"``) within
    1/799 of the full ECDF at every sample value (12/10,000 here: ranks 12 or 13 apart)."""
    import numpy as np

    from ftcanalysis.report.sweep import ecdf_steps

    small = [3.0, 1.0, 2.0]
    x, y = ecdf_steps(small)
    assert x.tolist() == [1.0, 2.0, 3.0] and y.tolist() == [1 / 3, 2 / 3, 1.0]
    values = np.random.default_rng(7).lognormal(size=10_000)
    x, y = ecdf_steps(values, points=800)
    full = np.sort(values)
    assert len(x) == 800 and x[0] == full[0] and x[-1] == full[-1] and y[-1] == 1.0
    exact = np.arange(1, len(full) + 1) / len(full)
    drawn = y[np.searchsorted(x, full, side="right") - 1]
    assert np.max(np.abs(drawn - exact)) <= 1 / 799


def test_a_case_built_from_the_base_scenario_equals_the_case_built_whole(tmp_path):
    """Workers build a case's scenario from the base's, rebuilding only the tables its axes
    touch (``case_scenario``): the same scenario as building the case's whole table, for every
    case and seed, and the base table is left as it was."""
    import copy

    from ftcanalysis._config import build
    from ftcanalysis.batch.spec import case_scenario, case_table
    from ftcanalysis.scenarios import Scenario

    gains = (SMALL.format(duration=1.0, n=3).replace('controllers = ["pid", "smc", "ndo-smc"]',
                                                     'controllers = ["ndo-smc"]')
             + '"controllers.ndo-smc.position.c" = [1.0, 2.5]\n"dt" = [0.001, 0.002]\n')
    specs = [load_sweep(ROOT / "sweeps" / f"{name}.toml")
             for name in ("roll-effectiveness", "bias-grid", "monte-carlo")]
    specs += [load_sweep(write(tmp_path, SMALL.format(duration=1.0, n=3))),
              load_sweep(write(tmp_path, gains, "gains.toml"))]
    assert "controllers.ndo-smc.position.c" in specs[-1].axis_keys
    for spec in specs:
        before = copy.deepcopy(spec.base)
        whole = build(Scenario, spec.base)
        for case, seed, _ in spec.runs():
            table = case_table(spec.base, spec.axis_keys, spec.cases[case], seed)
            assert case_scenario(whole, table, spec.axis_keys) == build(Scenario, table)
        assert spec.base == before
