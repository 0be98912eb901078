"""Cases per second of the sweep executors on the same sweep, side by side in one run.

Prints runs per second for the ``local`` (one core) and ``process`` executors (and ``dask`` with
``--dask``), the process pool's speed-up over ``local``, and the share of the wall time spent
writing results to the store. The extrapolated time of a 10,000-run sweep of 40 s flights is
printed from the process executor's rate.

Usage: ``python bench/sweep.py [--runs 960] [--duration 40] [--dask]``
"""

import argparse
import tempfile
import time
from pathlib import Path

from ftcanalysis.batch import load_sweep, run_sweep
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import simulate

SWEEP = """name = "bench"
base = "paper-fault-accel"
controllers = ["pid", "smc", "ndo-smc"]
[set]
duration = {duration}
[axes]
"faults.rho[1]" = {{ linspace = [0.3, 1.0, {cases}] }}
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=960, help="runs (a multiple of 3)")
    ap.add_argument("--duration", type=float, default=40.0, help="flight duration (s)")
    ap.add_argument("--chunk-size", type=int, default=64)
    ap.add_argument("--dask", action="store_true", help="also time the dask executor")
    args = ap.parse_args()
    simulate(load_scenario("paper-nominal", ["duration=0.1"]), "pid")   # load the kernel
    tmp = Path(tempfile.mkdtemp(prefix="ftc-sweep-bench-"))
    path = tmp / "bench.toml"
    path.write_text(SWEEP.format(duration=args.duration, cases=max(1, args.runs // 3)))
    spec = load_sweep(path)
    n = len(spec.runs())
    executors = ["local", "process"] + (["dask"] if args.dask else [])
    rates = {}
    print(f"{n} runs of {args.duration:g} s flights (NDO-SMC, SMC, PID on paper-fault-accel), "
          f"chunks of {args.chunk_size}")
    print(f"{'executor':<9} {'wall[s]':>8} {'runs/s':>9} {'writing':>8}")
    for name in executors:
        t0 = time.perf_counter()
        out = run_sweep(spec, str(tmp / name), executor=name, chunk_size=args.chunk_size,
                        html=False)
        wall = time.perf_counter() - t0
        rates[name] = n / wall
        print(f"{name:<9} {wall:>8.2f} {rates[name]:>9.1f} "
              f"{out.timings['writing'] / wall:>8.2%}")
    print(f"\nprocess pool speed-up over local: {rates['process'] / rates['local']:.2f}x")
    est = 10_000 / rates["process"] * (40.0 / args.duration)
    print(f"10,000 runs of 40 s flights with the process executor: about {est / 60:.1f} min")


if __name__ == "__main__":
    main()
