"""Another revision of this repository beside this tree, for the side-by-side benchmarks.

``checkout(rev)`` puts ``rev`` in a temporary ``git worktree`` (removed afterwards);
``IMPORT_TREE`` begins a worker script run as ``python -c WORKER TREE ...``: it imports the
package of ``TREE`` (``sys.argv[1]``), not an installed or editable one.
"""

import contextlib
import subprocess
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

IMPORT_TREE = r'''
import sys
tree = sys.argv[1]
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in type(f).__module__.lower()]
sys.path.insert(0, tree)
import ftcanalysis
assert ftcanalysis.__file__.startswith(tree), ftcanalysis.__file__
'''


@contextlib.contextmanager
def checkout(rev, prefix="ftc-bench-"):
    """``(work, old)``: a temporary folder, and ``rev`` checked out in ``work / "old"``."""
    work = Path(tempfile.mkdtemp(prefix=prefix))
    old = work / "old"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(old), rev],
                   check=True)
    try:
        yield work, old
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                       check=False)
