"""Shared helpers of the test suite."""

import numpy as np
import pytest

from ftcanalysis.scenarios import load_scenario


@pytest.fixture(scope="session")
def paper_fault():
    return load_scenario("paper-fault")


def position_rmse(result, i=0):
    """3-D position RMSE of run ``i`` (m): the root of the sum of the axis MSEs."""
    return float(np.sqrt(sum(result.metrics[f"rmse_{c}"][i] ** 2 for c in "xyz")))


def one_error_line(capsys, args):
    """Run ``ftc args`` in this process; it must exit 2 with one line on stderr, returned."""
    from ftcanalysis.cli import main

    code = main(args)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    return err[0]


@pytest.fixture
def isolated_registry():
    """Controllers and plugins registered by a test are forgotten after it."""
    from ftcanalysis import controllers

    saved, plugins = dict(controllers.CONTROLLERS), dict(controllers._PLUGINS)
    yield
    controllers.CONTROLLERS.clear()
    controllers.CONTROLLERS.update(saved)
    controllers._PLUGINS.clear()
    controllers._PLUGINS.update(plugins)
