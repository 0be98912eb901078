"""Throughput of the batch simulator, and its speed against solve_ivp and python-control.

Prints, for the NDO-SMC loop on ``paper-fault-accel`` (the paper's faults and disturbances with
the biases read as accelerations, so that the flight lasts its 40 s; on the literal
``paper-fault`` NDO-SMC diverges in 0.4 s), scenario-steps per second at several batch sizes, and
the wall time of one 40 s flight with the compiled simulator, with
``scipy.integrate.solve_ivp`` (RK45, ``max_step = dt``) and with python-control's
``input_output_response`` (same solver settings) on the same closed loop, measured side by side
in this run. The references integrate the closed loop in continuous time: the controller's
forward-Euler state update divided by ``dt`` is its state derivative.

With ``--compositions``, the throughput of every composition of the stages (measurement ideal /
sensors, actuator virtual / rotors, environment still / wind) at n = 1,000, side by side with the
default composition in the same run: ``--rounds`` rounds, each timing every composition once in
turn; the best rate of each, its ratio to the default's best, and the median and range of the
rounds' own ratios (each against the default of the same round). With ``--paired``, each
composition and the default at the same time, one core each (``--rounds`` windows of 2 s):
the median and every window's ratio of their steps a second.

Usage: ``python bench/simulate.py [--sizes 1,100,1000,10000] [--batch-duration 4]
[--compositions] [--paired] [--rounds 6]``
"""

import argparse
import json
import statistics
import time

import numpy as np

from ftcanalysis.controllers import get_controller
from ftcanalysis.scenarios import BUILTINS, load_scenario
from ftcanalysis.simulator import closed_loop_step, simulate

SCENARIO = "paper-fault-accel"
CONTROLLER = "ndo-smc"


def _steps(result):
    return float(sum(np.round(result.t_end / np.array([s.dt for s in result.scenarios]))))


#: The rotor chain of the side-by-side column: x rotors far from their limits, 20 ms lag.
ROTORS = ['vehicle.rotors.layout="x"', "vehicle.rotors.thrust_max=1000",
          "vehicle.rotors.time_constant=0.02"]


def _set(prefix, table):
    """``--set`` overrides (``key=TOML value``) of a nested table."""
    out = []
    for key, value in table.items():
        if isinstance(value, dict):
            out += _set(f"{prefix}{key}.", value)
        else:
            out.append(f"{prefix}{key}={json.dumps(value)}")
    return out


#: Overrides that switch each stage on: the built-in noisy-helix's sensors, gusty-hover's wind,
#: and the rotor chain above.
STAGES = {"sensors": _set("sensors.", BUILTINS["noisy-helix"][1]["sensors"]), "rotors": ROTORS,
          "wind": _set("wind.", BUILTINS["gusty-hover"][1]["wind"])}


def _combinations():
    """Every combination of :data:`STAGES` (the default's, none, first), each composition's
    kernel compiled or loaded."""
    import itertools

    combos = [c for k in range(len(STAGES) + 1) for c in itertools.combinations(STAGES, k)]
    for combo in combos:
        simulate(load_scenario(SCENARIO, ["duration=0.1", *_overrides(combo)]), CONTROLLER)
    return combos


def composition_rates(n, duration, rounds=6):
    """``(stages on, best rate, best rate / default's best, rounds' ratios)`` of every
    composition of :data:`STAGES`: ``rounds`` rounds, each timing every composition once in
    turn, so that a round's ratio compares batches run within seconds of each other (the
    machine's speed drifts by tens of per cent over minutes)."""
    combos = _combinations()
    rates = {combo: [] for combo in combos}
    for _ in range(rounds):
        for combo in combos:
            rates[combo].append(batch_rate(n, duration, 1, _overrides(combo))[0])
    best = {combo: max(r) for combo, r in rates.items()}
    return [(combo, best[combo], best[combo] / best[()],
             [a / b for a, b in zip(rates[combo], rates[()])]) for combo in combos]


def paired_composition_ratios(runs, duration, windows=4, seconds=2.0):
    """``(stages on, median ratio, ratios)`` of every composition of :data:`STAGES` against the
    default (the default against itself first: the method's own scatter), measured *at the same
    time*: in each window two threads, one core each, simulate batches of ``runs`` flights of
    ``duration`` s, one the default and one the composition, for ``seconds``; a window's ratio
    is the composition's steps a second over the default's in it. Both sides see the same state
    of the machine (whose speed drifts by tens of per cent from one second to the next), which
    alternating rounds do not."""
    import threading

    import numba

    combos = _combinations()
    batches = {c: [load_scenario(SCENARIO, [f"duration={duration}", *_overrides(c)])] * runs
               for c in combos}

    def rate(batch, start, deadline, out):
        numba.set_num_threads(1)            # this thread's batches on one core
        steps = seconds_spent = 0.0
        start.wait()
        while time.perf_counter() < deadline[0]:
            t0 = time.perf_counter()
            result = simulate(batch, CONTROLLER, traces=False)
            t1 = time.perf_counter()
            if t1 <= deadline[0]:            # only batches that ran while the other side ran
                steps += _steps(result)
                seconds_spent += t1 - t0
        out.append(steps / seconds_spent if seconds_spent else float("nan"))

    out = []
    for combo in combos:        # the default against itself first: the method's own scatter
        ratios = []
        for _ in range(windows):
            start, deadline, rates = threading.Barrier(3), [0.0], ([], [])
            threads = [threading.Thread(target=rate, args=(batches[c], start, deadline, r))
                       for c, r in zip(((), combo), rates)]
            for t in threads:
                t.start()
            deadline[0] = time.perf_counter() + seconds
            start.wait()
            for t in threads:
                t.join()
            ratios.append(rates[1][0] / rates[0][0])
        out.append((combo, statistics.median(ratios), ratios))
    return out


def _overrides(combo):
    return [o for stage in combo for o in STAGES[stage]]


def batch_rate(n, duration, repeats, overrides=()):
    scenarios = [load_scenario(SCENARIO, [f"duration={duration}", *overrides])] * n
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = simulate(scenarios, CONTROLLER, traces=False)
        best = min(best, time.perf_counter() - t0)
    return _steps(r) / best, best


def continuous_closed_loop(scenario):
    """``(rhs, X0)`` of the closed loop in continuous time, for the reference integrators."""
    control, plant, cs0 = closed_loop_step(scenario, CONTROLLER)
    n_state = get_controller(CONTROLLER).state.size   # the work slots that follow are not state
    dt = scenario.dt
    control(0.0, np.zeros(12), cs0)   # initialises the filter and observer states
    cs = cs0.copy()

    def rhs(t, X):
        x = X[:12]
        cs[:n_state] = X[12:]
        _, u = control(t, x, cs)
        return np.concatenate([plant(t, x, u), (cs[:n_state] - X[12:]) / dt])

    return rhs, np.concatenate([np.zeros(12), cs0[:n_state]])


def reference_times(duration):
    import control as ct
    from scipy.integrate import solve_ivp

    scenario = load_scenario(SCENARIO, [f"duration={duration}"])
    rhs, X0 = continuous_closed_loop(scenario)
    dt = scenario.dt
    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, duration), X0, method="RK45", max_step=dt)
    t_ivp = time.perf_counter() - t0
    sys = ct.nlsys(lambda t, x, u, params: rhs(t, x), None, inputs=0, states=len(X0),
                   outputs=len(X0))
    T = np.linspace(0.0, duration, scenario.n_steps + 1)
    t0 = time.perf_counter()
    resp = ct.input_output_response(sys, T, 0, X0, solve_ivp_method="RK45",
                                    solve_ivp_kwargs={"max_step": dt})
    t_ct = time.perf_counter() - t0
    _, t_ftc = batch_rate(1, duration, repeats=5)
    return t_ftc, t_ivp, t_ct, np.abs(sol.y[:3, -1] - resp.states[:3, -1]).max()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,100,1000,10000")
    ap.add_argument("--batch-duration", type=float, default=4.0,
                    help="flight duration (s) for n >= 1000 (throughput does not depend on it)")
    ap.add_argument("--reference-duration", type=float, default=40.0)
    ap.add_argument("--skip-references", action="store_true")
    ap.add_argument("--compositions", action="store_true",
                    help="also every composition of the stages at n = 1,000")
    ap.add_argument("--paired", action="store_true",
                    help="also every composition against the default at the same time")
    ap.add_argument("--rounds", type=int, default=6,
                    help="rounds of the compositions (each times every composition once)")
    args = ap.parse_args()
    simulate(load_scenario(SCENARIO, ["duration=0.1"]), CONTROLLER)   # compile / load cache

    simulate(load_scenario(SCENARIO, ["duration=0.1", *ROTORS]), CONTROLLER)

    print(f"batch throughput, {CONTROLLER} on {SCENARIO}, dt = 1 ms; with the rotor chain "
          "(x mixer, limits, 20 ms motor lag) side by side")
    print(f"{'n':>7}  {'duration[s]':>11}  {'wall[s]':>8}  {'scenario-steps/s':>16}  "
          f"{'with rotors':>16}  {'ratio':>6}")
    for n in (int(v) for v in args.sizes.split(",")):
        duration = 40.0 if n < 1000 else args.batch_duration
        repeats = 3 if n <= 100 else 1
        rate, wall = batch_rate(n, duration, repeats)
        with_rotors, _ = batch_rate(n, duration, repeats, ROTORS)
        print(f"{n:>7}  {duration:>11g}  {wall:>8.3f}  {rate:>16,.0f}  {with_rotors:>16,.0f}  "
              f"{with_rotors / rate:>6.3f}")
    if args.compositions:
        print(f"\nevery composition, n = 1,000, {args.batch_duration:g} s flights, "
              f"{args.rounds} rounds, each timing every composition once in turn")
        print(f"{'stages on':<24} {'best steps/s':>13}  {'/ default':>9}  "
              f"{'rounds: median':>14}  {'range':>11}")
        for combo, rate, ratio, rounds in composition_rates(1000, args.batch_duration,
                                                            args.rounds):
            print(f"{' + '.join(combo) or 'none (default)':<24} {rate:>13,.0f}  {ratio:>9.3f}  "
                  f"{statistics.median(rounds):>14.3f}  {min(rounds):.3f}-{max(rounds):.3f}")
    if args.paired:
        print(f"\nevery composition against the default at the same time (two threads, one "
              f"core each, batches of 128 runs of 2 s, {args.rounds} windows of 2 s; the "
              "composition's steps a second over the default's)")
        print(f"{'stages on':<24} {'median':>7}  {'windows':<}")
        for combo, median, ratios in paired_composition_ratios(128, 2.0, args.rounds):
            print(f"{' + '.join(combo) or 'none (against itself)':<24} {median:>7.3f}  "
                  + " ".join(f"{r:.3f}" for r in ratios))
    if args.skip_references:
        return
    d = args.reference_duration
    t_ftc, t_ivp, t_ct, agree = reference_times(d)
    print(f"\none {d:g} s flight (same closed loop, side by side)")
    print(f"{'integrator':<44} {'wall[s]':>8}  {'ratio':>8}")
    print(f"{'ftcanalysis (compiled RK4, dt = 1 ms)':<44} {t_ftc:>8.3f}  {1.0:>8.1f}")
    print(f"{'scipy solve_ivp RK45, max_step = dt':<44} {t_ivp:>8.3f}  {t_ivp / t_ftc:>8.1f}")
    print(f"{'python-control input_output_response':<44} {t_ct:>8.3f}  {t_ct / t_ftc:>8.1f}")
    print(f"(solve_ivp and python-control end within {agree:.2g} m of each other)")


if __name__ == "__main__":
    main()
