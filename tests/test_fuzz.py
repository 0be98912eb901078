"""Fuzzing every input with hypothesis: each example runs or exits 2 with one-line messages.

Targets and examples per CI run (derandomised, so every CI run tries the same examples):
scenario files (random mutations of valid ones) through ``ftc simulate``: 300; random TOML
documents: 200; random text: 150; ``--set`` values: 300; sweep files: 150; scenario mutations
through ``ftc check``: 60 and ``ftc linear``: 25; sweep axes with overlapping keys: 60; sweep sizes
around the cap: 30; nesting depth up to 3000: 20; numeric extremes through ``ftc linear``: 25;
hostile strings into the terminal, results.csv and the sweep page: 25.
"""

import copy
import re
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ftcanalysis._config import to_toml
from ftcanalysis.batch import load_sweep
from ftcanalysis.cli import main
from ftcanalysis.scenarios import ConfigError, Scenario

pytestmark = pytest.mark.slow

LINE = re.compile(r"^\S[^\n]*: .+$")        # "source: key: message" (or "source: message")
FAST = ["--set", "duration=0.3"]


def fuzz_settings(n):
    return settings(max_examples=n, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much,
                                           HealthCheck.function_scoped_fixture])


def run_cli(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    assert code in (0, 1, 2), (code, argv, err)
    if code == 2:
        lines = err.strip().splitlines()
        assert lines, "exit 2 without a message"
        for line in lines:
            assert LINE.match(line) and "Traceback" not in line, line
    return code, out, err


scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-10**6, max_value=10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-10.0, max_value=10.0),
    st.sampled_from([0, 1, -1, 0.0, 1e-9, 1e9, 0.5, 2.0, "sign", "sat", "hover", "helix",
                     "printed", "stable", "x", "roll", "noise", "step", "acceleration"]),
    st.text(max_size=6),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=5),
    st.dictionaries(st.text(min_size=1, max_size=6), inner, max_size=3)), max_leaves=8)

BASE = Scenario().to_dict()


def _paths(doc, prefix=()):
    for k, v in doc.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))
        elif isinstance(v, list):
            for i, item in enumerate(v):
                yield prefix + (k, i)
                if isinstance(item, dict):
                    yield from _paths(item, prefix + (k, i))


@st.composite
def mutated(draw, base):
    doc = copy.deepcopy(base)
    paths = list(_paths(doc))
    for _ in range(draw(st.integers(1, 4))):
        path = draw(st.sampled_from(paths))
        node = doc
        try:
            for p in path[:-1]:
                node = node[p]
            action = draw(st.sampled_from(["set", "set", "set", "delete", "add"]))
            last = path[-1]
            if action == "set":
                node[last] = draw(values)
            elif action == "delete" and isinstance(node, dict):
                node.pop(last, None)
            elif isinstance(node, dict):
                node[draw(st.text(min_size=1, max_size=8))] = draw(values)
        except (KeyError, IndexError, TypeError):
            continue
    return doc


def _toml(doc):
    try:
        return to_toml(doc)
    except Exception:          # the emitter handles our shapes; odd keys may defeat it
        return None


def run_file(capsys, content, argv):
    """Write ``content`` (a dict as TOML, or text) to a fresh file; run ``argv(path, folder)``."""
    text = _toml(content) if isinstance(content, dict) else content
    if text is None:
        return None
    folder = Path(tempfile.mkdtemp())
    try:
        path = folder / "case.toml"
        path.write_bytes(text.encode("utf-8", errors="replace"))
        return run_cli(capsys, argv(str(path), folder))
    finally:
        shutil.rmtree(folder)


SCENARIO_BASE = {**BASE, "name": "fuzz",
                 "disturbances": [{"channel": "z", "kind": "sine", "amplitude": 0.1,
                                   "omega": 0.5}]}


@fuzz_settings(300)
@given(doc=mutated(SCENARIO_BASE), controller=st.sampled_from(["pid", "smc", "ndo-smc"]))
def test_mutated_scenario_files(capsys, doc, controller):
    run_file(capsys, doc, lambda path, _: ["simulate", "--scenario", path, "--controller",
                                           controller, "--json", *FAST])


@fuzz_settings(200)
@given(doc=st.dictionaries(st.sampled_from(list(BASE) + ["base", "name", "x"]), values,
                           max_size=6))
def test_random_toml_documents(capsys, doc):
    run_file(capsys, doc, lambda path, _: ["simulate", "--scenario", path, "--controller",
                                           "pid", *FAST])


@fuzz_settings(150)
@given(text=st.text(max_size=200))
def test_random_text_files(capsys, text):
    run_file(capsys, text, lambda path, _: ["compare", "--scenario", path, *FAST])


KEYS = sorted({".".join(str(p) if isinstance(p, str) else f"[{p}]" for p in path)
               .replace(".[", "[") for path in _paths(BASE)})


@fuzz_settings(300)
@given(key=st.one_of(st.sampled_from(KEYS), st.text(max_size=20)),
       value=st.one_of(st.text(max_size=20),
                       st.sampled_from(["1", "0", "-1", "nan", "inf", "1e400", "[1,2,3,4]",
                                        "[0.5, 0.5, 0.5, 0.5]", "true", "'sat'", "sat",
                                        "{a=1}", "[", "\"x\"", "1.5", "0.0", "[]"])))
def test_random_set_values(capsys, key, value):
    run_cli(capsys, ["simulate", "--scenario", "paper-fault-accel", "--controller", "ndo-smc",
                     *FAST, "--set", f"{key}={value}"])


SWEEP = {"name": "fuzz", "base": "paper-fault-accel", "controllers": ["pid", "ndo-smc"],
         "failure_threshold": 0.5, "seeds": 1, "set": {"duration": 0.3},
         "axes": {"faults.rho[1]": {"linspace": [0.5, 1.0, 2]}, "faults.bias[1]": [0.0, 0.1]}}


@fuzz_settings(150)
@given(doc=mutated(SWEEP))
def test_mutated_sweep_files(capsys, doc):
    def argv(path, folder):
        try:
            spec = load_sweep(path)
            small = len(spec.runs()) <= 24 and spec.base.get("duration", 40) <= 2.0
        except ConfigError:
            small = True          # the command must reject it the same way
        if not small:             # valid but long: validation is what was fuzzed
            return ["sweep", path, "--out", str(folder / "out"), "--executor", "local",
                    "--resume", "--force"]          # a usage error, exit 2, nothing run
        return ["sweep", path, "--out", str(folder / "out"), "--executor", "local",
                "--format", "json"]

    run_file(capsys, doc, argv)


@fuzz_settings(60)
@given(doc=mutated(SCENARIO_BASE))
def test_mutated_scenarios_through_check(capsys, doc):
    run_file(capsys, doc, lambda path, _: ["check", "--scenario", path, "--json"])


@fuzz_settings(25)
@given(doc=mutated(SCENARIO_BASE))
def test_mutated_scenarios_through_linear(capsys, doc):
    result = run_file(capsys, doc, lambda path, _: ["linear", "--scenario", path, "--json"])
    if result is not None:
        code, out, _ = result
        assert code in (0, 2)
        assert code == 2 or "NaN" not in out and "Infinity" not in out


def test_nan_and_infinity_never_reach_json(capsys):
    code, out, _ = run_cli(capsys, ["linear", "--scenario", "paper-fault", "--json"])
    assert code == 0 and "Infinity" not in out and "NaN" not in out


# --- issue 15: overlapping axes, sizes at the limits, nesting, extremes, hostile strings -----

_KEY_FORMS = {("faults", "rho"): ["faults.rho"], ("faults", "bias"): ["faults.bias"]}
for _i in range(4):
    _KEY_FORMS[("faults", "rho", _i)] = [f"faults.rho[{_i}]", f"faults.rho[0{_i}]",
                                         f"faults.rho[00{_i}]"]
    _KEY_FORMS[("faults", "bias", _i)] = [f"faults.bias[{_i}]", f"faults.bias[0{_i}]"]
_VALUES = {2: [[0.9, 0.9, 0.9, 0.9], [1.0, 1.0, 1.0, 1.0]], 3: [0.8, 1.0]}


@fuzz_settings(60)
@given(picks=st.lists(st.sampled_from(sorted(_KEY_FORMS)), min_size=2, max_size=3),
       forms=st.lists(st.integers(0, 2), min_size=3, max_size=3))
def test_overlapping_axes_are_always_refused(tmp_path_factory, picks, forms):
    """Any two axes that set the same value (after normalising indices, or one inside the
    other) are refused naming both; disjoint ones are accepted."""
    keys = [_KEY_FORMS[p][f % len(_KEY_FORMS[p])] for p, f in zip(picks, forms)]
    if len(set(keys)) < len(keys):
        return                      # a TOML table cannot hold the same key twice
    axes = "".join(f'"{k}" = {to_toml({"v": _VALUES[len(p)]}).split("= ", 1)[1].strip()}\n'
                   for k, p in zip(keys, picks))
    path = tmp_path_factory.mktemp("ov") / "s.toml"
    path.write_text('name = "ov"\nbase = "paper-nominal"\ncontrollers = ["pid"]\n[axes]\n' + axes)
    overlap = any(a[:min(len(a), len(b))] == b[:min(len(a), len(b))]
                  for i, a in enumerate(picks) for b in picks[:i])
    if overlap:
        with pytest.raises(ConfigError) as exc:
            load_sweep(path)
        text = "\n".join(exc.value.problems)
        assert "sets what" in text
        bad = [line for line in exc.value.problems if "sets what" in line]
        assert all(line.count("axes.") == 2 for line in bad)
    else:
        assert len(load_sweep(path).axes) == len(keys)


@fuzz_settings(30)
@given(lengths=st.lists(st.integers(1, 5000), min_size=1, max_size=4),
       seeds=st.integers(1, 5), samples=st.one_of(st.none(), st.integers(1, 10**12)))
def test_sweep_sizes_at_the_limit(tmp_path_factory, lengths, seeds, samples):
    """Over MAX_RUNS is refused with the count and the factors, before cases are built; at or
    under it the spec has exactly that many runs."""
    import math as m

    from ftcanalysis.batch.spec import MAX_RUNS

    keys = ["faults.bias[0]", "faults.bias[1]", "faults.bias[2]", "faults.bias[3]"]
    axes = "".join(f'"{k}" = {{ linspace = [0.0, 0.1, {n}] }}\n' for k, n in zip(keys, lengths))
    total = (samples if samples is not None else m.prod(lengths)) * seeds
    path = tmp_path_factory.mktemp("sz") / "s.toml"
    path.write_text('name = "sz"\nbase = "paper-nominal"\ncontrollers = ["pid"]\n'
                    f"seeds = {seeds}\n" + (f"samples = {samples}\n" if samples else "")
                    + "[axes]\n" + axes)
    if total > MAX_RUNS:
        with pytest.raises(ConfigError, match=f"{total} runs; at most {MAX_RUNS}"):
            load_sweep(path)
    elif total <= 20_000:           # building larger accepted sweeps is not what is fuzzed
        assert len(load_sweep(path).runs()) == total


@fuzz_settings(20)
@given(depth=st.integers(1, 3000), table=st.booleans())
def test_nesting_depth(capsys, depth, table):
    """Arrays or inline tables nested to any depth: the scenario runs or is refused in one
    line, never a RecursionError."""
    inner = "{a = " * depth + "1" + "}" * depth if table else "[" * depth + "]" * depth
    run_file(capsys, f'name = "deep"\nx = {inner}\n',
             lambda path, _: ["simulate", "--scenario", path, "--controller", "pid"] + FAST)


_extreme = st.one_of(st.floats(min_value=1e-300, max_value=1e-6),
                     st.floats(min_value=1e6, max_value=1e300),
                     st.sampled_from([5e-324, 1e308]))
_EXTREME_KEYS = st.sampled_from(
    ["vehicle.mass", "vehicle.Ix", "vehicle.K3", "vehicle.K4", "command_filter.omega",
     "controllers.pid.position.kp", "controllers.pid.attitude.kd", "controllers.smc.position.c",
     "controllers.ndo-smc.attitude.alpha", "controllers.ndo-smc.attitude.k1"]
    + [f"controllers.ndo-smc.observer.{loop}.{g}" for loop in ("position", "attitude")
       for g in ("R", "a1", "a2", "w1", "w2")])


def _strict_json(text):
    import json

    def refuse(constant):
        raise AssertionError(f"{constant} in JSON")

    return json.loads(text, parse_constant=refuse)


@fuzz_settings(40)
@given(key=_EXTREME_KEYS, value=_extreme)
def test_numeric_extremes_through_linear(capsys, key, value):
    """Valid but extreme values: exit 0 with strict JSON (entries may say "not computable"),
    or exit 2 in one line; never a traceback."""
    code, out, _ = run_cli(capsys, ["linear", "--scenario", "paper-fault", "--set",
                                    f"{key}={value!r}", "--json"])
    assert code in (0, 2)
    if code == 0:
        doc = _strict_json(out)
        for by in doc["loops"].values():
            for m in by.values():
                assert m["linear_model"] or m["note"].startswith(("not computable",
                                                                  "no linear model"))
        for o in doc["observer"].values():
            assert o["poles"] is not None or o["note"].startswith("not computable (")


@fuzz_settings(40)
@given(key=_EXTREME_KEYS, value=_extreme)
def test_numeric_extremes_through_check(capsys, key, value):
    """The symbolic conditions of extreme values: evaluated, or failing as "not computable"
    (exit 1); strict JSON; never a traceback (OverflowError, LinAlgError, brentq's ValueError
    before)."""
    code, out, _ = run_cli(capsys, ["check", "--scenario", "paper-fault", "--set",
                                    f"{key}={value!r}", "--json"])
    assert code in (0, 1, 2)
    if code in (0, 1):
        doc = _strict_json(out)
        for c in doc["conditions"]:
            assert "note" not in c["values"] or (not c["holds"] and
                                                 c["values"]["note"].startswith("not computable"))


_hostile = st.one_of(
    st.sampled_from(["\x1b[2J", "\x1b]0;title\x07", "\u202e", "line\nbreak", "=HYPERLINK(1)",
                     "+cmd|' /C calc'!A0", "-1+1", "@SUM(1)", "\tx", "\rx", "<script>x</script>",
                     "$\\frac{a$", "&amp;"]),
    st.text(min_size=1, max_size=12))


@fuzz_settings(25)
@given(name=_hostile, description=_hostile)
def test_hostile_strings_into_terminal_and_csv(capsys, tmp_path_factory, name, description):
    """A scenario's description printed by ftc compare has no raw control or formatting
    character; a description axis value in results.csv never starts a formula."""
    import csv
    import json
    import unicodedata

    folder = tmp_path_factory.mktemp("hs")
    scen = folder / "s.toml"
    scen.write_text(to_toml({"name": "hostile", "description": description, "duration": 0.3}))
    code, out, _ = run_cli(capsys, ["compare", "--scenario", str(scen), "--controllers", "pid"])
    if code == 0:
        assert not any(unicodedata.category(ch) in ("Cc", "Cf") and ch != "\n" for ch in out)
    sweep = folder / "w.toml"
    sweep.write_text('name = "w"\nbase = "paper-nominal"\ncontrollers = ["pid"]\n[set]\n'
                     "duration = 0.3\n[axes]\ndescription = "
                     + json.dumps([name, description]) + "\n")
    code, _, _ = run_cli(capsys, ["sweep", str(sweep), "--out", str(folder / "o"), "--executor",
                                  "local", "-q"])
    if code == 0:
        with open(folder / "o" / "results.csv", newline="", encoding="utf-8") as fh:
            cells = [r["description"] for r in csv.DictReader(fh)]
        assert cells and all(not c or c[0] not in "=+-@\t\r" for c in cells)
        assert "<script>" not in (folder / "o" / "index.html").read_text(encoding="utf-8")
