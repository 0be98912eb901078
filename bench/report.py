"""Wall time of the default report, by stage (symbolic, linear, simulation, plotting, rendering).

The analyses run without the on-disk cache and every figure and trace file is drawn and
written (their full cost: no reuse of an earlier report's); the compiled simulator is loaded
(and compiled if needed) before the clock starts.

Usage: ``python bench/report.py [--out DIR]``
"""

import argparse
import os
import tempfile
import time

from ftcanalysis.controllers import controller_names
from ftcanalysis.report import DEFAULT_SCENARIOS, render_report, run_study
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import simulate


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    scenarios = [load_scenario(n) for n in DEFAULT_SCENARIOS]
    short = [load_scenario(n, ["duration=0.1"]) for n in DEFAULT_SCENARIOS]
    for name in controller_names():                 # load (or compile) every kernel it runs
        simulate(short, name)
    t0 = time.perf_counter()
    study = run_study(scenarios, use_cache=False)
    out = args.out or tempfile.mkdtemp(prefix="ftc-report-bench-")
    written = render_report(study, out, use_cache=False)
    total = time.perf_counter() - t0
    t = written["timings"]
    print(f"default report ({len(scenarios)} scenarios x 3 controllers), caches off, "
          "nothing reused")
    print(f"{'stage':<12} {'wall[s]':>8}  {'share':>6}")
    for stage in ("symbolic", "linear", "simulation", "plotting", "rendering", "writing data"):
        print(f"{stage:<12} {t[stage]:>8.2f}  {t[stage] / total:>6.1%}")
    print(f"{'total':<12} {total:>8.2f}")
    drawing = t["plotting"] + t["rendering"]
    numerics = t["simulation"] + t["symbolic"] + t["linear"]
    print(f"plotting + rendering {drawing:.2f} s, simulation + analysis {numerics:.2f} s "
          f"(ratio {drawing / numerics:.2f})")
    size = os.path.getsize(written["index"])
    print(f"page: {written['index']} ({size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
