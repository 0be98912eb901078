"""Everything the toolkit writes: strict JSON, atomic files, output folders it may use.

* JSON: sorted keys, two-space indent, strict (no NaN / Infinity): non-finite floats become
  ``null``; the documents say per key what ``null`` means (a metric that does not apply, an
  infinite margin, a range that does not end).
* Files are written atomically (a temporary file in the same folder, then ``os.replace``): an
  interrupted write leaves the previous complete file or none.
* A command's output folder may hold nothing but that command's own outputs (and the temporary
  files of an interrupted write), and an existing one must carry the toolkit's marker
  (:data:`MARKER`, written with the outputs); anything else needs ``--force``, which still only
  writes the command's own file names and never deletes other files. Outputs replace symbolic
  links of their names (``os.replace``), never write through them.
"""

import json
import math
import os
import tempfile

from ._config import ConfigError

__all__ = ["plain", "dumps", "write_atomic", "write_together", "write_json", "write_marker",
           "check_out_dir",
           "MARKER", "REPORT_FILES",
           "SIMULATE_FILES", "SWEEP_FILES"]

#: The file the toolkit writes into every output folder: a folder is "ours" only if it has it.
MARKER = ".ftcanalysis.json"
REPORT_FILES = frozenset({"index.html", "metrics.json", "data"})
SIMULATE_FILES = frozenset({"traces.csv", "metrics.json"})
TUNE_FILES = frozenset({"tune.json", "tuned.toml", "index.html", "verify"})
SWEEP_FILES = frozenset({"results.sqlite", "results.sqlite-wal", "results.sqlite-shm",
                         "results.sqlite-journal", "results.sqlite-lock", "results.csv",
                         "summary.json", "index.html"})


def plain(doc):
    """``doc`` with every non-finite float replaced by None and NumPy scalars made Python."""
    if isinstance(doc, dict):
        return {str(k): plain(v) for k, v in doc.items()}
    if isinstance(doc, (list, tuple)):
        return [plain(v) for v in doc]
    if isinstance(doc, bool) or doc is None or isinstance(doc, str):
        return doc
    if hasattr(doc, "item"):        # NumPy scalar
        doc = doc.item()
    if isinstance(doc, float) and not math.isfinite(doc):
        return None
    return doc


def dumps(doc):
    """Strict JSON text of ``doc`` (ends with a newline)."""
    return json.dumps(plain(doc), indent=2, sort_keys=True, allow_nan=False) + "\n"


def write_atomic(path, text):
    """Write ``text`` (a string, or an iterable of strings written in turn) to ``path``
    through a temporary file in the same folder and ``os.replace``."""
    write_together({path: text})


def write_together(files):
    """Write ``{path: text}`` (each text a string or an iterable of strings) so that the files
    change together: every temporary file is complete before the first is moved into place,
    so a failure leaves all the previous files."""
    temps = []
    try:
        for path, text in files.items():
            folder = os.path.dirname(os.path.abspath(path))
            os.makedirs(folder, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=os.path.basename(path))
            temps.append((tmp, path))
            with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
                for part in ([text] if isinstance(text, str) else text):
                    fh.write(part)
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)   # mkstemp makes 0600; give the usual permissions
        for tmp, path in temps:
            os.replace(tmp, path)
    except BaseException:
        for tmp, _ in temps:
            if os.path.exists(tmp):
                os.unlink(tmp)
        raise


def write_marker(folder, command):
    """Mark ``folder`` as an output folder of ``command`` (see :func:`check_out_dir`)."""
    from . import __version__

    os.makedirs(folder, exist_ok=True)
    write_atomic(os.path.join(folder, MARKER), dumps({
        "written_by": "ftcanalysis", "version": __version__, "command": command}))


def write_json(path, doc):
    """Write a JSON document atomically (strict JSON, sorted keys, two-space indent)."""
    write_atomic(path, dumps(doc))


def check_out_dir(path, own, force, flag="--out"):
    """Raise ``ConfigError`` when ``path`` cannot take the outputs named in ``own``."""
    if not os.path.exists(path):
        parent = os.path.dirname(os.path.abspath(path))
        while not os.path.exists(parent):
            parent = os.path.dirname(parent)
        if not os.path.isdir(parent) or not os.access(parent, os.W_OK):
            raise ConfigError([f"{path}: {flag}: cannot create the folder ({parent} is not a "
                               "writable folder)"])
        return
    if not os.path.isdir(path):
        raise ConfigError([f"{path}: {flag}: exists and is not a folder"])
    entries = [e for e in os.listdir(path) if e != MARKER]
    if entries and not os.path.isfile(os.path.join(path, MARKER)) and not force:
        # files with our names are ours only where we left our marker
        shown = ", ".join(sorted(entries)[:3]) + (", ..." if len(entries) > 3 else "")
        raise ConfigError([f"{path}: {flag}: holds files that ftcanalysis did not write there "
                           f"({shown}); use --force to write there anyway"])
    foreign = sorted(e for e in entries if e not in own and not e.startswith(".tmp-"))
    if foreign and not force:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise ConfigError([f"{path}: {flag}: holds files that are not this command's output "
                           f"({shown}); use --force to write there anyway"])
    if not os.access(path, os.W_OK):
        raise ConfigError([f"{path}: {flag}: folder is not writable"])
