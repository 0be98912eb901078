"""Are this tree's results the same bits as another revision's?

Simulates every built-in scenario under every built-in controller (one batch per tree, traces at
every step) in this tree and in ``--against`` (checked out with ``git worktree``), each in a
fresh interpreter with its own empty cache, and compares every trace column, metric, status and
end time with ``numpy.array_equal`` (NaN equal to NaN). A kernel change meant to be exact (a
reordering of work, a value computed once instead of many times) must print ``0 differ``.
``--strict-math`` runs both trees with ``FTC_STRICT_MATH=1`` (libm's functions instead of the
vectorised ones of ``ftcanalysis.fastmath``; a revision from before that module ignores it), for
a change that is exact only then.

Usage: ``python bench/identical.py [--against REV] [--duration 10] [--strict-math]``
"""

import argparse
import subprocess
import sys
import tempfile

import numpy as np

from _trees import IMPORT_TREE, ROOT, checkout

_WORKER = IMPORT_TREE + r'''
out, duration = sys.argv[2], sys.argv[3]
import numpy as np
from ftcanalysis.scenarios import builtin_names, load_scenario
from ftcanalysis.simulator import simulate
names = ["pid", "smc", "ndo-smc"]
runs = [(s, c) for s in builtin_names() for c in names]
scenarios = [load_scenario(s, [f"duration={duration}"]) for s, _ in runs]
r = simulate(scenarios, [c for _, c in runs], traces=True, trace_every=1)
arrays = {"status": np.asarray(r.status, dtype=str), "t_end": r.t_end}
for k, v in r.metrics.items():
    arrays[f"metric/{k}"] = v
for i, (s, c) in enumerate(runs):
    for col, values in r.trace(i).items():
        arrays[f"trace/{s}/{c}/{col}"] = values
np.savez(out, **arrays)
'''


def _simulate(tree, out, duration, cache, strict=False):
    env = {"FTC_CACHE_DIR": cache, "PATH": "/usr/bin:/bin",
           "FTC_STRICT_MATH": "1" if strict else ""}
    subprocess.run([sys.executable, "-c", _WORKER, str(tree), str(out), str(duration)],
                   env=env, check=True, cwd=tempfile.gettempdir())
    return np.load(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", default="HEAD", help="git revision to compare with")
    ap.add_argument("--duration", type=float, default=10.0, help="flight duration (s)")
    ap.add_argument("--strict-math", action="store_true", help="both with FTC_STRICT_MATH=1")
    args = ap.parse_args()
    with checkout(args.against, "ftc-bench-identical-") as (work, old):
        a = _simulate(ROOT, work / "new.npz", args.duration, str(work / "cache-new"),
                      args.strict_math)
        b = _simulate(old, work / "old.npz", args.duration, str(work / "cache-old"),
                      args.strict_math)
    if set(a.files) != set(b.files):
        print(f"the arrays differ in name: {sorted(set(a.files) ^ set(b.files))[:10]}")
        sys.exit(1)
    differ = [k for k in a.files if not np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind
                                                       == "f")]
    print(f"{len(a.files)} arrays of every built-in scenario x pid, smc, ndo-smc "
          f"({args.duration:g} s, every step traced{', strict math' if args.strict_math else ''})"
          f" against {args.against}: "
          f"{len(differ)} differ")
    for k in differ[:20]:
        x, y = a[k], b[k]
        print(f"  {k}: max |difference| {np.nanmax(np.abs(x - y)) if x.dtype.kind == 'f' else '-'}")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
