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

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
SHORT = ["--scenario", "paper-fault", "--scenario", "step-nominal", "--set", "duration=3.0"]
SECTIONS = ("findings", "summary", "steps", "paper", "notes", "symbolic", "linear", "nonlinear",
            "effort", "manifest")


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


def _open(page_path, width=1280, screenshot=None):
    """Load a page in headless Chromium ``width`` px wide; returns (texts, problems, dialogs,
    counts). ``counts`` also has the page's ``scroll_width``, the id of the ``first_section``
    and the number of ``visible_figures`` (an SVG with a non-empty box)."""
    sync_playwright = _browser()
    problems, dialogs = [], []
    with sync_playwright() as p:
        # Playwright starts every launch with a fresh, empty profile (user data dir)
        browser = p.chromium.launch(
            executable_path=CHROMIUM, headless=True,
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"])
        page = browser.new_page(viewport={"width": width, "height": 900})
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
            "scroll_width": page.evaluate("document.documentElement.scrollWidth"),
            "first_section": page.evaluate("document.querySelector('section').id"),
            "visible_figures": page.evaluate(
                "[...document.querySelectorAll('figure svg')].filter(e => {"
                " const r = e.getBoundingClientRect(); return r.width > 100 && r.height > 50;"
                " }).length"),
        }
        if screenshot:
            page.screenshot(path=str(screenshot), full_page=False)
        text = page.inner_text("body")
        browser.close()
    external = [u for u in requests if not u.startswith("file://")]
    return text, problems + [f"external request: {u}" for u in external], dialogs, counts


@pytest.mark.parametrize("width", [400, 1400])
def test_default_report_in_headless_chromium(default_report, width, tmp_path):
    """The page at a phone's and a desktop's width: findings first, every figure visible, no
    horizontal overflow of the page (wide tables and figures scroll in their own box), no
    console error, nothing fetched from outside."""
    out, proc = default_report
    assert "wrote" in proc.stdout and "best" in proc.stdout      # summary table and path
    assert "[1/5]" in proc.stderr                                 # progress
    text, problems, dialogs, counts = _open(out / "index.html", width,
                                            screenshot=tmp_path / f"report-{width}.png")
    assert problems == [] and dialogs == []
    assert counts["sections"] == list(SECTIONS)
    assert counts["first_section"] == "findings"
    assert counts["scroll_width"] <= width
    # four per scenario, a fifth where NDO-SMC flies, two loop Bode figures and the observer's
    assert counts["figures"] >= 5 * 5 + 3
    assert counts["visible_figures"] == counts["figures"]
    assert counts["tables"] >= 20 and counts["math"] >= 20
    for words in ("Findings", "Paper against toolkit", "tilt-limit", "Observer range", "ρ",
                  "paper-fault", "refuted", "Step response"):
        assert words in text
    size = (out / "index.html").stat().st_size
    assert size < 6e6, size
    assert (tmp_path / f"report-{width}.png").stat().st_size > 10_000


def test_page_shows_mathematics_not_sympy_names(default_report):
    """No SymPy identifier or ASCII polynomial in the visible text or in the MathML."""
    out, _ = default_report
    html = (out / "index.html").read_text()
    for leak in ("Dtilde", "Vdot", "Dhat", "+ -", "sup|", "l^2", "T_reach(", "derived - printed",
                 "tilt_limit", "<mi>duration</mi>"):
        assert leak not in html, leak
    assert "&#732;" in html or "D̃" in html          # D tilde as an accent


def test_claims_are_computed_from_the_runs(default_report):
    """Each claim's evidence agrees with the runs of metrics.json, and its verdict follows the
    stated rule (holds on every scenario that tests it, refuted on none, partly otherwise)."""
    import math

    out, _ = default_report
    doc = json.loads((out / "metrics.json").read_text())
    runs = {s["scenario"]: {r["controller"]: r for r in s["runs"]} for s in doc["scenarios"]}

    def pos(r):
        return math.sqrt(sum(r["metrics"]["after_transient"]["rmse"][c] ** 2 for c in "xyz"))

    claims = {c["id"]: c for c in doc["claims"]}
    assert {"ndo-smc-lowest-error-under-faults", "pid-slower-more-overshoot",
            "ndo-smc-minimal-chattering", "observer-estimates-disturbance",
            "smc-worse-than-ndo-smc"} <= set(claims)
    for c in doc["claims"]:
        assert set(c) >= {"id", "claim", "scenario", "paper", "measured", "verdict", "reason"}
        verdicts = {e["verdict"] for e in c["evidence"]}
        want = ("not tested" if not verdicts else verdicts.pop() if len(verdicts) == 1
                else "partly")
        assert c["verdict"] == want, c["id"]
        assert c["scenario"] == ", ".join(e["scenario"] for e in c["evidence"])
    for e in claims["ndo-smc-lowest-error-under-faults"]["evidence"]:
        ndo = runs[e["scenario"]]["ndo-smc"]
        if ndo["status"] != "ok":
            assert e["verdict"] == "refuted" and ndo["rank"] is None
            continue
        for name, value in e["values"]["position_rmse"].items():
            assert value == pytest.approx(pos(runs[e["scenario"]][name]), rel=1e-12)
        lowest = min(e["values"]["position_rmse"], key=e["values"]["position_rmse"].get)
        assert runs[e["scenario"]][lowest]["rank"] == 1
    paper_fault = claims["ndo-smc-lowest-error-under-faults"]["evidence"][0]
    assert paper_fault["scenario"] == "paper-fault" and paper_fault["verdict"] == "refuted"
    for e in claims["pid-fails-under-faults"]["evidence"]:
        assert e["values"]["rmse"] == pytest.approx(
            {c: runs[e["scenario"]]["pid"]["metrics"]["rmse"][c] for c in "xyz"}, rel=1e-12)
    for e in claims["pid-slower-more-overshoot"]["evidence"]:
        for name, t in e["values"]["settling_time"].items():
            m = runs[e["scenario"]][name]["metrics"]["settling_time"]
            assert t == max(v for v in m.values() if v is not None)
    for e in claims["ndo-smc-minimal-chattering"]["evidence"]:
        for name, chat in e["values"]["chattering"].items():
            assert chat == runs[e["scenario"]][name]["metrics"]["chattering"]
    # ranks: survivors 1..k by after-transient position RMSE, diverged runs None
    for name, by in runs.items():
        ok = sorted((r for r in by.values() if r["status"] == "ok"), key=pos)
        assert [r["rank"] for r in ok] == list(range(1, len(ok) + 1)), name
        assert all(r["rank"] is None for r in by.values() if r["status"] != "ok")


def test_data_beside_the_page(default_report):
    """Every relative link of the page names a file that was written; the scenario files load
    back as the scenarios that ran and the traces have one column per trace name."""
    from ftcanalysis.scenarios import load_scenario

    out, _ = default_report
    html = (out / "index.html").read_text()
    links = set(re.findall(r'href="([^"#][^"]*)"', html))
    assert "metrics.json" in links
    assert {link for link in links if link.endswith(".csv")} and \
        {link for link in links if link.endswith(".toml")}
    for link in links:
        assert (out / link).is_file(), link
    doc = json.loads((out / "metrics.json").read_text())
    tomls = sorted(link for link in links if link.endswith(".toml"))
    for path, s in zip(tomls, doc["scenarios"]):
        assert load_scenario(str(out / path)).name == s["scenario"]
    first = next(link for link in sorted(links) if link.endswith(".csv"))
    header = (out / first).read_text().splitlines()[0].split(",")
    assert header[0] == "t" and "Dhat_x" in header or "U1" in header


def test_user_scenario_report_has_no_repeated_placeholders(tmp_path):
    """A report on a user's own scenario leaves out what needs the study's scenarios, once."""
    mine = tmp_path / "mine.toml"
    mine.write_text('name = "my-hover"\nbase = "paper-nominal"\nduration = 2.0\n'
                    '[trajectory]\nkind = "hover"\nposition = [0.0, 0.0, 1.0]\n')
    out = tmp_path / "out"
    p = ftc("report", "--scenario", str(mine), "--out", str(out))
    assert p.returncode == 0, p.stderr
    html = (out / "index.html").read_text()
    assert "Not measured in this study" not in html
    assert html.count("Not measured here") == 1
    assert html.count("Left out") == 1
    assert html.count("Not tested, because") == 1
    assert "no scenario of this report tests it" not in html


def test_metrics_json_agrees_with_compare(default_report):
    out, _ = default_report
    doc = json.loads((out / "metrics.json").read_text())
    by_name = {s["scenario"]: s for s in doc["scenarios"]}
    for name in ("paper-nominal", "paper-fault"):
        p = ftc("compare", "--scenario", name, "--json")
        assert p.returncode == 0
        ranked = by_name[name]["runs"]
        assert json.loads(p.stdout)["runs"] == [{k: v for k, v in r.items() if k != "rank"}
                                                for r in ranked]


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


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """The package's wheel, built as ``pip install .`` builds it, and installed into a folder:
    ``(wheel file, folder)``. The build compiles in the suite's cache folder, which holds the
    installed wheel's kernels (``conftest.py``): it loads them from there."""
    tmp = tmp_path_factory.mktemp("wheel")
    dist = tmp / "dist"
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                        "-w", str(dist), str(ROOT)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-2000:]
    wheel = next(dist.glob("*.whl"))
    target = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--target",
                    str(target), str(wheel)], check=True, capture_output=True)
    return wheel, target


@pytest.mark.slow
def test_wheel_ships_the_templates_and_reports_from_any_folder(wheel, tmp_path):
    wheel, target = wheel
    names = zipfile.ZipFile(wheel).namelist()
    assert "ftcanalysis/templates/report.html.j2" in names
    assert "ftcanalysis/sweeps/roll-effectiveness.toml" in names
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(target), "FTC_CACHE_DIR": str(tmp_path / "cache")}
    code = ("import sys, ftcanalysis; from ftcanalysis.cli import main; "
            "assert ftcanalysis.__file__.startswith(sys.argv[1]), ftcanalysis.__file__; "
            "sys.exit(main(['report', '--scenario', 'paper-nominal', '--set', 'duration=1.0']))")
    p = subprocess.run([sys.executable, "-c", code, str(target)], cwd=elsewhere, env=env,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert (elsewhere / "reports" / "paper" / "index.html").is_file()
    # a newcomer's first session, from the installed package alone, in an empty folder
    first = tmp_path / "first"
    first.mkdir()
    session = (
        "import json, sys\n"
        "from ftcanalysis.cli import main\n"
        "assert main(['scenarios']) == 0 and main(['scenarios', '--show', 'paper-fault']) == 0\n"
        "assert main(['keys', 'trajectory']) == 0 and main(['sweeps']) == 0\n"
        "open('mine.toml', 'w').write('base = \"paper-fault-accel\"\\nduration = 2.0\\n'\n"
        "                             '[trajectory]\\nkind = \"hover\"\\n')\n"
        "assert main(['compare', '--scenario', 'mine.toml']) == 0\n"
        "assert main(['sweep', 'roll-effectiveness', '--executor', 'local', '-q']) == 0\n")
    p = subprocess.run([sys.executable, "-c", session], cwd=first, env=env,
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "scenario mine:" in p.stdout and "rmse_x[m]" in p.stdout
    assert "roll-effectiveness" in p.stdout and "faults.rho" in p.stdout
    summary = json.loads((first / "reports" / "sweeps" / "roll-effectiveness" / "summary.json")
                         .read_text())
    assert summary["runs"] == 60 and summary["units"]["controllers"]["rmse_mean"] == "m"


_SHIPPED_RUN = """
import json, sys
import ftcanalysis
from ftcanalysis import kernel
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import compare
assert ftcanalysis.__file__.startswith(sys.argv[1]), ftcanalysis.__file__
from ftcanalysis.timeline import _signal
r = compare(load_scenario("paper-fault-accel"), ["pid", "smc", "ndo-smc"])
used = [*kernel._KERNELS.values(), _signal]
print(json.dumps({"hits": [sum(k.stats.cache_hits.values()) for k in used],
                  "misses": [sum(k.stats.cache_misses.values()) for k in used],
                  "metrics": {k: v.tolist() for k, v in r.metrics.items()}}))
"""


@pytest.mark.slow
def test_the_wheel_ships_the_built_in_kernels_compiled(wheel, tmp_path):
    """The wheel carries numba's cache files of every built-in scenario's kernel under every
    built-in controller; a fresh cache folder then loads them (numba's cache hits, no misses)
    and gives the numbers a kernel compiled here gives, to the bit."""
    from ftcanalysis.controllers import controller_names
    from ftcanalysis.scenarios import builtin_names, load_scenario
    from ftcanalysis.simulator import compare, composition_of

    wheel, target = wheel
    names = set(zipfile.ZipFile(wheel).namelist())
    manifest = json.loads(zipfile.ZipFile(wheel).read("ftcanalysis/compiled/manifest.json"))
    keys = {composition_of(load_scenario(n), c).key() for n in builtin_names()
            for c in controller_names()}
    shipped = {base.split(".")[0][len("kernel_"):] for base in manifest["files"]
               if base.startswith("kernel_")}
    assert shipped == keys
    for files in manifest["files"].values():
        assert {f"ftcanalysis/compiled/{f}" for f in files} <= names
    env = {**os.environ, "PYTHONPATH": str(target), "FTC_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    p = subprocess.run([sys.executable, "-c", _SHIPPED_RUN, str(target)], cwd=tmp_path,
                       env=env, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr[-3000:]
    doc = json.loads(p.stdout)
    assert doc["hits"] == [1, 1, 1, 1] and doc["misses"] == [0, 0, 0, 0]
    here = compare(load_scenario("paper-fault-accel"), ["pid", "smc", "ndo-smc"]).metrics
    assert set(doc["metrics"]) == set(here)
    for k, v in here.items():
        assert np.array_equal(np.array(doc["metrics"][k], dtype=float), v, equal_nan=True), k


def test_sweep_page_at_400_px(tmp_path):
    """The sweep page on a phone: no horizontal overflow, its figures visible, no errors."""
    sweep = tmp_path / "s.toml"
    sweep.write_text('name = "tiny"\nbase = "paper-fault-accel"\nseeds = 2\n'
                     'controllers = ["pid", "ndo-smc"]\n[set]\nduration = 2.0\n'
                     '[axes]\n"faults.rho[1]" = [0.5, 1.0]\n')
    out = tmp_path / "out"
    p = ftc("sweep", str(sweep), "--out", str(out))
    assert p.returncode == 0, p.stderr
    text, problems, dialogs, counts = _open(out / "index.html", 400)
    assert problems == [] and dialogs == []
    assert counts["scroll_width"] <= 400
    assert counts["figures"] >= 2 and counts["visible_figures"] == counts["figures"]


def test_bode_responses_come_from_the_cache_once_computed(tmp_path, monkeypatch):
    """The frequency responses of the report's first scenario are cached like the linear
    numbers: a second study of the same scenario builds no python-control loop, and its
    responses are those computed (through JSON, to the bit)."""
    import numpy as np

    import ftcanalysis.report.study as study_module
    from ftcanalysis.scenarios import load_scenario

    monkeypatch.setenv("FTC_CACHE_DIR", str(tmp_path / "cache"))
    scenario = load_scenario("paper-nominal", ["duration=1.0"])
    first = study_module.run_study([scenario])

    def refuse(*args, **kwargs):
        raise AssertionError("linear_analysis called although the responses are cached")

    monkeypatch.setattr(study_module, "linear_analysis", refuse)
    second = study_module.run_study([scenario])
    for ch, by in first.bode["loops"].items():
        for name, response in by.items():
            for a, b in zip(response, second.bode["loops"][ch][name]):
                assert np.array_equal(a, b)
    assert second.linear == first.linear


def test_reused_figures_and_trace_files_are_the_ones_drawn(tmp_path, monkeypatch):
    """A second report of the same study reads its figures and trace CSVs from the cache
    (nothing is drawn), and they equal, byte for byte, those of a report drawn without it; a
    changed scenario redraws its own figures only."""
    import ftcanalysis.report.render as render
    from ftcanalysis.report import run_study
    from ftcanalysis.report.plots import SCENARIO_PARTS
    from ftcanalysis.scenarios import load_scenario

    monkeypatch.setenv("FTC_CACHE_DIR", str(tmp_path / "cache"))
    scenarios = [load_scenario(n, ["duration=1.0"]) for n in ("paper-fault", "step-nominal")]
    study = run_study(scenarios)
    fresh, first, second = tmp_path / "fresh", tmp_path / "first", tmp_path / "second"
    render.render_report(study, fresh, use_cache=False)
    render.render_report(study, first)
    drawn = []
    real = render.draw_all

    def counting(jobs, workers=None):
        drawn.extend(args[0].name if hasattr(args[0], "name") else "bode" for _, args in jobs)
        return real(jobs, workers)

    monkeypatch.setattr(render, "draw_all", counting)
    render.render_report(study, second)
    assert drawn == []
    for out in (first, second):
        assert _svgs((out / "index.html").read_text()) == _svgs((fresh / "index.html").read_text())
        csvs = sorted(p.relative_to(out) for p in out.rglob("*.csv"))
        assert len(csvs) == 6
        assert all((out / c).read_bytes() == (fresh / c).read_bytes() for c in csvs)
    changed = [scenarios[0], load_scenario("step-nominal", ["duration=1.5"])]
    render.render_report(run_study(changed), tmp_path / "changed")
    assert drawn == ["step-nominal"] * len(SCENARIO_PARTS)     # a job per figure


def test_figure_cache_keys_do_not_import_matplotlib():
    """A report whose figures are all cached reads them without importing matplotlib (0.2 s):
    the keys name its version from the installed metadata."""
    code = ("import sys, importlib.metadata as md\n"
            "from ftcanalysis.report import reuse\n"
            "from ftcanalysis.scenarios import load_scenario\n"
            "key = reuse._job_key(reuse.digest, (load_scenario('paper-nominal'), ('path',)), {})\n"
            "assert key['matplotlib'] == md.version('matplotlib'), key\n"
            "assert 'matplotlib' not in sys.modules\n"
            "print('ok')\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr


def test_page_templates_are_compiled_once_into_the_cache(tmp_path, monkeypatch):
    """The pages' templates compiled once go to the cache folder (Jinja2's bytecode cache) and
    render the same page from there; a template whose source changed is compiled again."""
    from ftcanalysis.report.render import environment

    monkeypatch.setenv("FTC_CACHE_DIR", str(tmp_path))
    context = {"n": 3}
    first = environment()
    (tmp_path / "pages").mkdir()
    page = tmp_path / "pages" / "page.j2"
    page.write_text("{{ n }} runs")
    first.loader.searchpath.append(str(page.parent))
    assert first.get_template("page.j2").render(**context) == "3 runs"
    [folder] = [p for p in tmp_path.iterdir() if p.name.startswith("templates-")]
    assert len(list(folder.iterdir())) == 1
    second = environment()
    second.loader.searchpath.append(str(page.parent))

    def no_compiling(*args, **kwargs):
        raise AssertionError("compiled again")

    monkeypatch.setattr(second, "compile", no_compiling)
    assert second.get_template("page.j2").render(**context) == "3 runs"
    page.write_text("{{ n }} flights")
    third = environment()
    third.loader.searchpath.append(str(page.parent))
    assert third.get_template("page.j2").render(**context) == "3 flights"


def test_the_reuse_caches_keep_the_most_recently_used_files(tmp_path):
    """``trim`` deletes the least recently used entries first, down to the size allowed."""
    from ftcanalysis._cache import trim

    for i in range(5):
        path = tmp_path / f"entry{i}"
        path.write_text("x" * 100)
        os.utime(path, (1000 + i, 1000 + i))
    os.utime(tmp_path / "entry0", (2000, 2000))          # used last
    trim(tmp_path, 300)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["entry0", "entry3", "entry4"]


def test_bode_figures_drawn_part_by_part_are_the_figures_drawn_together():
    """Each part of the Bode figures drawn alone (on a figure pool of its own) is byte for
    byte the figure one call draws (its attitude figure on the position figure's axes), in the
    same order, and a part with nothing to show (no stable observer) has no figure."""
    import warnings

    from ftcanalysis.analysis.linear import linear_analysis
    from ftcanalysis.report.plots import BODE_PARTS, bode_figures
    from ftcanalysis.report.study import _arrays, _bode
    from ftcanalysis.scenarios import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lin = linear_analysis(load_scenario("paper-nominal"))
    bode = _arrays(_bode(lin))
    margins = lin.numbers["loops"]
    together = bode_figures(bode, margins)
    parts = [bode_figures(bode, margins, (part,)) for part in BODE_PARTS]
    assert [len(p) for p in parts] == [1, 1, 1]
    assert [f for p in parts for f in p] == together
    assert bode_figures({**bode, "observer": {}}, margins, ("observer",)) == []


def test_bode_frequency_axes_are_labelled_at_their_decades_without_mathtext(monkeypatch):
    """The log axes' labels are plain text with superscript digits (``10⁻²``), one at each
    labelled power of ten, empty between (matplotlib's own labels are mathtext, whose parser is
    not used at all)."""
    import matplotlib.mathtext

    from ftcanalysis.report.plots import _decade, bode_figures

    assert [_decade(x) for x in (1e-3, 0.01, 1.0, 10.0, 100.0, 1e12)] == [
        "10⁻³", "10⁻²", "10⁰", "10¹", "10²", "10¹²"]
    assert [_decade(x) for x in (0.02, 3.0, 0.0, -10.0, float("nan"))] == [""] * 5
    assert _decade(10.0 ** -2 * (1 + 1e-12)) == "10⁻²"

    def no_mathtext(*args, **kwargs):
        raise AssertionError("mathtext parsed")

    monkeypatch.setattr(matplotlib.mathtext.MathTextParser, "parse", no_mathtext)
    w = np.logspace(-3, 3, 200)
    mag, ph = -20 * np.log10(w), -90 + 0 * w
    bode = {"loops": {"x": {"pid": (w, mag, ph)}}, "observer": {"position": (w, mag, ph)}}
    figs = bode_figures(bode, {}, ("position", "observer"))
    assert len(figs) == 2
    for _, svg in figs:
        labels = re.findall(r"<text[^>]*>(10[⁻⁰¹²³⁴⁵⁶⁷⁸⁹]+)</text>", svg)
        assert {"10⁻²", "10⁰", "10²"} <= set(labels), labels
        assert "mathdefault" not in svg


def test_figures_drawn_on_reused_figures_are_the_figures_drawn_on_new_ones():
    """A report's process draws its scenarios' figures on one ``FigurePool`` (the axes and
    ticks of a figure made once), a job per figure, figure by figure across the scenarios: put
    back together, each scenario's SVGs are byte for byte the ones drawn at once on new
    figures, whatever was drawn before on the same axes - other ranges, divergences, an equal
    aspect, the rotor, wind and sensor figures' layouts. An unknown figure is an error that
    names the figures."""
    from ftcanalysis.report.plots import SCENARIO_PARTS, FigurePool, scenario_figures
    from ftcanalysis.scenarios import load_scenario
    from ftcanalysis.simulator import simulate

    names = ["noisy-helix", "rotor-loss", "gusty-hover", "paper-fault-printed", "step-nominal",
             "rotor-out", "paper-nominal"]
    controllers = ["pid", "smc", "ndo-smc"]
    scenarios = [load_scenario(n, ["duration=6"]) for n in names]
    results = [simulate([s] * 3, controllers) for s in scenarios]
    assert {str(st) for r in results for st in r.status} > {"ok"}    # some runs diverge
    pool = FigurePool()
    by_part = {(part, i): scenario_figures(s, r, (part,), pool=pool)
               for part in SCENARIO_PARTS for i, (s, r) in enumerate(zip(scenarios, results))}
    reused = [[f for part in SCENARIO_PARTS for f in by_part[part, i]]
              for i in range(len(scenarios))]
    # made once: the path, one error figure for both (each drawn and turned into SVG before the
    # next), the inputs, the observer, rotors, wind, sensors
    assert sum(len(v) for v in pool._free.values()) == 7 < sum(len(f) for f in reused)
    for name, s, r, figs in zip(names, scenarios, results, reused):
        assert figs == scenario_figures(s, r), name
    with pytest.raises(ValueError, match="unknown figure 'bode'.*path, position"):
        scenario_figures(scenarios[0], results[0], ("path", "bode"))
