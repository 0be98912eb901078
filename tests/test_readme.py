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


def test_readme_scenario_example_runs(tmp_path, capsys):
    """The README's scenario file, verbatim, through ftc compare."""
    from ftcanalysis.cli import main

    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"this example runs as a\ntest\):\n\n```toml\n(.*?)```", text, re.S).group(1)
    path = tmp_path / "example.toml"
    path.write_text(block.replace("duration = 40.0", "duration = 2.0"))
    assert main(["compare", "--scenario", str(path), "--json"]) == 0
    assert '"heavy-roll-fault"' in capsys.readouterr().out
