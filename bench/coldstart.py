"""Cold and warm ``ftc simulate`` and ``ftc report`` of an installed wheel, with and without the
compiled kernels it ships, side by side in one run.

Builds this tree's wheel twice (``pip wheel --no-build-isolation``: with the kernels, and with
``FTC_BUNDLE=0``), installs each into a folder of its own (``pip install --no-deps --target``,
the dependencies are this environment's) and then, alternately for ``--rounds`` rounds, runs
each command in a fresh process: *cold* with an empty ``FTC_CACHE_DIR``, *warm* again with the
cache the cold run filled. Wall times in seconds, best and worst of the rounds, and the median.

With ``--against REV`` the other revision's wheel with its kernels (checked out with ``git
worktree``) takes the place of the wheel without them, so that the two trees' shipped installs
alternate in one run.

Usage: ``python bench/coldstart.py [--rounds 2] [--skip-report] [--against REV]``
"""

import argparse
import contextlib
import os
import statistics
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _trees import checkout

ROOT = Path(__file__).resolve().parent.parent
SIMULATE = ["simulate", "--scenario", "paper-fault-accel", "--controller", "ndo-smc", "--json"]
REPORT = ["report"]


def _install(tmp, label, bundle, tree=ROOT):
    dist, site = tmp / f"dist-{label}", tmp / f"site-{label}"
    env = {**os.environ, "FTC_BUNDLE": "1" if bundle else "0"}
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "--no-build-isolation", "-w", str(dist), str(tree)], env=env, check=True)
    wheel = next(dist.glob("*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                    str(site), str(wheel)], check=True)
    return site


def _ftc(site, cache, args, cwd):
    env = {**os.environ, "PYTHONPATH": str(site), "FTC_CACHE_DIR": str(cache)}
    env.pop("NUMBA_CACHE_DIR", None)
    code = "import sys; from ftcanalysis.cli import run; sys.argv[0] = 'ftc'; run()"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code, *args], env=env, cwd=cwd, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--skip-report", action="store_true")
    ap.add_argument("--against", metavar="REV", default=None,
                    help="another revision's shipped wheel instead of this tree's unshipped one")
    args = ap.parse_args()
    commands = {"ftc simulate": SIMULATE} if args.skip_report else {
        "ftc simulate": SIMULATE, "ftc report": REPORT}
    with contextlib.ExitStack() as stack:
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="ftc-coldstart-")))
        sites = {"shipped kernels": _install(tmp, "shipped", True)}
        if args.against:
            _, old = stack.enter_context(checkout(args.against))
            sites[f"{args.against[:12]} shipped"] = _install(tmp, "against", True, old)
        else:
            sites["no kernels shipped"] = _install(tmp, "none", False)
        times = {}
        for r in range(args.rounds):
            for name, cmd in commands.items():
                for label, site in sites.items():
                    cache, cwd = tmp / f"cache-{label}-{r}", tmp / f"cwd-{label}-{r}"
                    cwd.mkdir(exist_ok=True)
                    for state in ("cold", "warm"):
                        wall = _ftc(site, cache, cmd, cwd)
                        times.setdefault((name, label, state), []).append(wall)
                    shutil.rmtree(cache)
        print(f"{'command':14} {'install':20} {'cold (s): range':>16} {'median':>7}"
              f" {'warm (s): range':>16} {'median':>7}")
        for name in commands:
            for label in sites:
                cells = []
                for state in ("cold", "warm"):
                    t = times[(name, label, state)]
                    cells.append(f"{min(t):7.2f}-{max(t):<8.2f} {statistics.median(t):7.2f}")
                print(f"{name:14} {label:20} {cells[0]} {cells[1]}")


if __name__ == "__main__":
    main()
