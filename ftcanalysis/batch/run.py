"""Running a sweep in vectorised chunks on an executor, into its results store (layer L7).

Executors (:data:`EXECUTORS`):

* ``local``: in this process, one core, chunk after chunk (the reference and debugging path);
* ``process``: a pool of single-threaded worker processes (default: one per core); a chunk whose
  worker dies is submitted again, never lost;
* ``dask``: a ``distributed.Client`` at ``--scheduler ADDR``, or a local cluster of one
  single-threaded worker process per core; tasks are submitted with ``pure=False`` and dask
  reschedules the tasks of a worker that dies.

Each chunk is one call of the batch simulator with streamed metrics (no traces), so memory does
not grow with flight duration; the parent process alone writes to the store, one transaction
per chunk.
"""

import dataclasses
import json
import math
import os
import sys
import threading
import time
from dataclasses import dataclass

from .._config import build
from .._fork import die_with_parent, stops_deferred
from .._output import MARKER, SWEEP_FILES, dumps, write_atomic, write_marker
from ..controllers import plugin_paths
from ..metrics import METRIC_NAMES
from ..scenarios import Scenario
from ..simulator import simulate
from .spec import case_scenario, case_table
from .store import ResultStore, StoreError, store_lock
from .summary import summarize

__all__ = ["EXECUTORS", "run_sweep", "SweepOutcome", "run_chunk"]

EXECUTORS = ("local", "process", "dask")
DEFAULT_CHUNK = 64
_MAX_ATTEMPTS = 4


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did: paths, counts, the summary and the wall times (s)."""

    store: str
    csv: str
    html: str | None
    total: int
    ran: int
    summary: dict
    timings: dict


def _cell(value):
    return value if isinstance(value, (int, float, str)) and not isinstance(value, bool) \
        else json.dumps(value)


#: Runs simulated together inside a chunk between two progress reports: the simulator's calls
#: are few and large, so that its kernels' lanes stay full and its per-call work (the shared
#: disturbance table of a flight, tens of ms for 40 s) is paid once for many runs.
PROGRESS_STEP = 64


def run_chunk(base, axis_keys, items, threads=1, plugins=(), progress=None):
    """Simulate one chunk; returns its store rows, in the order of ``items``.

    The chunk's runs are simulated grouped by composition (controller and stages), so that
    each kernel call takes many runs of its composition (:func:`~ftcanalysis.simulator.simulate`
    advances them eight at a time; a run's results do not depend on its neighbours).

    Parameters
    ----------
    base : dict
        Scenario table of the sweep (``SweepSpec.base``).
    axis_keys : tuple of str
    items : list of (case, seed, controller, axis values)
    threads : int
        numba threads for this call (1 in pool workers, so that workers do not oversubscribe).
    plugins : sequence of str
        Plugin files that register the sweep's user controllers (loaded once per process).
    progress : callable or queue, optional
        Told the number of runs finished after every :data:`PROGRESS_STEP` runs (a callable
        is called with it; a queue, from a worker process, is ``put`` it).
    """
    import numba

    from ..controllers import load_plugins
    from ..simulator import composition_of

    load_plugins(plugins)

    previous = numba.get_num_threads()
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    try:
        built, whole = {}, build(Scenario, base)
        for case, seed, _, values in items:
            if (case, seed) not in built:
                built[case, seed] = case_scenario(whole, case_table(base, axis_keys, values,
                                                                    seed), axis_keys)
        scenarios = [built[case, seed] for case, seed, _, _ in items]
        names = [it[2] for it in items]
        # runs of one composition next to each other (stable: in the chunk's order otherwise)
        keys = [dataclasses.astuple(composition_of(s, c)) for s, c in zip(scenarios, names)]
        order = sorted(range(len(items)), key=keys.__getitem__)
        scenarios, names = [scenarios[i] for i in order], [names[i] for i in order]
        if progress is None:
            result = simulate(scenarios, names, traces=False)
        else:
            report = progress if callable(progress) else progress.put
            parts = []
            for k in range(0, len(items), PROGRESS_STEP):
                parts.append(simulate(scenarios[k:k + PROGRESS_STEP],
                                      names[k:k + PROGRESS_STEP], traces=False))
                report(len(parts[-1]))
            result = type(parts[0]).concat(parts)
    finally:
        numba.set_num_threads(previous)
    rows = [None] * len(items)
    for j, i in enumerate(order):
        case, seed, ctrl, values = items[i]
        metrics = [float(result.metrics[m][j]) for m in METRIC_NAMES]
        # in the order of store_columns
        rows[i] = (case, *(_cell(v) for v in values), ctrl, seed, str(result.status[j]),
                   float(result.t_end[j]),
                   *(None if not math.isfinite(v) else v for v in metrics))
    return rows


def _load_kernels(spec, items, plugins):
    """Compile the kernels of a chunk's compositions that numba's disk cache lacks, in this
    process before the workers start, so that they load them from the disk cache instead of
    each compiling them (seconds per kernel and worker on a cold cache); several missing
    kernels compile at the same time (:func:`~ftcanalysis.simulator.simulate`, a flight of ten
    steps of each controller on the chunk's first case). When the cache has them all, nothing
    is loaded here: the workers load them (about 0.2 s a kernel)."""
    from ..controllers import load_plugins
    from ..kernel import build_kernel
    from ..simulator import _needs_compiling, composition_of

    load_plugins(plugins)
    case, seed, _, values = items[0]
    scenario = build(Scenario, case_table(spec.base, spec.axis_keys, values, seed))
    if not any(_needs_compiling(build_kernel(composition_of(scenario, name)))
               for name in spec.controllers):
        return
    short = dataclasses.replace(scenario, duration=10 * scenario.dt)
    simulate([short] * len(spec.controllers), list(spec.controllers), traces=False)


def _chunks(spec, todo, size):
    items = [(c, s, ctrl, spec.cases[c]) for c, s, ctrl in todo]
    return [items[i:i + size] for i in range(0, len(items), size)]


class _LineProgress:
    """Progress as plain lines on stderr (when it is not a terminal): runs done, rate and time
    left, at most one line per ``every`` seconds and a last one at the end."""

    def __init__(self, total, every=2.0, stream=None):
        self.total, self.done, self.every = total, 0, every
        self.stream = stream or sys.stderr
        self.t0 = self.last = time.perf_counter()

    def update(self, n):
        self.done += n
        now = time.perf_counter()
        if now - self.last >= self.every or self.done >= self.total:
            self.last = now
            rate = self.done / max(now - self.t0, 1e-9)
            left = (self.total - self.done) / rate if rate > 0 else float("inf")
            print(f"ftc sweep: {self.done}/{self.total} runs ({100 * self.done / self.total:.0f} "
                  f"%), {rate:.1f} runs/s, about {left:.0f} s left", file=self.stream,
                  flush=True)

    def close(self):
        pass


def _progress(total, show=True):
    """A progress display of ``total`` runs: a bar on a terminal, lines otherwise, or None."""
    if not show or total == 0:
        return None
    if not sys.stderr.isatty():
        return _LineProgress(total)
    try:
        from tqdm import tqdm
    except ImportError:                   # the bar is optional
        return _LineProgress(total)
    return tqdm(total=total, unit="run", file=sys.stderr, dynamic_ncols=True, desc="ftc sweep")


def default_chunk(runs, workers):
    """Runs per chunk: at least 4 chunks per worker when there are enough runs (finer
    progress, and a lost worker costs little), at most :data:`DEFAULT_CHUNK`."""
    return max(1, min(DEFAULT_CHUNK, -(-runs // (4 * max(1, workers)))))


def _unguarded_main():
    """Whether the program is a script without an ``if __name__ == "__main__":`` guard (spawned
    workers import it, and would run the sweep again instead of their chunk)."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if not path or not os.path.isfile(path):
        return False
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            text = fh.read()
    except OSError:
        return False
    return "__name__" not in text


def _import_the_summary_modules(html):
    """Import what the summary and the page need after the runs (SciPy's statistics about
    1.2 s, matplotlib's figure modules about 0.7 s), while a sweep's last workers run."""
    import scipy.stats  # noqa: F401

    if html:
        import matplotlib.backends.backend_svg  # noqa: F401
        import matplotlib.figure  # noqa: F401


def _run_local(spec, chunks, write, bar, plugins):
    progress = None if bar is None else bar.update
    for chunk in chunks:
        write(run_chunk(spec.base, spec.axis_keys, chunk, threads=1, plugins=plugins,
                        progress=progress), None)


_WORKER = {}      # in a pool worker only: the queue its chunks report finished runs to


def _worker_init(queue, parent):
    """Set up a pool worker: its progress queue, and death with its parent (``kill -9`` of a
    sweep must not leave workers, and through them the resource tracker, running)."""
    _WORKER["progress"] = queue
    die_with_parent(parent)


def _worker_chunk(base, axis_keys, items, plugins):
    return run_chunk(base, axis_keys, items, 1, plugins, progress=_WORKER.get("progress"))


def _drain(queue, bar, stop):
    """Move the workers' run counts to the progress display until ``stop`` is set and the
    queue is empty (the counts of the last chunks reach the display too)."""
    import queue as queues

    while True:
        try:
            bar.update(queue.get(timeout=0.2 if not stop.is_set() else 0.05))
        except queues.Empty:
            if stop.is_set():
                return
        except (OSError, EOFError, ValueError):      # a worker died while writing to it
            return


def _run_process(spec, chunks, write, bar, workers, plugins):
    import multiprocessing

    # spawn, not fork: numba's thread pool in this process must not be forked
    context = multiprocessing.get_context("spawn")
    queue = stop = drainer = None
    if bar is not None:             # per-run progress: workers count their finished runs
        queue, stop = context.Queue(), threading.Event()
        drainer = threading.Thread(target=_drain, args=(queue, bar, stop), daemon=True)
        with stops_deferred():
            drainer.start()
    try:
        _process_loop(spec, chunks, write, workers, plugins, context, queue)
    finally:
        if stop is not None:
            stop.set()
            drainer.join(2.0)


def _process_loop(spec, chunks, write, workers, plugins, context, queue):
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    pending = list(range(len(chunks)))
    attempts = [0] * len(chunks)
    while pending:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                   initializer=_worker_init, initargs=(queue, os.getpid()))
        futures = {}
        try:
            for k in pending:
                attempts[k] += 1
                futures[pool.submit(_worker_chunk, spec.base, spec.axis_keys, chunks[k],
                                    plugins)] = k
            broken = []
            waiting = set(futures)
            while waiting:
                finished, waiting = wait(waiting, return_when=FIRST_COMPLETED)
                for fut in finished:
                    k = futures[fut]
                    try:
                        rows = fut.result()
                    except BrokenProcessPool:
                        broken.append(k)
                        continue
                    write(rows, None)
                    pending.remove(k)
            if broken and len(pending) == len(chunks) and _unguarded_main():
                raise StoreError(
                    "the process executor's workers could not start: a script that calls "
                    "run_sweep(..., 'process') must call it under "
                    "'if __name__ == \"__main__\":' (each worker imports the script)")
            for k in broken:
                if attempts[k] >= _MAX_ATTEMPTS:
                    raise StoreError(f"chunk {k} lost its worker {attempts[k]} times; the "
                                     "store keeps every finished run (--resume retries)")
        except BaseException:
            # interrupted: stop the workers now rather than after their chunks
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


#: Seconds to wait for a dask scheduler to answer.
CONNECT_TIMEOUT = 10


def check_scheduler(address):
    """Raise StoreError unless ``address`` is a dask scheduler address (``tcp://host:port``)."""
    import re

    m = re.fullmatch(r"(tcp|tls)://([A-Za-z0-9._-]+|\[[0-9A-Fa-f:.]+\]):(\d{1,5})", address)
    if not m or not 0 < int(m.group(3)) < 65536:
        raise StoreError(f"--scheduler: {address!r} is not a dask scheduler address "
                         "(tcp://HOST:PORT)")


def _probe(address):
    """Raise StoreError unless something at ``address`` (tcp) speaks first, as a dask
    scheduler does after accepting a connection (an HTTP server or a silent listener waits)."""
    import socket

    host, port = address[len("tcp://"):].rsplit(":", 1)
    try:
        with socket.create_connection((host.strip("[]"), int(port)),
                                      timeout=CONNECT_TIMEOUT) as sock:
            sock.settimeout(CONNECT_TIMEOUT)
            if not sock.recv(1):
                raise ConnectionError("closed the connection")
    except TimeoutError:
        raise StoreError(f"--scheduler: {address} accepted but sent nothing within "
                         f"{CONNECT_TIMEOUT} s: not a dask scheduler") from None
    except OSError as exc:
        raise StoreError(f"--scheduler: no dask scheduler at {address} "
                         f"({exc.strerror or exc})") from None


def _connect(address):
    from distributed import Client

    if address.startswith("tcp://"):
        _probe(address)
    try:
        return Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise StoreError(f"--scheduler: no dask scheduler answered at {address} within "
                         f"{CONNECT_TIMEOUT} s ({type(exc).__name__})") from None
    except Exception as exc:        # something else answered: an HTTP server, garbage
        raise StoreError(f"--scheduler: {address} did not answer as a dask scheduler "
                         f"({type(exc).__name__})") from None


def _run_dask(spec, chunks, write, bar, workers, scheduler, plugins):
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise StoreError("the dask executor needs the dask extra: pip install '.[dask]'") \
            from None
    import importlib.util

    cluster = None
    dashboard = importlib.util.find_spec("bokeh") is not None
    if scheduler:
        client = _connect(scheduler)
    else:
        import signal

        # the cluster's processes ignore SIGINT: Ctrl-C reaches this process alone, which
        # closes the cluster in order (workers first), instead of every worker printing its
        # traceback of a scheduler that vanished
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0" if dashboard else None,
                                   silence_logs=50)
        finally:
            signal.signal(signal.SIGINT, previous)
        client = Client(cluster)
    try:
        if dashboard and client.dashboard_link:
            print(f"ftc sweep: dask dashboard at {client.dashboard_link}", file=sys.stderr,
                  flush=True)
        # The scenario table travels with every chunk (a few kB), not scattered once: dask's
        # active memory manager drops the extra replicas of scattered data, and losing the
        # worker that kept the last one cancelled every chunk still to run ("already
        # forgotten"), so a lost worker ended the sweep instead of costing its chunk.
        pending = as_completed(
            client.submit(run_chunk, spec.base, spec.axis_keys, chunk, 1, plugins, pure=False)
            for chunk in chunks)
        for fut in pending:
            write(fut.result(), bar)
            # the rows are in the store: let the cluster forget the chunk, so that a worker
            # lost later does not make the scheduler compute it again
            fut.release()
            del fut
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _clear(out_dir):
    for name in SWEEP_FILES - {"results.sqlite-lock"}:
        path = os.path.join(out_dir, name)
        if os.path.exists(path):
            os.unlink(path)


def run_sweep(spec, out_dir, executor="local", workers=None, scheduler=None, resume=False,
              force=False, chunk_size=None, html=True, progress=True):
    """Run the sweep's missing runs and write the store, the CSV, the summary and the page.

    Parameters
    ----------
    spec : SweepSpec
    out_dir : str
    executor : {"local", "process", "dask"}
    workers : int, optional
        Worker processes (default: the number of cores).
    scheduler : str, optional
        Address of a dask scheduler (``tcp://host:8786``); a local cluster when omitted.
    resume : bool
        Finish the sweep already in ``out_dir`` (the same sweep file).
    force : bool
        Start again, deleting the results in ``out_dir``.
    chunk_size : int, optional
        Runs per simulator call (default: :func:`default_chunk` of the runs and workers).
    html : bool
        Write ``index.html``.
    progress : bool
        Show progress on stderr (a bar on a terminal, a line every 2 s otherwise).

    Returns
    -------
    SweepOutcome
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {EXECUTORS}")
    import multiprocessing

    if getattr(multiprocessing.current_process(), "_inheriting", False):
        # a spawned worker importing a script that has no __main__ guard: touch nothing
        raise StoreError("run_sweep called while a worker process starts (the script needs "
                         "'if __name__ == \"__main__\":')")
    workers = workers or os.cpu_count() or 1
    if scheduler is not None:
        check_scheduler(scheduler)          # before anything is written
    made_folder = not os.path.exists(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    store_path = os.path.join(out_dir, "results.sqlite")
    if os.path.islink(store_path):
        # the store is never opened through a link (it would be written where the link points)
        if resume:
            raise StoreError(f"{store_path}: is a symbolic link; a store is never resumed "
                             "through one")
        os.unlink(store_path)
    lock = store_lock(store_path)       # before anything is cleared: one sweep per folder
    try:
        if force:
            _clear(out_dir)
        store = ResultStore(store_path, spec, create=not resume, lock=lock)
        write_marker(out_dir, "ftc sweep")
    except BaseException:
        lock.close()
        raise
    t0 = time.perf_counter()
    timings = {"writing": 0.0}
    written = False
    try:
        done = store.done()
        todo = [r for r in spec.runs() if r not in done]
        bar = _progress(len(todo), progress)

        importer, left = None, len(todo)

        def write(rows, bar):
            nonlocal written, importer, left
            left -= len(rows)
            if importer is None and executor != "local" and left <= tail:
                # the last chunks: a core is idle, on which this process, waiting for the
                # workers, imports what comes after the runs
                importer = threading.Thread(target=_import_the_summary_modules, args=(html,),
                                            daemon=True, name="ftc-imports")
                importer.start()
            t = time.perf_counter()
            store.add(rows)
            written = True
            timings["writing"] += time.perf_counter() - t
            if bar is not None:
                bar.update(len(rows))

        if chunk_size is None:
            chunk_size = default_chunk(len(todo), 1 if executor == "local" else workers)
        chunk_size = max(1, int(chunk_size))
        chunks = _chunks(spec, todo, chunk_size)
        tail = chunk_size * (workers - 1)       # runs of the chunks in flight on the others
        plugins = plugin_paths(spec.controllers)
        try:
            if executor == "local":
                _run_local(spec, chunks, write, bar, plugins)
            elif executor == "process":
                if chunks:
                    _load_kernels(spec, chunks[0], plugins)
                _run_process(spec, chunks, write, bar, workers, plugins)
            else:
                _run_dask(spec, chunks, write, bar, workers, scheduler, plugins)
        finally:
            if importer is not None:
                importer.join()
            if bar is not None:
                bar.close()
        timings["running"] = time.perf_counter() - t0
        rows = store.rows()
        summary = summarize(spec, rows, store.columns)
        csv_path = os.path.join(out_dir, "results.csv")
        write_atomic(csv_path, store.csv_text(rows))
        write_atomic(os.path.join(out_dir, "summary.json"), dumps(summary))
    except BaseException:
        store.close()
        if not resume and not written and not done:
            # a new store that received no row: nothing is lost, and nothing is left behind
            # to block the next run
            for name in ("results.sqlite", "results.sqlite-wal", "results.sqlite-shm",
                         "results.sqlite-lock", MARKER):
                path = os.path.join(out_dir, name)
                if os.path.exists(path):
                    os.unlink(path)
            if made_folder and not os.listdir(out_dir):
                os.rmdir(out_dir)
        raise
    else:
        store.close()
    html_path = None
    if html:
        from ..report.sweep import render_sweep

        html_path = render_sweep(spec, summary, out_dir, rows, store.columns)
    timings["total"] = time.perf_counter() - t0
    return SweepOutcome(store=store_path, csv=csv_path, html=html_path,
                        total=len(spec.runs()), ran=len(todo), summary=summary,
                        timings=timings)

