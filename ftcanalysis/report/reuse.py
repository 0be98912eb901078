"""Figures and trace files of earlier reports, reused when everything they are made of is the
same (layer L7).

A report's figures are a function of the runs' traces, the scenario, the registered controllers
(their colours) and the plotting code; its trace CSVs of the traces alone. Each is cached under
a SHA-256 digest of exactly those inputs (every array byte, every value of the scenario) in a
cache folder keyed by the package's source hash and matplotlib's version, so a changed input,
plotting function or library draws anew and an unchanged one is read back as it was written (the
SVGs are deterministic, so a reused figure is the one that would be drawn). A report that
changes one scenario redraws that scenario's figures only.
"""

import contextlib
import dataclasses
import functools
import hashlib
import os

import numpy as np

from .._cache import cache_dir, load_json, store_json, trim
from .._output import write_atomic

__all__ = ["digest", "figures", "write_traces", "trim_traces", "MAX_BYTES"]

#: Largest size of each of the two caches (figures, trace files); the least recently used
#: entries go first.
MAX_BYTES = 512 * 2**20


def _feed(h, obj):
    """Add ``obj`` to the hash ``h`` unambiguously (type tags, lengths, sorted keys)."""
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        h.update(f"a{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes() if a.dtype != object else repr(a.tolist()).encode())
    elif dataclasses.is_dataclass(obj) and hasattr(obj, "to_dict"):
        h.update(b"S")
        _feed(h, obj.to_dict())
    elif isinstance(obj, dict):
        h.update(f"d{len(obj)}".encode())
        for k in sorted(obj, key=repr):
            _feed(h, k)
            _feed(h, obj[k])
    elif isinstance(obj, (list, tuple)):
        h.update(f"l{len(obj)}".encode())
        for v in obj:
            _feed(h, v)
    elif obj is None or isinstance(obj, (bool, int, float, str, np.generic)):
        text = repr(obj.item() if isinstance(obj, np.generic) else obj)
        h.update(f"{type(obj).__name__}{len(text)}:{text}".encode())
    else:
        raise TypeError(f"cannot digest a {type(obj).__name__}")


def digest(*parts):
    """SHA-256 (hex) of ``parts``: arrays, scenarios, dicts, lists and plain values."""
    h = hashlib.sha256()
    _feed(h, parts)
    return h.hexdigest()


def _result_parts(result):
    """What a figure of a :class:`~ftcanalysis.simulator.SimResult` can show."""
    traces = [result.traces[i, :result.trace_rows[i]] for i in range(len(result))]
    return (result.scenarios, result.controllers, [str(s) for s in result.status],
            np.asarray(result.t_end), result.trace_names, traces)


@functools.lru_cache(maxsize=None)
def _matplotlib_version():
    """The installed matplotlib's version, from its metadata: a report whose figures are all
    cached does not import matplotlib (0.19-0.25 s to import after NumPy and numba)."""
    from importlib.metadata import version

    return version("matplotlib")


def _job_key(func, args, digests):
    """The cache key of a job; ``digests`` (``id -> (arg, digest)``) holds the digests of the
    arguments of the jobs before, so that an argument several jobs share (a scenario's runs,
    one job per figure) is digested once."""
    from ..controllers import controller_names

    def of(a):
        if id(a) not in digests:
            digests[id(a)] = (a, digest(_result_parts(a) if hasattr(a, "trace_rows") else a))
        return digests[id(a)][1]

    return {"function": f"{func.__module__}.{func.__qualname__}",
            "matplotlib": _matplotlib_version(), "controllers": controller_names(),
            "inputs": digest(*[of(a) for a in args])}


def figures(jobs, start, use_cache=True):
    """Start making ``[func(*args) for func, args in jobs]`` (each a list of ``(caption,
    svg)``): the figures of earlier reports whose inputs are the same are read, and
    ``start(missing_jobs)`` starts drawing the others and returns a ``collect()`` that gives
    them. Returns a ``collect()`` that gives every job's figures (and caches the new ones)."""
    digests = {}
    keys = ([_job_key(func, args, digests) for func, args in jobs] if use_cache
            else [None] * len(jobs))
    out = [load_json("figures", k, touch=True) if use_cache else None for k in keys]
    missing = [i for i, v in enumerate(out) if v is None]
    drawing = start([jobs[i] for i in missing]) if missing else list

    def collect():
        for i, figs in zip(missing, drawing()):
            out[i] = figs
            if use_cache:
                store_json("figures", keys[i], [list(f) for f in figs])
        folder = cache_dir("figures") if missing and use_cache else None
        if folder is not None:
            trim(folder, MAX_BYTES)
        return [[tuple(f) for f in figs] for figs in out]

    return collect


def write_traces(result, i, path, use_cache=True):
    """Write run ``i``'s trace CSV to ``path`` (atomically), copying the file of an earlier
    report with the same traces and columns when the cache holds one. Returns whether a file
    was added to the cache (then :func:`trim_traces` keeps it within :data:`MAX_BYTES`)."""
    folder = cache_dir("traces") if use_cache else None
    if folder is None:
        result.to_csv(path, i)
        return False
    name = digest(result.trace_names, result.traces[i, :result.trace_rows[i]])[:40] + ".csv"
    cached = os.path.join(folder, name)
    if not os.path.exists(cached):
        result.to_csv(path, i)
        try:
            write_atomic(cached, _blocks(path))
        except OSError:                           # the cache is an optimisation
            return False
        return True
    with contextlib.suppress(OSError):
        os.utime(cached)
    write_atomic(path, _blocks(cached))
    return False


def trim_traces():
    """Keep the trace-file cache within :data:`MAX_BYTES` (the least recently used go)."""
    folder = cache_dir("traces")
    if folder is not None:
        trim(folder, MAX_BYTES)


def _blocks(path, size=2**20):
    """The text of ``path`` in blocks of ``size`` characters."""
    with open(path, encoding="utf-8", newline="") as fh:
        while block := fh.read(size):
            yield block
