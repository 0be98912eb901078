"""numba entry points: one place that decides how kernels are compiled and cached.

Only kernels called from Python are cached (callees are compiled into them). numba's own cache
checks the time stamp of the file that holds the cached function, not of its callees in other
files, so a cache could outlive a change to, say, the controllers. The cache therefore lives in a
folder named after a hash of every source file of the package (:mod:`ftcanalysis._cache`): a
changed file means a new folder. ``NUMBA_CACHE_DIR``, when set, wins.
"""

import contextlib
import os
import warnings

import numba
from numba.core import config
from numba.core.registry import CPUDispatcher

from . import _bundle
from ._cache import cache_dir

__all__ = ["njit", "cached_njit", "inlined", "CacheWarning"]


class CacheWarning(UserWarning):
    """numba's cache could not be written; the kernel was compiled for this process only."""


def njit(func=None, internal=False, **options):
    """Compiled helper (not cached on its own; compiled into the kernels that call it).

    Use as ``@njit``, ``@njit(internal=True)`` for a helper that only compiled code calls (no
    CPython wrapper is generated for it: about 60 ms less compilation each; a call from Python
    raises ``TypeError``, its ``py_func`` is the plain Python function) or with numba's
    options (``@njit(inline="always")``); the toolkit's ``nogil`` and NumPy error model apply.
    """
    if internal:
        options["no_cpython_wrapper"] = True
    jit = numba.njit(cache=False, nogil=True, error_model="numpy", **options)

    def decorate(f):
        dispatcher = jit(f)
        if internal:
            dispatcher.__class__ = _CompiledOnly
        return dispatcher

    return decorate if func is None else decorate(func)


#: numba options that leave a function's code as it is.
_NEUTRAL = ("nogil", "no_cpython_wrapper", "inline")


def inlined(dispatcher):
    """``dispatcher``'s function compiled into each of its compiled callers (numba's
    ``inline="always"``), or ``dispatcher`` itself when its options are not the kernels'.

    The kernels call the controller's step through this: a call of a compiled function passes
    each array as its seven fields, most of them on the stack, and the code around the call
    cannot be scheduled with the callee's. Inlined, the step's arithmetic is the same, operation
    for operation. A step compiled with options of its own (``fastmath``, Python's error model,
    bounds checks) is called as compiled, since inlined it would take the kernel's.
    """
    options = {k: v for k, v in dispatcher.targetoptions.items() if k != "nopython"}  # njit's
    own = {k: v for k, v in options.items() if k not in _NEUTRAL and v is not None}
    if own != {"error_model": "numpy"}:
        return dispatcher
    return numba.njit(**{**options, "inline": "always"})(dispatcher.py_func)


class _CompiledOnly(CPUDispatcher):
    """A helper compiled without a CPython wrapper (``njit(internal=True)``): numba would call
    it from Python through a wrapper it does not have, and the interpreter crashed; a call from
    Python raises instead. Compiled callers call it as before (numba types it as a dispatcher)."""

    def __call__(self, *args, **kwargs):
        name = f"{self.py_func.__module__}.{self.py_func.__qualname__}"
        raise TypeError(f"{name} is compiled for compiled callers only: call it from an @njit "
                        f"function, or call {name}.py_func (plain Python)")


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
    """Decorator for a kernel called from Python: compiled once, cached on disk (or loaded from
    the compiled files the package ships, :mod:`ftcanalysis._bundle`)."""

    def decorate(func):
        with _numba_cache_dir():
            dispatcher = numba.njit(cache=True, nogil=True, error_model="numpy", **options)(func)
        _bundle.install(dispatcher)
        _tolerate_cache_write_errors(dispatcher)
        return dispatcher

    return decorate


def _tolerate_cache_write_errors(dispatcher):
    """Make a failed write of numba's cache (a full disk, say) a warning, not an exception.

    numba compiles, adds the compiled overload to the dispatcher and only then saves it; its
    save raises the ``OSError`` out of the call. The cache is an optimisation: the kernel runs
    from memory. (numba has no public hook for this: its ``_cache`` attribute is wrapped.)
    """
    cache = getattr(dispatcher, "_cache", None)
    save = getattr(cache, "save_overload", None)
    if save is None:
        return

    def save_or_warn(sig, data):
        try:
            save(sig, data)
        except OSError as exc:
            where = getattr(cache, "cache_path", None)
            warnings.warn(f"cannot write numba's cache{f' in {where}' if where else ''} "
                          f"({exc.strerror or exc}); compiled for this process only",
                          CacheWarning, stacklevel=2)

    cache.save_overload = save_or_warn
