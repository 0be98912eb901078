"""This tree's simulator against another revision's, side by side in one run.

For each batch size, the two trees are measured alternately (``--rounds`` times, best of each),
each in a fresh interpreter, with NDO-SMC (or ``--controller``) on ``paper-fault-accel``: batch
throughput in scenario-steps per second, and the cold start (compiling with an empty cache, then
the same call again with the cache filled) of ``simulate`` of the one composition and of the
three built-in controllers in one batch (what ``ftc report`` compiles). The other revision is
checked out with ``git worktree`` into a temporary folder (default: the last commit before the
component contract, the kernel that held every controller behind an integer code).

With ``--paired`` the two trees' throughputs are measured at the same time instead, each in a
process of its own on one thread (``NUMBA_NUM_THREADS=1``), one per core: on a machine whose
speed drifts within minutes both then see the same drift (on the 2-core machine of the
README two single-thread processes ran 388 and 419 ns a step together against 382 and 390
alone).

Usage: ``python bench/kernels.py [--against REV] [--sizes 1,100,1000,10000] [--rounds 3]
[--paired] [--no-cold]``
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

from _trees import IMPORT_TREE, ROOT, checkout

#: The last commit of the integer-coded kernel.
BEFORE_COMPONENTS = "3b6d6ff99cf30bf15128f3345885ec5cae2b6490"

_WORKER = IMPORT_TREE + r'''
import json, time
import numpy as np
from importlib import import_module
try:
    sim = import_module("ftcanalysis.simulator")
except ImportError:
    sim = import_module("ftcanalysis.simulate")
from ftcanalysis.scenarios import load_scenario
task, arg, controller = sys.argv[2], sys.argv[3], sys.argv[4]
if task == "throughput":
    n, duration = (float(v) for v in arg.split(":"))
    n = int(n)
    s = load_scenario("paper-fault-accel", [f"duration={duration}"])
    sim.simulate(s, controller)                               # compile or load
    best = np.inf
    for _ in range(3 if n <= 100 else 1):
        t0 = time.perf_counter()
        r = sim.simulate([s] * n, controller, traces=False)
        best = min(best, time.perf_counter() - t0)
    steps = float(np.sum(np.round(r.t_end / s.dt)))
    print(json.dumps({"rate": steps / best}))
else:
    s = load_scenario("paper-fault-accel", ["duration=0.1"])
    names = [controller] if arg == "one" else ["pid", "smc", "ndo-smc"]
    t0 = time.perf_counter()
    sim.simulate([s] * len(names), names)
    print(json.dumps({"wall": time.perf_counter() - t0}))
'''


def _start(tree, task, arg, controller, cache, threads=None):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["FTC_CACHE_DIR"] = cache
    if threads is not None:
        env["NUMBA_NUM_THREADS"] = str(threads)
    return subprocess.Popen([sys.executable, "-c", _WORKER, str(tree), task, arg, controller],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tempfile.gettempdir())


def _result(proc):
    out, err = proc.communicate()
    if proc.returncode != 0:
        raise RuntimeError(f"worker failed:\n{err[-2000:]}")
    return json.loads(out.strip().splitlines()[-1])


def _run(tree, task, arg, controller, cache):
    return _result(_start(tree, task, arg, controller, cache))


def _rates(trees, caches, n, duration, controller, paired):
    """One round's throughput of each tree: one after the other (all threads), or with
    ``paired`` at the same time on one thread each."""
    if not paired:
        return {label: _run(tree, "throughput", f"{n}:{duration}", controller,
                            caches[label])["rate"] for label, tree in trees.items()}
    procs = {label: _start(tree, "throughput", f"{n}:{duration}", controller, caches[label], 1)
             for label, tree in trees.items()}
    return {label: _result(p)["rate"] for label, p in procs.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", default=BEFORE_COMPONENTS, help="git revision to compare with")
    ap.add_argument("--sizes", default="1,100,10000")
    ap.add_argument("--batch-duration", type=float, default=4.0,
                    help="flight duration (s) for n >= 1000 (throughput does not depend on it)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--controller", default="ndo-smc")
    ap.add_argument("--paired", action="store_true",
                    help="measure the two trees at the same time, one thread each")
    ap.add_argument("--no-cold", action="store_true", help="throughput only, no cold start")
    args = ap.parse_args()
    with checkout(args.against, "ftc-bench-kernels-") as (work, old):
        trees = {"this tree": ROOT, args.against[:10]: old}
        caches = {label: str(work / f"cache-{k}") for k, label in enumerate(trees)}
        if args.paired:    # compiled first, so that one tree's compile never overlaps a timing
            for label in trees:
                _run(trees[label], "throughput", "1:0.1", args.controller, caches[label])
        how = ("rounds with the two trees at the same time, one thread each" if args.paired
               else "alternating rounds")
        print(f"{args.controller} on paper-fault-accel, dt = 1 ms; best of {args.rounds} "
              f"{how}, scenario-steps per second")
        print(f"{'n':>7}  " + "  ".join(f"{label:>14}" for label in trees)
              + "     ratio  (rounds' ratios: median, range)")
        for n in (int(v) for v in args.sizes.split(",")):
            duration = 40.0 if n < 1000 else args.batch_duration
            best = {label: 0.0 for label in trees}
            ratios = []
            for _ in range(args.rounds):
                rates = _rates(trees, caches, n, duration, args.controller, args.paired)
                for label, rate in rates.items():
                    best[label] = max(best[label], rate)
                ratios.append(rates["this tree"] / rates[args.against[:10]])
            a, b = best.values()
            print(f"{n:>7}  " + "  ".join(f"{v:>14,.0f}" for v in best.values())
                  + f"  {a / b:>8.3f}  ({statistics.median(ratios):.3f}, "
                    f"{min(ratios):.3f}-{max(ratios):.3f})")
        if args.no_cold:
            return
        print("\ncold start of simulate (s): empty cache, then the same call with it filled")
        print(f"{'call':<34}" + "".join(f"{label + ' cold':>17}{'warm':>7}" for label in trees))
        for what, arg in (("one controller", "one"), ("pid, smc, ndo-smc in one batch", "all")):
            row = {}
            for label, tree in trees.items():
                colds, warms = [], []
                for r in range(args.rounds):
                    cache = str(work / f"cold-{label.replace(' ', '-')}-{arg}-{r}")
                    colds.append(_run(tree, "cold", arg, args.controller, cache)["wall"])
                    warms.append(_run(tree, "cold", arg, args.controller, cache)["wall"])
                row[label] = (min(colds), min(warms))
            print(f"{what:<34}" + "".join(f"{c:>17.2f}{w:>7.2f}" for c, w in row.values()))


if __name__ == "__main__":
    main()
