"""Timeline of a cold ``ftc report``: when each of its processes starts and ends, and its CPU.

Runs the report of this tree (``PYTHONPATH``, not an installed copy) in fresh interpreters with
a cache folder of its own: a first report compiles or copies the kernels into it (not shown),
then, for each round, every cache entry but the kernels is deleted and the report runs again,
traced. Each line is seconds since the interpreter started (after its imports of the tracer),
the process, and what happened: a progress line of the report, a forked process's start and end
with the CPU it used, the report's process waiting for and drawing the Bode figures, its exit
(CPU of the whole process), and the end of the process as the caller saw it (the interpreter's
shutdown included). Where the cores wait for each other shows in the gaps.

Usage: ``python bench/timeline.py [--rounds 2] [-- REPORT ARGS...]``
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

TRACER = r'''
import os, sys, time
T0 = float(sys.argv[1])
del sys.argv[1]


def log(message):
    print(f"{time.time() - T0:7.2f} pid {os.getpid():<7} {message}", file=sys.__stderr__,
          flush=True)


import ftcanalysis._fork as fork
import ftcanalysis.report.render as render
import ftcanalysis.report.study as study

child = fork._child


def traced_child(func, share, send, parent):
    name = getattr(func, "__name__", None) or getattr(func, "func", func).__name__
    cpu = time.process_time()
    log(f"start {name} ({len(share)} jobs)")

    class Sender:
        def send(self, result):
            log(f"end {name}: {time.process_time() - cpu:.2f} s CPU")
            send.send(result)

        def close(self):
            send.close()

    child(func, share, Sender(), parent)


fork._child = traced_child
bode = render.bode_figures


def traced_bode(*args, **kwargs):
    cpu = time.process_time()
    log("Bode figures: start")
    out = bode(*args, **kwargs)
    log(f"Bode figures: end, {time.process_time() - cpu:.2f} s CPU")
    return out


render.bode_figures = traced_bode
complete = study.Study.complete


def traced_complete(self):
    log("waits for the checks and linear analyses")
    out = complete(self)
    log("has the checks and linear analyses")
    return out


study.Study.complete = traced_complete
from ftcanalysis.cli import run

sys.argv[0] = "ftc"


class Progress:
    """The report's progress lines, timed."""

    def write(self, text):
        for line in text.splitlines():
            if line.strip():
                log(line.strip())

    def flush(self):
        pass


sys.stderr = Progress()
try:
    run()
finally:
    log(f"exits, {time.process_time():.2f} s CPU")
'''


def _report(cache, out, args, traced):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "FTC_CACHE_DIR": str(cache)}
    env.pop("NUMBA_CACHE_DIR", None)
    t0 = time.time()
    cmd = [sys.executable, "-c", TRACER, repr(t0), "report", "--out", str(out), *args]
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=out.parent)
    end = time.time() - t0
    if p.returncode != 0:
        sys.exit(p.stderr[-3000:])
    if traced:
        print(p.stderr, end="")
        print(f"{end:7.2f} the process has ended (interpreter shutdown included)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("report_args", nargs="*", help="after --: arguments of ftc report")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="ftc-timeline-") as tmp:
        tmp = Path(tmp)
        cache = tmp / "cache"
        _report(cache, tmp / "warm-up", args.report_args, traced=False)
        for r in range(args.rounds):
            for entry in cache.iterdir():
                if not entry.name.startswith(("kernels-", "numba-")):
                    shutil.rmtree(entry)
            print(f"round {r + 1}: a cold report, its kernels in the cache")
            _report(cache, tmp / f"round-{r}", args.report_args, traced=True)


if __name__ == "__main__":
    main()
