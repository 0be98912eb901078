"""What ``pip install .`` needs to build the wheel it installs."""

import os
import re
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

_BLOCKED_IMPORTS = r'''
import sys

BLOCKED = set(sys.argv[1].split(","))


class NotInTheBuild:
    """Imports of the runtime dependencies that the build environment does not hold fail."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r} (not a build requirement)")
        return None


sys.meta_path.insert(0, NotInTheBuild())
from ftcanalysis import _bundle
from ftcanalysis.model.dynamics import rhs
from ftcanalysis.simulator import simulate
print(len(_bundle.dispatchers()))
'''


def _name(requirement):
    return re.split(r"[<>=!~\[ ;]", requirement, maxsplit=1)[0].lower().replace("-", "_")


def test_the_wheels_build_step_imports_only_build_requirements():
    """``pip install .`` builds the wheel in an isolated environment holding only
    ``[build-system] requires``; the build step (``setup.py``, ``python -m
    ftcanalysis._bundle``) imports the simulator to compile the built-in kernels into the
    wheel. When the simulator imported a runtime dependency the build does not require
    (orjson, from 7f9d757), the step failed with one line that pip does not show and every
    wheel shipped no kernels: a fresh install compiled them on first use (the wheel tests build
    with ``--no-build-isolation`` and did not see it). Here every runtime dependency that is not
    a build requirement is unimportable, and what the build step imports must import and give
    the built-in kernels."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    build = {_name(r) for r in config["build-system"]["requires"]}
    blocked = sorted({_name(r) for r in config["project"]["dependencies"]} - build)
    assert {"sympy", "control", "matplotlib"} <= set(blocked)   # the build needs none of them
    p = subprocess.run([sys.executable, "-c", _BLOCKED_IMPORTS, ",".join(blocked)], cwd=ROOT,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    assert int(p.stdout.split()[-1]) >= 12, p.stdout


def test_an_installed_wheel_ships_the_compiled_kernels():
    """When the suite runs against an installed wheel (CI: ``pip install '.[test]'``, then the
    tests from the checkout), that wheel carries the built-in kernels compiled for these
    sources, as every fresh install must (``docs/performance.md``, "Kernels shipped compiled").
    An editable install or a bare checkout has no installed copy; ``FTC_BUNDLE=0`` builds
    without kernels on purpose."""
    from ftcanalysis import _bundle

    copies = {Path(d.locate_file("ftcanalysis")).resolve()
              for d in metadata.distributions(name="ftcanalysis")}
    installed = [c for c in copies if (c / "__init__.py").is_file() and c != ROOT / "ftcanalysis"]
    if not installed or os.environ.get("FTC_BUNDLE") == "0":
        pytest.skip("no installed wheel of the package (an editable install or the checkout)")
    for copy in installed:
        shipped = _bundle._load_manifest(copy / "compiled")
        assert shipped, (f"{copy}: the wheel ships no kernels compiled for these sources "
                         "(`pip wheel -v --no-deps .` shows why its build step failed)")
