"""The README's Python API block, run verbatim."""

import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
@pytest.mark.usefixtures("isolated_registry")
def test_readme_python_api_block_runs_verbatim(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"The Python API does the same.*?```python\n(.*?)```", text, re.S).group(1)
    # the block names files relative to the repository and writes into out/: run it in a copy
    for folder in ("sweeps", "examples"):
        shutil.copytree(ROOT / folder, tmp_path / folder)
    monkeypatch.chdir(tmp_path)
    names = {}
    exec(compile(block, "README.md", "exec"), names)       # noqa: S102 - our own README
    assert callable(names["simulate"]) and len(names["batch"]) == 1000
    assert list(names["lqr"].controllers) == ["ndo-smc", "lqr"]
    assert names["outcome"].total == 60 and (tmp_path / "out" / "report" / "index.html").exists()
