"""Build step of the wheel: ship the built-in kernels compiled (see ftcanalysis/_bundle.py).

Everything else about the package is declared in pyproject.toml.
"""

import os
import shutil
import subprocess
import sys

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildWithKernels(build_py):
    """``build_py``, then the kernels of the built-in scenarios compiled into the package.

    Skipped for editable installs (they compile on first use). When compiling fails (numba
    missing from the build environment, say) the wheel ships no kernels and says why: the
    package works the same and compiles on first use.
    """

    def run(self):
        super().run()
        dest = os.path.abspath(os.path.join(self.build_lib, "ftcanalysis", "compiled"))
        shutil.rmtree(dest, ignore_errors=True)      # never ship an earlier build's files
        if getattr(self, "editable_mode", False) or os.environ.get("FTC_BUNDLE") == "0":
            return
        # the build's own sys.path, which holds pip's isolated build environment (a PYTHONPATH
        # of the build folder alone would lose it)
        path = [os.path.abspath(self.build_lib), *(p for p in sys.path if p)]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
        p = subprocess.run([sys.executable, "-m", "ftcanalysis._bundle", dest], env=env,
                           cwd=self.build_lib, capture_output=True, text=True)
        if p.returncode != 0:
            shutil.rmtree(dest, ignore_errors=True)
            last = (p.stderr.strip().splitlines() or ["no output"])[-1]
            print(f"ftcanalysis: no compiled kernels shipped ({last}); they compile on first use",
                  file=sys.stderr)
        else:
            print(p.stdout.strip())


setup(cmdclass={"build_py": BuildWithKernels})
