"""The toolkit's on-disk cache folder and the hash that keys it to the installed sources.

Everything cached is keyed by :func:`source_hash`, so a changed or upgraded package never reads
an older entry. Entries are JSON, numba's own files or Jinja2's compiled templates: nothing is
unpickled.
"""

import functools
import hashlib
import json
import os
import tempfile
from pathlib import Path

__all__ = ["source_hash", "cache_dir", "load_json", "has_json", "store_json", "trim"]

_PACKAGE = Path(__file__).resolve().parent
#: Whether libm's functions replace the vectorised ones (``FTC_STRICT_MATH`` set to anything but
#: ``""`` or ``"0"``, read at import; :mod:`ftcanalysis.fastmath`).
STRICT_MATH = os.environ.get("FTC_STRICT_MATH", "") not in ("", "0")


@functools.lru_cache(maxsize=None)
def source_hash():
    """Hash of every source file of the installed package (16 hex digits), and of whether
    libm's functions replace the vectorised ones (``FTC_STRICT_MATH``, :mod:`.fastmath`)."""
    digest = hashlib.sha256()
    if STRICT_MATH:
        digest.update(b"strict-math")
    for path in sorted(_PACKAGE.rglob("*.py")):
        digest.update(path.relative_to(_PACKAGE).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_dir(kind):
    """A writable folder ``<root>/<kind>-<source hash>``, or None.

    The root is ``$FTC_CACHE_DIR``, else the platform's cache folder for ftcanalysis
    (``platformdirs``: ``$XDG_CACHE_HOME/ftcanalysis`` or ``~/.cache/ftcanalysis`` on Linux),
    else the system temporary folder. Creating a new folder deletes those of other source hashes
    unused for 30 days.
    """
    import platformdirs

    root = os.environ.get("FTC_CACHE_DIR") or platformdirs.user_cache_dir("ftcanalysis")
    for base in (root, os.path.join(tempfile.gettempdir(), "ftcanalysis-cache")):
        path = os.path.join(base, f"{kind}-{source_hash()}")
        try:
            if not os.path.isdir(path):
                os.makedirs(path, exist_ok=True)
                _prune(base, kind, keep=path)
        except OSError:
            continue
        if os.access(path, os.W_OK):
            return path
    return None


def _prune(base, kind, keep, days=30):
    """Delete the folders of other source hashes of ``kind`` unused for ``days`` days."""
    import shutil
    import time

    cutoff = time.time() - days * 86400
    for entry in os.scandir(base):
        if (entry.is_dir() and entry.name.startswith(kind + "-") and entry.path != keep
                and len(entry.name) == len(kind) + 17 and entry.stat().st_mtime < cutoff):
            shutil.rmtree(entry.path, ignore_errors=True)


def _entry(kind, key):
    folder = cache_dir(kind)
    if folder is None:
        return None
    name = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:32]
    return os.path.join(folder, name + ".json")


def load_json(kind, key, touch=False):
    """The cached document for ``key`` (any JSON-able value), or None. ``touch``: mark the
    entry used now (for :func:`trim`)."""
    path = _entry(kind, key)
    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
        if touch:
            os.utime(path)
        return doc
    except (TypeError, OSError, ValueError):
        return None


def trim(folder, max_bytes):
    """Delete the least recently used files of ``folder`` until it holds at most ``max_bytes``
    (errors are ignored: the cache is an optimisation)."""
    try:
        entries = [e for e in os.scandir(folder) if e.is_file()]
        stats = [(e.stat().st_mtime, e.stat().st_size, e.path) for e in entries]
    except OSError:
        return
    total = sum(size for _, size, _ in stats)
    for _, size, path in sorted(stats):
        if total <= max_bytes:
            break
        try:
            os.unlink(path)
            total -= size
        except OSError:
            pass


def has_json(kind, key):
    """Whether the cache holds a document for ``key`` (without reading it)."""
    path = _entry(kind, key)
    return path is not None and os.path.isfile(path)


def store_json(kind, key, doc):
    """Cache ``doc`` under ``key``; failures are ignored (the cache is an optimisation)."""
    path = _entry(kind, key)
    if path is None:
        return
    try:
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), suffix=".tmp")
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(doc, fh)
        os.replace(tmp, path)
    except OSError:
        pass
