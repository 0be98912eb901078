"""Cases per second of the sweep executors on the same sweep, side by side in one run.

Prints runs per second for the ``local`` (one core) and ``process`` executors (and ``dask`` with
``--dask``), the process pool's speed-up over ``local``, and the share of the wall time spent
writing results to the store. The extrapolated time of a 10,000-run sweep of 40 s flights is
printed from the process executor's rate.

With ``--against REV``, the same sweep as ``ftc sweep`` runs it (the process executor, the
summary, the CSV and the page) with this tree and with another revision (a ``git worktree``),
alternately in fresh interpreters, ``--rounds`` times each: the wall time of ``run_sweep``, the
time of the runs and the time after them (summary, CSV, page), and whether the two
``results.csv`` are the same bytes. Each tree compiles its kernels into a cache folder of its
own first.

Usage: ``python bench/sweep.py [--runs 960] [--duration 40] [--dask]``,
``python bench/sweep.py --against REV [--runs 10002] [--duration 40] [--rounds 2]``
"""

import argparse
import filecmp
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _trees import IMPORT_TREE, ROOT, checkout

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


_WORKER = IMPORT_TREE + r'''
import json, time
from ftcanalysis.batch import load_sweep, run_sweep
t0 = time.perf_counter()
outcome = run_sweep(load_sweep(sys.argv[2]), sys.argv[3], "process", progress=False)
print(json.dumps({"wall": time.perf_counter() - t0, "running": outcome.timings["running"],
                  "total": outcome.timings["total"]}))
'''


def _run_tree(tree, sweep, out, cache):
    """One ``run_sweep`` of ``tree``'s package in a fresh interpreter (its workers import the
    same package: ``PYTHONPATH``)."""
    env = {**os.environ, "PYTHONPATH": str(tree), "FTC_CACHE_DIR": str(cache)}
    proc = subprocess.run([sys.executable, "-c", _WORKER, str(tree), str(sweep), str(out)],
                          env=env, capture_output=True, text=True, cwd=tempfile.gettempdir())
    if proc.returncode != 0:
        raise RuntimeError(f"{tree}: the sweep failed:\n{proc.stderr[-2000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def against(rev, runs, duration, rounds):
    """This tree's sweep and ``rev``'s, alternately (see the module docstring)."""
    with checkout(rev, "ftc-bench-sweep-") as (work, old):
        trees = {"this tree": ROOT, rev[:10]: old}
        sweep = work / "bench.toml"
        sweep.write_text(SWEEP.format(duration=duration, cases=max(1, runs // 3)))
        short = work / "short.toml"
        short.write_text(SWEEP.format(duration=0.01, cases=1))
        caches = {label: work / f"cache-{k}" for k, label in enumerate(trees)}
        for k, (label, tree) in enumerate(trees.items()):      # kernels compiled, not timed
            _run_tree(tree, short, work / f"short-{k}", caches[label])
        print(f"{3 * max(1, runs // 3)} runs of {duration:g} s flights (PID, SMC, NDO-SMC on "
              "paper-fault-accel), --executor process, alternating")
        print(f"{'round':>5}  {'tree':<12} {'wall[s]':>8} {'runs[s]':>8} {'after[s]':>9}")
        for r in range(rounds):
            for k, (label, tree) in enumerate(trees.items()):
                t = _run_tree(tree, sweep, work / f"out-{r}-{k}", caches[label])
                print(f"{r + 1:>5}  {label:<12} {t['wall']:>8.2f} {t['running']:>8.2f} "
                      f"{t['total'] - t['running']:>9.2f}", flush=True)
            same = filecmp.cmp(work / f"out-{r}-0" / "results.csv",
                               work / f"out-{r}-1" / "results.csv", shallow=False)
            print(f"{'':>5}  results.csv {'the same bytes' if same else 'DIFFER'}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=960, help="runs (a multiple of 3)")
    ap.add_argument("--duration", type=float, default=40.0, help="flight duration (s)")
    ap.add_argument("--chunk-size", type=int, default=64)
    ap.add_argument("--dask", action="store_true", help="also time the dask executor")
    ap.add_argument("--against", help="git revision to compare with (see the module docstring)")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of each tree (--against)")
    args = ap.parse_args()
    if args.against:
        against(args.against, args.runs, args.duration, args.rounds)
        return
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
