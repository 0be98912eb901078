"""The batch simulator against independent references (solve_ivp, closed forms, itself at n=1)."""

import os
import numpy as np
import pytest
from conftest import position_rmse
from scipy.integrate import solve_ivp

from ftcanalysis.kernel import ROTOR_TRACE
from ftcanalysis.metrics import METRIC_NAMES, ROTOR_METRICS, from_traces
from ftcanalysis.model.state import CHANNELS, N_STATES, STATE_NAMES
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import TRACE_NAMES, closed_loop_step, compare, simulate


def test_rk4_matches_solve_ivp_on_the_sampled_data_pid_loop():
    """RK4 with the commands held over each step against DOP853 at rtol 1e-10, atol 1e-12.

    The reference integrates the same sampled-data loop (the controller runs at each control
    instant, the plant is integrated between them), so the only difference is the integrator.
    """
    scenario = load_scenario("paper-nominal", ["duration=2.0"])
    result = simulate(scenario, "pid", traces=True, trace_every=1)
    states = np.column_stack([result.trace(0)[n] for n in STATE_NAMES])
    control, plant, cs = closed_loop_step(scenario, "pid")
    x = np.zeros(N_STATES)
    dt = scenario.dt
    worst = 0.0
    for k in range(scenario.n_steps):
        worst = max(worst, np.max(np.abs(x - states[k])))
        t = k * dt
        _, u = control(t, x, cs)
        sol = solve_ivp(lambda tt, xx: plant(tt, xx, u), (t, t + dt), x, method="DOP853",
                        rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
    assert worst < 1e-6, worst


def test_batch_equals_runs_one_at_a_time():
    base = load_scenario("paper-fault-accel", ["duration=6.0"])
    variants = [load_scenario("paper-fault-accel",
                              ["duration=6.0", f"faults.rho[1]={rho}", f"seed={k}",
                               f"faults.onset={k * 0.5}"])
                for k, rho in enumerate((1.0, 0.8, 0.6, 0.4))]
    scenarios = [base] + variants
    controllers = ["pid", "smc", "ndo-smc", "ndo-smc", "pid"]
    batch = simulate(scenarios, controllers, traces=False)
    for i, (s, c) in enumerate(zip(scenarios, controllers)):
        one = simulate(s, c, traces=False)
        assert batch.status[i] == one.status[0]
        for name in METRIC_NAMES:
            np.testing.assert_allclose(batch.metrics[name][i], one.metrics[name][0],
                                       rtol=1e-12, atol=0, equal_nan=True, err_msg=name)


def test_streamed_metrics_equal_metrics_from_traces():
    for name, ctrl in (("paper-fault-accel", "ndo-smc"), ("step-nominal", "pid"),
                       ("rotor-loss", "pid"), ("rotor-loss", "smc")):
        scenario = load_scenario(name, ["duration=12.0"])
        r = simulate(scenario, ctrl, traces=True, trace_every=1)
        # metrics cover the control instants before the end; the trace adds the final one
        tr = {k: v[:scenario.n_steps] for k, v in r.trace(0).items()}
        err = np.column_stack([tr["x_ref"] - tr["x"], tr["y_ref"] - tr["y"],
                               tr["z_ref"] - tr["z"], tr["roll_cmd"] - tr["roll"],
                               tr["pitch_cmd"] - tr["pitch"], tr["yaw_cmd"] - tr["yaw"]])
        U = np.column_stack([tr[f"U{i}"] for i in range(1, 5)])
        rotors = None
        if "T1" in tr:          # the run's steps (it may diverge before the end)
            k = int(round(r.t_end[0] / scenario.dt))
            rotors = (np.column_stack([tr[f"T{i}"][:k] for i in range(1, 5)]),
                      np.column_stack([tr[f"T{i}_cmd"][:k] for i in range(1, 5)]),
                      scenario.vehicle.rotors.thrust_max)
        ref = from_traces(tr["t"], err, U, scenario.dt, scenario.transient,
                          step_like=scenario.trajectory.kind == "hover", rotors=rotors)
        for key in METRIC_NAMES:
            np.testing.assert_allclose(r.metrics[key][0], ref[key], rtol=1e-9, atol=1e-12,
                                       equal_nan=True, err_msg=f"{name} {key}")


def test_same_inputs_same_numbers():
    s = load_scenario("paper-fault-accel", ["duration=5.0",
                                           "disturbances=[{channel='x', kind='noise', "
                                           "amplitude=0.2, band=3.0}]"])
    a = simulate([s] * 3, "ndo-smc", traces=False)
    b = simulate([s] * 3, "ndo-smc", traces=False)
    for key in METRIC_NAMES:
        np.testing.assert_array_equal(a.metrics[key], b.metrics[key])


@pytest.mark.parametrize("controller,switching,limit", [("pid", "sign", 0.01),
                                                       ("ndo-smc", "sat", 0.02)])
def test_halving_dt_changes_position_rmse_little(controller, switching, limit):
    sets = [f"controllers.{controller}.switching='{switching}'"] if controller != "pid" else []
    runs = [load_scenario("paper-nominal", sets + [f"dt={dt}"]) for dt in (0.001, 0.0005)]
    r = simulate(runs, controller, traces=False)
    coarse, fine = position_rmse(r, 0), position_rmse(r, 1)
    assert abs(coarse - fine) / fine < limit


def test_sign_switching_chattering_scales_with_the_step():
    """With sign(s) on the sliding surface the input switches at every step: the total
    variation per second doubles when dt halves (README, 'Step size')."""
    runs = [load_scenario("paper-nominal", [f"dt={dt}", "duration=15.0"])
            for dt in (0.001, 0.0005)]
    r = simulate(runs, "ndo-smc", traces=False)
    chat = r.metrics["after_transient_chattering_u1"]
    ratio = chat[1] / chat[0]
    assert ratio == pytest.approx(2.0, rel=0.1)


HOVER_Z = ["trajectory.kind='hover'", "trajectory.position=[0.0, 0.0, 0.0]", "duration=30.0",
           "disturbances=[{channel='z', kind='constant', amplitude=1.0}]"]


def test_constant_disturbance_smc_offset_and_ndo_removes_it():
    scenario = load_scenario("paper-nominal", HOVER_Z)
    r = compare(scenario, ["smc", "ndo-smc"], traces=True, trace_every=100)
    smc, ndo = r.trace(0), r.trace(1)
    g = scenario.controllers["smc"].position
    # s' = -eps sign(s) - eta s - D = 0 and s = c e at rest: e = -(|D| - eps) / (c eta)
    expected = -(1.0 - g.eps) / (g.c * g.eta)
    assert smc["z_ref"][-1] - smc["z"][-1] == pytest.approx(expected, rel=1e-6)
    # the observer's estimate converges to the true lumped disturbance (1.0 m/s^2)
    assert ndo["D_z"][-1] == pytest.approx(1.0, abs=1e-6)
    assert ndo["Dhat_z"][-1] == pytest.approx(1.0, rel=1e-3)
    assert abs(ndo["z_ref"][-1] - ndo["z"][-1]) < 1e-3


@pytest.mark.parametrize("scenario", ["paper-fault-printed", "paper-nominal"])
def test_printed_observer_sign_is_reported_as_diverged(scenario):
    s = load_scenario(scenario, ["controllers.ndo-smc.observer.sign='printed'"])
    r = compare(s, ["smc", "ndo-smc"], traces=False)
    assert r.status[1] != "ok" and r.t_end[1] < s.duration
    # plain SMC, the same law without the observer, flies both (SMC on paper-fault-printed is
    # SMC on paper-fault-accel)
    assert r.status[0] == "ok" and r.t_end[0] == s.duration
    assert np.isfinite(r.metrics["rmse_x"][1])   # metrics up to the divergence


def test_divergence_statuses():
    # no thrust at all: the vehicle falls until the position error bound (2 m) is passed;
    # free fall from rest covers 2 m in sqrt(2 * 2 / 9.8) s (drag changes it by < 1e-3)
    fall = load_scenario("paper-nominal", ["faults.rho=[0.0, 1.0, 1.0, 1.0]",
                                           "trajectory.kind='hover'",
                                           "divergence.position_error=2.0"])
    r = simulate(fall, "pid", traces=False)
    assert r.status[0] == "position-error"
    assert r.t_end[0] == pytest.approx(np.sqrt(4 / 9.8), abs=2e-3)
    tilt = load_scenario("paper-fault")       # literal 0.3 N*m roll bias on Ix = 0.0091
    r = simulate(tilt, "smc", traces=False)
    assert r.status[0] == "tilt-limit" and r.t_end[0] < 1.0


def test_trace_columns_and_nan_free_ok_runs():
    r = simulate(load_scenario("paper-fault-accel", ["duration=3.0"]), "ndo-smc", traces=True)
    # the fixed columns, then the controller's other outputs (the virtual controls bU_*)
    assert r.trace_names == TRACE_NAMES + tuple(f"bU_{c}" for c in CHANNELS)
    assert r.traces.shape[2] == len(r.trace_names)
    tr = r.trace(0)
    assert len(tr["t"]) == 301
    for name in r.trace_names:
        assert np.all(np.isfinite(tr[name])), name
    for name in METRIC_NAMES:
        if not name.startswith(("overshoot", "settling", "rise", "after_transient", "rotor_")):
            assert np.isfinite(r.metrics[name][0]), name
        if name.startswith("rotor_"):       # no vehicle.rotors: the rotor metrics do not apply
            assert np.isnan(r.metrics[name][0]), name
    rotors = simulate(load_scenario("rotor-loss", ["duration=3.0"]), "ndo-smc", traces=True)
    names = rotors.trace_names
    assert names[:len(TRACE_NAMES)] == TRACE_NAMES and names[-len(ROTOR_TRACE):] == ROTOR_TRACE
    tr = rotors.trace(0)
    for name in rotors.trace_names:
        assert np.all(np.isfinite(tr[name])), name
    for name in ROTOR_METRICS:
        assert np.isfinite(rotors.metrics[name][0]), name


@pytest.mark.parametrize("controller", ["pid", "smc", "ndo-smc"])
def test_step_response_metrics_equal_python_control_step_info(controller):
    """Rise time (10 % to 90 %), settling time (2 % band) and overshoot of step-nominal against
    python-control's ``step_info`` on the recorded trace (yfinal = the 1 m set-point).
    Tolerance: one sample (1 ms) for the times, 1e-9 relative for the overshoot."""
    import control as ct

    s = load_scenario("step-nominal")
    r = simulate(s, controller, traces=True, trace_every=1)
    tr, m = r.trace(0), r.run_json(0)["metrics"]
    for ch in ("x", "y", "z"):
        info = ct.step_info(tr[ch], tr["t"], yfinal=1.0, SettlingTimeThreshold=0.02,
                            RiseTimeLimits=(0.1, 0.9))
        assert m["rise_time"][ch] == pytest.approx(info["RiseTime"], abs=s.dt + 1e-12)
        assert m["settling_time"][ch] == pytest.approx(info["SettlingTime"], abs=s.dt + 1e-12)
        assert m["overshoot_percent"][ch] == pytest.approx(info["Overshoot"], rel=1e-9)


_TINY = '''
from ftcanalysis._jit import cached_njit


@cached_njit()
def twice(x):
    return 2.0 * x
'''


def test_shipped_cache_files_are_copied_only_when_they_were_compiled_here(tmp_path, monkeypatch):
    """:func:`ftcanalysis._bundle.install` puts a shipped file set into an empty numba cache
    (the call then loads it: one cache hit, no miss) and ignores one whose manifest names
    another source hash or numba version, or a function it does not list."""
    import importlib.util
    import json

    from ftcanalysis import _bundle

    (tmp_path / "tiny.py").write_text(_TINY)

    def load(cache, name):
        monkeypatch.setenv("FTC_CACHE_DIR", str(cache))
        monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
        spec = importlib.util.spec_from_file_location(name, tmp_path / "tiny.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module.twice

    first = load(tmp_path / "first", "tiny_first")
    assert first(2.0) == 4.0 and sum(first.stats.cache_misses.values()) == 1
    folder, base = _bundle._cache_files(first)
    shipped = tmp_path / "shipped"
    doc = _bundle.write(shipped, [first])
    assert doc["files"] == {base: [f"{base}.1.nbc", f"{base}.nbi"]}

    def ships_to(cache, key=None, name="tiny"):
        if key is not None:
            (shipped / "manifest.json").write_text(json.dumps({**doc, "key": key}))
            _bundle._load_manifest.cache_clear()
        f = load(cache, name)
        return _bundle.install(f, shipped), f

    other = {**doc["key"], "source": "0" * 16}
    assert ships_to(tmp_path / "a", other, "tiny_a")[0] is False
    assert ships_to(tmp_path / "b", {**doc["key"], "numba": "0.1"}, "tiny_b")[0] is False
    assert not any((tmp_path / "a").rglob("*.nbi")) and not any((tmp_path / "b").rglob("*.nbi"))
    copied, f = ships_to(tmp_path / "c", doc["key"], "tiny_c")
    assert copied is True and f(3.0) == 6.0
    assert (sum(f.stats.cache_hits.values()), sum(f.stats.cache_misses.values())) == (1, 0)
    assert ships_to(tmp_path / "c", None, "tiny_d")[0] is False      # already there
    # the function not listed; a listed file that is not a plain file name
    (tmp_path / "outside.nbc").write_bytes(b"not numba's")
    for files in ({}, {base: ["../outside.nbc", f"{base}.nbi"]}):
        (shipped / "manifest.json").write_text(json.dumps({**doc, "files": files}))
        _bundle._load_manifest.cache_clear()
        assert ships_to(tmp_path / "e", None, f"tiny_e{len(files)}")[0] is False
    assert not any((tmp_path / "e").rglob("*.nb*"))
    _bundle._load_manifest.cache_clear()


def test_the_precomputed_signal_is_the_evaluated_one_to_the_bit():
    """Rows of ``signal`` against ``evaluate`` and ``reference`` at the kernels' times (the sum
    of the paper's six sines and of band-limited noise; the helix and a hover)."""
    from ftcanalysis._jit import njit
    from ftcanalysis.disturbances import evaluate, terms
    from ftcanalysis.timeline import SIGNAL, signal
    from ftcanalysis.trajectory import N_REF, reference

    @njit
    def at(t, table):
        d = np.empty(6)
        evaluate(t, table, d)
        return d

    @njit
    def ref_at(t, tp):
        out = np.empty(N_REF)
        reference(t, tp, out)
        return out

    for name in ("paper-fault-accel", "noisy-helix", "gusty-hover"):
        s = load_scenario(name, ["duration=0.5"])
        table, tp = terms(s.scaled_disturbances, s.seed), s.trajectory.pack()
        sig = signal(table, tp, s.dt, s.n_steps)
        assert sig.shape == (s.n_steps + 1, SIGNAL.size)
        assert np.array_equal(sig[0, :6], at(0.0, table))
        for k in (0, 1, 7, s.n_steps - 1):
            t = k * s.dt
            assert np.array_equal(sig[k + 1, SIGNAL["half_x"]:][:6], at(t + 0.5 * s.dt, table))
            assert np.array_equal(sig[k + 1, SIGNAL["end_x"]:][:6], at(t + s.dt, table))
        for k in (0, 1, 7, s.n_steps):
            assert np.array_equal(sig[k, SIGNAL["ref_x"]:], ref_at(k * s.dt, tp))


def test_runs_with_and_without_a_precomputed_signal_give_the_same_bits(monkeypatch):
    """A batch whose disturbances and references are read from precomputed signals, one where
    the budget admits only the first signal (the other runs evaluate them at every step) and one
    with no signal at all: every trace, metric and end time equal. A signal of one run is not
    computed; runs without disturbances that share their trajectory share a signal."""
    import ftcanalysis.simulator as sim

    scenarios = [load_scenario("paper-fault-accel", ["duration=2", f"disturbance_scale={a}"])
                 for a in (1.0, 1.0, 0.5, 0.5)] + [load_scenario("noisy-helix", ["duration=2"])]
    scenarios += [load_scenario("paper-nominal", ["duration=2", f"faults.rho[0]={rho}"])
                  for rho in (1.0, 0.8)]          # no disturbance: a signal of the reference
    one = (2 + scenarios[0].n_steps + 1) * sim.SIGNAL.size * 8   # the zero rows and a signal
    results = {}
    for label, budget in (("all", sim.SIGNAL_BUDGET), ("first", one), ("none", 0)):
        monkeypatch.setattr(sim, "SIGNAL_BUDGET", budget)
        results[label] = simulate(scenarios, "ndo-smc", traces=True, trace_every=1)
    tables = [sim.terms(s.scaled_disturbances, s.seed) for s in scenarios]
    base, stride, signal = sim._signals(scenarios, tables, budget=one)
    assert list(stride) == [1, 1, 0, 0, 0, 0, 0] and base[0] == base[1] == 2   # runs 0, 1 share it
    assert signal.nbytes == one
    base, stride, signal = sim._signals(scenarios, tables, budget=2**30)
    assert list(stride) == [1, 1, 1, 1, 1, 1, 1] and base[2] == base[3] > base[0]
    assert base[4] == base[5] == base[6] > base[2]   # noisy-helix: no disturbance, same helix
    ref = results["none"]
    for r in results.values():
        assert np.array_equal(r.traces, ref.traces, equal_nan=True)
        assert np.array_equal(r.t_end, ref.t_end)
        for k in METRIC_NAMES:
            assert np.array_equal(r.metrics[k], ref.metrics[k], equal_nan=True), k


@pytest.mark.parametrize("stages", ["default", "every stage"])
def test_a_runs_numbers_do_not_depend_on_its_lane_or_its_neighbours(stages):
    """The kernels advance runs in lanes of a block (:mod:`ftcanalysis.model.block`), a lane
    taking the next run when its run ends. A run alone (one lane: the block's scalar step), and
    the same run twelfth in a batch of 20 whose others are shorter, longer, differently faulted
    and in part diverging (so that it starts in a refilled lane, beside other lanes, in one of
    the two threads' slices): the same bits in every trace column, metric, status and end
    time."""
    import sys

    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(__file__)), "bench"))
    from simulate import STAGES

    extra = [] if stages == "default" else STAGES["sensors"] + STAGES["rotors"] + STAGES["wind"]
    run = load_scenario("paper-fault-accel", extra + ["duration=1.5"])
    others = [load_scenario("paper-fault-accel", extra + [
        f"duration={d}", f"faults.rho[1]={rho}", f"divergence.position_error={bound}"])
        for d, rho, bound in zip([0.3, 2.0, 0.7, 1.1, 0.2, 1.9, 0.5, 1.5, 0.9, 0.4] * 2,
                                 [1.0, 0.7, 0.05, 0.9, 0.6, 0.02, 0.8, 0.5, 1.0, 0.3] * 2,
                                 [5.0, 0.003, 5.0, 5.0, 0.01, 5.0, 0.002, 5.0] * 3)]
    batch = others[:11] + [run] + others[11:19]
    alone = simulate([run], "ndo-smc", traces=True, trace_every=3)
    many = simulate(batch, "ndo-smc", traces=True, trace_every=3)
    assert "ok" in set(many.status) and len(set(many.status)) > 1     # some diverge
    rows = alone.trace_rows[0]
    assert many.trace_rows[11] == rows
    assert np.array_equal(many.traces[11][:rows], alone.traces[0][:rows], equal_nan=True)
    assert many.status[11] == alone.status[0] and many.t_end[11] == alone.t_end[0]
    for k in METRIC_NAMES:
        assert np.array_equal(many.metrics[k][11], alone.metrics[k][0], equal_nan=True), k


def test_a_batch_packs_every_run_as_it_packs_alone():
    """A batch packs each part once per distinct object and shares the rows
    (``simulator._shared``): every run's packed arrays must equal those of the run packed alone,
    for runs that are one object, share all but one table, or differ only in their seed with
    the seeded parts (sensor noise, wind, a noise disturbance) on or off."""
    from dataclasses import replace

    from ftcanalysis.controllers import get_controller
    from ftcanalysis.disturbances import TERM, Disturbance
    from ftcanalysis.simulator import _pack

    base = load_scenario("paper-fault-accel")
    noise = replace(base, disturbances=(Disturbance(channel="y", kind="noise", amplitude=0.2),))
    runs = [base, base, replace(base, faults=replace(base.faults, rho=(1.0, 0.5, 1.0, 1.0))),
            replace(base, dt=0.002)]
    for seeded in (base, noise, load_scenario("noisy-helix"), load_scenario("gusty-hover")):
        runs += [replace(seeded, seed=k) for k in (3, 4, 3)]
    cls = get_controller("ndo-smc")
    batch = _pack(runs, cls)
    for r, s in enumerate(runs):
        alone = _pack([s], cls)
        for key, value in alone.items():
            got = batch[key][r]
            if key == "table":      # the batch pads every table to its longest
                assert np.all(np.isinf(got[len(value[0]):, TERM["start"]])), r
                got = got[:len(value[0])]
            np.testing.assert_array_equal(got, value[0], err_msg=f"run {r}: {key}")
    assert not np.array_equal(batch["sp"][4 + 6], batch["sp"][4 + 7])     # seeds 3 and 4
    assert not np.array_equal(batch["table"][4 + 3], batch["table"][4 + 4])
