"""numba entry points: one place that decides how kernels are compiled and cached.

Only kernels called from Python are cached (callees are compiled into them). numba's own cache
checks the time stamp of the file that holds the cached function, not of its callees in other
files, so a cache could outlive a change to, say, the controllers. The cache therefore lives in a
folder named after a hash of every source file of the package (:mod:`ftcanalysis._cache`): a
changed file means a new folder. ``NUMBA_CACHE_DIR``, when set, wins.
"""

import contextlib
import os

import numba
from numba.core import config

from ._cache import cache_dir

__all__ = ["njit", "cached_njit"]

def njit(func=None, internal=False, **options):
    """Compiled helper (not cached on its own; compiled into the kernels that call it).

    Use as ``@njit``, ``@njit(internal=True)`` for a helper that only compiled code calls (no
    CPython wrapper is generated for it: about 60 ms less compilation each) or with numba's
    options (``@njit(inline="always")``); the toolkit's ``nogil`` and NumPy error model apply.
    """
    if internal:
        options["no_cpython_wrapper"] = True
    decorate = numba.njit(cache=False, nogil=True, error_model="numpy", **options)
    return decorate if func is None else decorate(func)


def _cache_dir():
    return cache_dir("numba-" + numba.__version__)


@contextlib.contextmanager
def _numba_cache_dir():
    if os.environ.get("NUMBA_CACHE_DIR"):
        yield
        return
    previous = config.CACHE_DIR
    config.CACHE_DIR = _cache_dir() or previous
    try:
        yield
    finally:
        config.CACHE_DIR = previous


def cached_njit(**options):
    """Decorator for a kernel called from Python: compiled once, cached on disk."""

    def decorate(func):
        with _numba_cache_dir():
            return numba.njit(cache=True, nogil=True, error_model="numpy", **options)(func)

    return decorate
