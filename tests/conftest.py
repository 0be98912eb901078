"""Shared helpers of the test suite.

The suite runs with a cache folder of its own (``FTC_CACHE_DIR``, removed at the end) unless
one is set: the tests see what a fresh install sees (the compiled kernels the installed wheel
ships, :func:`pytest_sessionstart`), not the compiled kernels and analyses that earlier runs on
the machine left in the platform's cache folder (with those, one test took 2 s or 77 s
depending on the machine's history).
"""

import os
import shutil
import tempfile
from pathlib import Path

if not os.environ.get("FTC_CACHE_DIR"):        # before ftcanalysis is imported
    os.environ["FTC_CACHE_DIR"] = _OWN_CACHE = tempfile.mkdtemp(prefix="ftc-tests-cache-")
else:
    _OWN_CACHE = None

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from ftcanalysis.scenarios import load_scenario  # noqa: E402


def pytest_sessionstart(session):
    """Put the compiled kernels of the installed wheel into the suite's cache (a fresh install
    has them): ``python -m pytest`` imports the package from the checkout, whose folder has no
    compiled kernels, so every kernel would compile once more. Only a wheel built from these
    very sources is used (its manifest's source hash: ``ftcanalysis._bundle``); the tests of
    compiling and of the installed wheel use cache folders of their own (the wheel's build
    uses this one, and loads these kernels)."""
    from importlib import metadata

    from ftcanalysis import _bundle

    installed = [Path(d.locate_file("ftcanalysis/compiled")).resolve()
                 for d in metadata.distributions(name="ftcanalysis")]
    folders = [f for f in installed if f.is_dir() and f != _bundle.FOLDER]
    if not folders:
        return
    for dispatcher in _bundle.dispatchers():
        _bundle.install(dispatcher, folders[0])


#: The subprocesses of the collected tests marked ``early``: node id -> (folder, processes).
_EARLY = {}


def _start_early(item):
    if item.nodeid not in _EARLY:
        folder = Path(tempfile.mkdtemp(prefix="ftc-tests-early-"))
        _EARLY[item.nodeid] = (folder, item.get_closest_marker("early").args[0](folder))
    return _EARLY[item.nodeid]


def pytest_collection_modifyitems(session, config, items):
    """The tests marked ``early`` run last (in their order), so that their subprocesses have
    the rest of the suite to run in."""
    items[:] = ([i for i in items if not i.get_closest_marker("early")]
                + [i for i in items if i.get_closest_marker("early")])


def pytest_collection_finish(session):
    """Start the subprocesses of the collected tests marked ``early``
    (``@pytest.mark.early.with_args(start)``, ``start(folder)`` returning a list of
    ``subprocess.Popen``; ``with_args``, since a mark called with one function marks that
    function): tests that compile kernels with an empty cache for a minute or more, while the
    suite, which runs one test at a time, leaves about one of the two cores idle. They run at a
    lower priority (``nice``), so that the tests before them are not slowed; their test waits
    for them (the ``early`` fixture)."""
    if session.config.option.collectonly:
        return
    for item in session.items:
        if item.get_closest_marker("early"):
            _start_early(item)


@pytest.fixture
def early(request):
    """``(folder, processes)`` of a test marked ``early``, started at the end of the
    collection."""
    return _start_early(request.node)


def nice_command(argv):
    """``argv`` run at a lower priority (for ``early`` subprocesses)."""
    return ["nice", "-n", "10", *argv]


def pytest_unconfigure(config):
    for folder, procs in _EARLY.values():
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        shutil.rmtree(folder, ignore_errors=True)
    if _OWN_CACHE is not None:
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)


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
