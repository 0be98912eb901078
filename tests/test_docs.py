"""The generated references in docs/ stay current; every output name has its unit."""

import csv
import json
import math
from pathlib import Path

import pytest

from ftcanalysis._docs import keys_markdown, outputs_markdown
from ftcanalysis.cli import main
from ftcanalysis.columns import metric_unit, nested_units, trace_unit
from ftcanalysis.kernel import TRACE_BASE
from ftcanalysis.metrics import METRIC_NAMES

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.mark.parametrize("name,generate", [("keys.md", keys_markdown),
                                           ("outputs.md", outputs_markdown)])
def test_generated_references_are_current(name, generate):
    """Regenerate with ``python -m ftcanalysis._docs docs`` when this fails."""
    assert (DOCS / name).read_text(encoding="utf-8") == generate()


def test_every_key_of_ftc_keys_is_in_the_reference(capsys):
    assert main(["keys", "--json"]) == 0
    text = (DOCS / "keys.md").read_text(encoding="utf-8")
    for row in json.loads(capsys.readouterr().out):
        assert f"`{row['key']}`" in text, row["key"]


def test_every_output_name_has_a_unit():
    for name in TRACE_BASE:
        assert trace_unit(name), name
    for name in METRIC_NAMES:
        assert metric_unit(name), name
    assert trace_unit("U2") == "N m" and trace_unit("u1") == "N"
    assert trace_unit("D_roll") == "rad/s²" and trace_unit("d_ext_x") == "m/s²"
    assert metric_unit("after_transient_rmse_3d") == "m"
    assert metric_unit("chattering_u1") == "N/s"


def test_only_the_input_pairs_differ_by_case_alone():
    """U1..U4 (commanded) and u1..u4 (applied) are the documented file interface; every other
    pair of trace names differs by more than case (D_x lumped, d_ext_x external)."""
    seen = {}
    for n in TRACE_BASE:
        seen.setdefault(n.lower(), []).append(n)
    pairs = sorted(tuple(v) for v in seen.values() if len(v) > 1)
    assert pairs == [(f"U{i}", f"u{i}") for i in range(1, 5)]


def test_json_outputs_carry_units_in_the_shape_of_the_metrics(capsys):
    assert main(["compare", "--scenario", "paper-nominal", "--set", "duration=1.0",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    units = doc["units"]
    assert units == nested_units()

    def same_shape(values, shape):
        if isinstance(shape, dict):
            assert set(values) == set(shape)
            for k in shape:
                same_shape(values[k], shape[k])

    same_shape(doc["runs"][0]["metrics"], units["metrics"])
    assert units["metrics"]["rmse"]["roll"] == "rad" and units["t_end"] == "s"


def test_traces_csv_times_in_shortest_form_and_rmse_3d(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", "paper-nominal", "--controller", "pid", "--set",
                 "duration=0.5", "--trace-every", "1", "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    with open(out / "traces.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[350]["t"] == "0.35" and rows[3]["t"] == "0.003"
    r = doc["metrics"]["rmse"]
    assert doc["metrics"]["rmse_3d"] == pytest.approx(
        math.sqrt(r["x"] ** 2 + r["y"] ** 2 + r["z"] ** 2), rel=1e-12)
