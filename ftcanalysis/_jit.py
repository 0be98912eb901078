"""numba entry points: one place that decides how kernels are compiled and cached.

Only kernels called from Python are cached (callees are compiled into them). numba's own cache
checks the time stamp of the file that holds the cached function, not of its callees in other
files, so a cache could outlive a change to, say, the controllers. The cache therefore lives in a
folder named after a hash of every source file of the package: a changed file means a new folder.
It is under ``$FTC_CACHE_DIR`` or ``~/.cache/ftcanalysis`` (or the system temporary folder when the
home folder is not writable); ``NUMBA_CACHE_DIR``, when set, wins.
"""

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path

import numba
from numba.core import config

__all__ = ["njit", "cached_njit"]

_PACKAGE = Path(__file__).resolve().parent

#: Plain compiled helper (not cached on its own; compiled into the kernels that call it).
njit = numba.njit(cache=False, nogil=True, error_model="numpy")


def _source_hash():
    digest = hashlib.sha256(numba.__version__.encode())
    for path in sorted(_PACKAGE.rglob("*.py")):
        digest.update(path.relative_to(_PACKAGE).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _cache_dir():
    root = os.environ.get("FTC_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache",
                                                           "ftcanalysis")
    for base in (root, os.path.join(tempfile.gettempdir(), "ftcanalysis-cache")):
        path = os.path.join(base, "numba-" + _source_hash())
        try:
            os.makedirs(path, exist_ok=True)
            if os.access(path, os.W_OK):
                return path
        except OSError:
            continue
    return None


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
