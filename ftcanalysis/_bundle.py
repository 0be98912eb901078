"""Compiled kernels shipped in the package: built with the wheel, copied into the cache on use.

``pip install .`` builds a wheel on the machine it installs on; its build step (``setup.py``)
runs :func:`build`, which compiles the kernels of every built-in scenario under every built-in
controller (and the plant's batch right-hand side the linear analysis calls) and puts numba's
cache files for them into the package (``ftcanalysis/compiled/``), with a manifest of what they
were compiled from. When a process first decorates one of these functions
(:func:`ftcanalysis._jit.cached_njit`), :func:`install` copies its files into numba's cache
folder if they are missing there, so the first call loads instead of compiling.

Nothing is trusted that numba would not trust itself: a file set is used only when the manifest's
package source hash, numba, NumPy and Python versions are the running ones, and numba's index
then checks the source file's content hash, the signature and the CPU (name and features) as it
does for its own entries. A wheel moved to another kind of CPU therefore compiles as before; so
does an editable install (which ships nothing) and any plugin controller.
"""

import functools
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

__all__ = ["FOLDER", "build", "write", "install", "manifest_key", "dispatchers"]

#: Where the wheel carries the compiled kernels (absent in a source checkout).
FOLDER = Path(__file__).resolve().parent / "compiled"
_MANIFEST = "manifest.json"


def manifest_key():
    """What a shipped file set must have been compiled with to be used here."""
    import numba
    import numpy

    from ._cache import source_hash

    return {"source": source_hash(), "numba": numba.__version__, "numpy": numpy.__version__,
            "python": "%d.%d%s" % (*sys.version_info[:2], getattr(sys, "abiflags", ""))}


def _cache_files(dispatcher):
    """numba's cache folder of a cached dispatcher and its file name base (private API)."""
    cache = dispatcher._cache
    return Path(cache.cache_path), cache._impl.filename_base


@functools.lru_cache(maxsize=None)
def _load_manifest(folder):
    try:
        doc = json.loads((folder / _MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("key") != manifest_key():
        return None
    return doc.get("files", {})


def install(dispatcher, folder=FOLDER):
    """Copy the shipped cache files of ``dispatcher`` into numba's cache if it has none.

    Returns True when files were copied. Anything missing or unwritable leaves the compiling to
    the first call (numba's cache is an optimisation).
    """
    if not folder.is_dir():
        return False
    try:
        target, base = _cache_files(dispatcher)
    except AttributeError:
        return False
    files = (_load_manifest(folder) or {}).get(base)
    if (not files or any(Path(name).name != name for name in files)
            or (target / f"{base}.nbi").exists()):
        return False
    try:
        target.mkdir(parents=True, exist_ok=True)
        # data files first, the index last: a reader sees either no index or a complete set
        for name in sorted(files, key=lambda n: n.endswith(".nbi")):
            fd, tmp = tempfile.mkstemp(dir=target, suffix=".tmp")
            os.close(fd)
            try:
                shutil.copyfile(folder / name, tmp)
                os.replace(tmp, target / name)
            except BaseException:
                os.unlink(tmp)
                raise
    except OSError:
        return False
    return True


def _runs():
    """Every built-in scenario under every built-in controller: ``[(scenario, name), ...]``."""
    from .controllers import controller_names
    from .scenarios import builtin_names, load_scenario

    scenarios = [load_scenario(n) for n in builtin_names()]
    return [(s, c) for s in scenarios for c in controller_names()]


def dispatchers():
    """The dispatchers the wheel ships compiled (not compiled by this call): the kernel of
    every built-in scenario under every built-in controller, the plant's batch right-hand side
    and the time signal."""
    from .kernel import build_kernel
    from .model.dynamics import _rhs_batch
    from .simulator import composition_of
    from .timeline import _signal

    comps = dict.fromkeys(composition_of(s, c) for s, c in _runs())
    return [build_kernel(comp) for comp in comps] + [_rhs_batch, _signal]


def _shipped():
    """:func:`dispatchers`, compiled."""
    import numpy as np

    from .model.dynamics import rhs
    from .simulator import simulate

    runs = _runs()
    # compiles what is missing at the same time, one process per core (simulator._precompile)
    simulate([s for s, _ in runs], [c for _, c in runs], traces=False)
    rhs(np.zeros((1, 12)), np.zeros((1, 4)))
    return dispatchers()


def build(dest):
    """Compile the shipped kernels and put numba's files for them in ``dest`` (:func:`write`).

    Run in a process of its own on the package being built (``python -m ftcanalysis._bundle
    DEST``, as the wheel's build step does), so that what compiles is that package's code.
    """
    return write(dest, _shipped())


def write(dest, dispatchers):
    """Copy numba's cache files of compiled, cached ``dispatchers`` into ``dest`` with the
    manifest :func:`install` checks; returns the manifest."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    files = {}
    for dispatcher in dispatchers:
        folder, base = _cache_files(dispatcher)
        names = sorted(p.name for p in folder.glob(f"{base}.*") if p.suffix in (".nbi", ".nbc"))
        if f"{base}.nbi" not in names:
            raise RuntimeError(f"numba wrote no cache index for {base} in {folder}")
        for name in names:
            shutil.copyfile(folder / name, dest / name)
        files[base] = names
    doc = {"key": manifest_key(), "files": files}
    (dest / _MANIFEST).write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n",
                                  encoding="utf-8")
    return doc


def main(argv=None):
    """``python -m ftcanalysis._bundle DEST``: :func:`build` in the cache folders the package
    uses when it runs (:mod:`ftcanalysis._cache`: ``$FTC_CACHE_DIR`` or the platform's, else a
    temporary one), so that a build of sources compiled before on the machine loads their
    kernels instead of compiling them (numba checks each entry as it does at run time), and a
    build leaves the kernels it compiled in the cache."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m ftcanalysis._bundle DEST", file=sys.stderr)
        return 2
    doc = build(argv[0])
    print(f"ftcanalysis: shipped {len(doc['files'])} compiled kernels in {argv[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
