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
default composition in the same run.

Usage: ``python bench/simulate.py [--sizes 1,100,1000,10000] [--batch-duration 4]
[--compositions]``
"""

import argparse
import json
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


def composition_rates(n, duration, repeats=2):
    """``(stages on, rate, rate / default rate)`` of every composition of :data:`STAGES`."""
    import itertools

    combos = [c for k in range(len(STAGES) + 1) for c in itertools.combinations(STAGES, k)]
    for combo in combos:      # compile (or load) every kernel first
        simulate(load_scenario(SCENARIO, ["duration=0.1", *_overrides(combo)]), CONTROLLER)
    best = {}
    for _ in range(repeats):   # alternate, best of each
        for combo in combos:
            rate, _ = batch_rate(n, duration, 1, _overrides(combo))
            best[combo] = max(best.get(combo, 0.0), rate)
    return [(combo, best[combo], best[combo] / best[()]) for combo in combos]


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
        print(f"\nevery composition, n = 1,000, {args.batch_duration:g} s flights, best of 2 "
              "alternating rounds")
        print(f"{'stages on':<24} {'scenario-steps/s':>16}  {'/ default':>9}")
        for combo, rate, ratio in composition_rates(1000, args.batch_duration):
            print(f"{' + '.join(combo) or 'none (default)':<24} {rate:>16,.0f}  {ratio:>9.3f}")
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
