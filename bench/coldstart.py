"""Cold and warm ``ftc simulate`` and ``ftc report`` of an installed wheel, with and without the
compiled kernels it ships, side by side in one run.

Builds this tree's wheel twice (``pip wheel --no-build-isolation``: with the kernels, and with
``FTC_BUNDLE=0``), installs each into a folder of its own (``pip install --no-deps --target``,
the dependencies are this environment's) and then, alternately for ``--rounds`` rounds, runs
each command in a fresh process: *cold* with an empty ``FTC_CACHE_DIR``, *warm* again with the
cache the cold run filled. Wall times in seconds, best and worst of the rounds.

Usage: ``python bench/coldstart.py [--rounds 2] [--skip-report]``
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SIMULATE = ["simulate", "--scenario", "paper-fault-accel", "--controller", "ndo-smc", "--json"]
REPORT = ["report"]


def _install(tmp, label, bundle):
    dist, site = tmp / f"dist-{label}", tmp / f"site-{label}"
    env = {**os.environ, "FTC_BUNDLE": "1" if bundle else "0"}
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "--no-build-isolation", "-w", str(dist), str(ROOT)], env=env, check=True)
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
    args = ap.parse_args()
    commands = {"ftc simulate": SIMULATE} if args.skip_report else {
        "ftc simulate": SIMULATE, "ftc report": REPORT}
    with tempfile.TemporaryDirectory(prefix="ftc-coldstart-") as tmp:
        tmp = Path(tmp)
        sites = {"shipped kernels": _install(tmp, "shipped", True),
                 "no kernels shipped": _install(tmp, "none", False)}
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
        print(f"{'command':14} {'install':20} {'cold (s)':>14} {'warm (s)':>14}")
        for name in commands:
            for label in sites:
                cold, warm = times[(name, label, "cold")], times[(name, label, "warm")]
                print(f"{name:14} {label:20} {min(cold):6.2f}-{max(cold):<7.2f}"
                      f"{min(warm):6.2f}-{max(warm):<7.2f}")


if __name__ == "__main__":
    main()
