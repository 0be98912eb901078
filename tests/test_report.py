"""``ftc report``: the page in a real browser, its numbers, determinism, interruption, wheel."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
SHORT = ["--scenario", "paper-fault", "--scenario", "step-nominal", "--set", "duration=3.0"]
SECTIONS = ("summary", "paper", "notes", "symbolic", "linear", "nonlinear", "effort", "manifest")


def ftc(*args, cwd=ROOT, env=None):
    return subprocess.run([sys.executable, str(ROOT / "cli.py"), *args], capture_output=True,
                          text=True, cwd=cwd, env=env)


@pytest.fixture(scope="module")
def default_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "paper"
    p = ftc("report", "--out", str(out))
    assert p.returncode == 0, p.stderr
    return out, p


def _browser():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("Playwright's Python package is not installed (pip install playwright)")
    if not os.path.exists(CHROMIUM):
        pytest.skip("Chromium is absent (apt-get install chromium); .ci/run installs it")
    return sync_playwright


def _open(page_path):
    """Load a page in headless Chromium; returns (texts, problems, dialogs, counts)."""
    sync_playwright = _browser()
    problems, dialogs = [], []
    with sync_playwright() as p:
        # Playwright starts every launch with a fresh, empty profile (user data dir)
        browser = p.chromium.launch(
            executable_path=CHROMIUM, headless=True,
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"])
        page = browser.new_page()
        page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: problems.append(str(e)))
        page.on("requestfailed", lambda r: problems.append(f"request failed: {r.url}"))
        requests = []
        page.on("request", lambda r: requests.append(r.url))
        page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
        page.goto(Path(page_path).resolve().as_uri())
        page.wait_for_load_state("load")
        counts = {
            "sections": [s for s in SECTIONS if page.locator(f"section#{s}").count() == 1],
            "tables": page.locator("table").count(),
            "figures": page.locator("figure svg").count(),
            "math": page.locator("math").count(),
        }
        text = page.inner_text("body")
        browser.close()
    external = [u for u in requests if not u.startswith("file://")]
    return text, problems + [f"external request: {u}" for u in external], dialogs, counts


def test_default_report_in_headless_chromium(default_report):
    out, proc = default_report
    assert "wrote" in proc.stdout and "best" in proc.stdout      # summary table and path
    assert "[1/5]" in proc.stderr                                 # progress
    text, problems, dialogs, counts = _open(out / "index.html")
    assert problems == [] and dialogs == []
    assert counts["sections"] == list(SECTIONS)
    assert counts["figures"] >= 5 * 5 + 2          # five per scenario, two Bode figures
    assert counts["tables"] >= 20 and counts["math"] >= 50
    for words in ("Paper against toolkit", "tilt-limit", "Observer range", "rho", "paper-fault"):
        assert words in text
    size = (out / "index.html").stat().st_size
    assert size < 6e6, size


def test_metrics_json_agrees_with_compare(default_report):
    out, _ = default_report
    doc = json.loads((out / "metrics.json").read_text())
    by_name = {s["scenario"]: s for s in doc["scenarios"]}
    for name in ("paper-nominal", "paper-fault"):
        p = ftc("compare", "--scenario", name, "--json")
        assert p.returncode == 0
        assert json.loads(p.stdout)["runs"] == by_name[name]["runs"]


def test_user_text_is_escaped(tmp_path):
    bad = tmp_path / "xss.toml"
    bad.write_text('name = "<script>alert(1)</script>"\nbase = "paper-fault-accel"\n'
                   'description = "<img src=x onerror=alert(2)>"\nduration = 2.0\n')
    out = tmp_path / "out"
    p = ftc("report", "--scenario", str(bad), "--out", str(out))
    assert p.returncode == 0, p.stderr
    html = (out / "index.html").read_text()
    assert "<script>" not in html and "<img src=x" not in html
    text, problems, dialogs, _ = _open(out / "index.html")
    assert dialogs == [] and problems == []
    assert "<script>alert(1)</script>" in text and "<img src=x onerror=alert(2)>" in text


def _svgs(html):
    return re.findall(r"<svg.*?</svg>", html, flags=re.S)


def test_same_inputs_give_identical_metrics_and_svgs(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        p = ftc("report", *SHORT, "--out", str(out))
        assert p.returncode == 0, p.stderr
    assert (a / "metrics.json").read_bytes() == (b / "metrics.json").read_bytes()
    sa, sb = _svgs((a / "index.html").read_text()), _svgs((b / "index.html").read_text())
    assert len(sa) >= 10 and sa == sb


def test_killed_report_leaves_the_previous_page_or_a_complete_one(tmp_path):
    out = tmp_path / "out"
    p = ftc("report", *SHORT, "--out", str(out))
    assert p.returncode == 0, p.stderr
    previous = (out / "index.html").read_bytes()
    for delay in (0.5, 1.5, 2.5, 3.5):
        proc = subprocess.Popen([sys.executable, str(ROOT / "cli.py"), "report", *SHORT,
                                 "--set", "seed=1", "--out", str(out)], cwd=ROOT,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        page = (out / "index.html").read_bytes()
        assert page == previous or page.rstrip().endswith(b"</html>")
        json.loads((out / "metrics.json").read_text())     # never a half-written file
        previous = page


def test_wheel_ships_the_templates_and_reports_from_any_folder(tmp_path):
    dist = tmp_path / "dist"
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                        "-w", str(dist), str(ROOT)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    wheel = next(dist.glob("*.whl"))
    assert "ftcanalysis/templates/report.html.j2" in zipfile.ZipFile(wheel).namelist()
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--target",
                    str(target), str(wheel)], check=True, capture_output=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(target)}
    code = ("import sys, ftcanalysis; from ftcanalysis.cli import main; "
            "assert ftcanalysis.__file__.startswith(sys.argv[1]), ftcanalysis.__file__; "
            "sys.exit(main(['report', '--scenario', 'paper-nominal', '--set', 'duration=1.0']))")
    p = subprocess.run([sys.executable, "-c", code, str(target)], cwd=elsewhere, env=env,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert (elsewhere / "reports" / "paper" / "index.html").is_file()
