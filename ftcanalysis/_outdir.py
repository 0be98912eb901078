"""Output folders: refuse to write into a folder that holds someone else's files.

A command's output folder may hold nothing but that command's own outputs (and the temporary
files of an interrupted write); anything else needs ``--force``, which still only writes the
command's own file names and never deletes other files.
"""

import os

from ._config import ConfigError

__all__ = ["check_out_dir", "REPORT_FILES", "SIMULATE_FILES", "SWEEP_FILES"]

REPORT_FILES = frozenset({"index.html", "metrics.json"})
SIMULATE_FILES = frozenset({"traces.csv", "metrics.json"})
SWEEP_FILES = frozenset({"results.sqlite", "results.sqlite-wal", "results.sqlite-shm",
                         "results.sqlite-journal", "results.csv", "summary.json", "index.html"})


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
    foreign = sorted(e for e in os.listdir(path) if e not in own and not e.startswith(".tmp-"))
    if foreign and not force:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise ConfigError([f"{path}: {flag}: holds files that are not this command's output "
                           f"({shown}); use --force to write there anyway"])
    if not os.access(path, os.W_OK):
        raise ConfigError([f"{path}: {flag}: folder is not writable"])
