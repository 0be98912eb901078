"""Results that show themselves in a notebook: pandas frames, figures, HTML tables."""

import numpy as np
import pytest

from ftcanalysis import check, compare, linear_analysis, load_scenario
from ftcanalysis.analysis.cached import linear_numbers
from ftcanalysis.columns import trace_unit
from ftcanalysis.report.plots import scenario_figures


@pytest.fixture(scope="module")
def result():
    return compare(load_scenario("paper-fault-accel", ["duration=3.0"]))


def test_to_pandas_is_the_trace_with_units(result):
    pytest.importorskip("pandas")
    for i in range(len(result)):
        df, tr = result.to_pandas(i), result.trace(i)
        assert df.index.name == "t" and np.array_equal(df.index.to_numpy(), tr["t"])
        assert list(df.columns) == [n for n in result.trace_names if n != "t"]
        np.testing.assert_array_equal(df["D_roll"].to_numpy(), tr["D_roll"])
        assert df.attrs["units"]["D_roll"] == trace_unit("D_roll") == "rad/s²"
        assert df.attrs["controller"] == result.controllers[i]


def test_plot_draws_what_the_report_draws(result):
    figs = result.plot()
    svgs = scenario_figures(result.scenarios[0], result)
    assert [c for c, _ in figs] == [c for c, _ in svgs]
    assert all(type(f).__name__ == "Figure" for _, f in figs)
    assert len(result.plot([2])) == len(figs)        # NDO-SMC alone: the same five figures
    assert len(result.plot([0])) == len(figs) - 1    # PID alone: no observer figure
    with pytest.raises(ValueError, match="share their scenario"):
        _mixed().plot([0, 1])


def _mixed():
    from ftcanalysis import simulate

    return simulate([load_scenario("paper-nominal", ["duration=1.0"]),
                     load_scenario("step-nominal", ["duration=1.0"])], "pid", traces=True)


def test_html_tables_of_results_and_documents(result):
    html = result._repr_html_()
    for name in result.controllers:
        assert f"<td>{name}</td>" in html
    doc = check(load_scenario("paper-fault"))
    html = doc._repr_html_()
    assert all(c["id"] in html for c in doc["conditions"]) and "FAILS" in html
    lin = linear_numbers(load_scenario("paper-fault"))
    assert "at faults" in lin._repr_html_() and "ndo-smc" in lin._repr_html_()
    assert "python-control" in linear_analysis(load_scenario("paper-fault"), ["pid"])._repr_html_()
