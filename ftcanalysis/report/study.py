"""The paper study: every scenario under every controller, with the analyses (layer L8).

:func:`run_study` runs the numerics of a report and times each stage; the rendering is in
:mod:`ftcanalysis.report.render`.
"""

import functools
import time
from dataclasses import dataclass, field

import numpy as np

from .. import _fork
from ..analysis.cached import cached_document, check, is_cached, linear_numbers
from ..analysis.linear import linear_analysis
from ..controllers import controller_names, get_controller
from ..simulator import compare

__all__ = ["Study", "run_study", "DEFAULT_SCENARIOS", "STUDIES", "BODE_CHANNELS"]

#: ``ftc report`` with no --scenario: the paper's two cases and the shipped readings.
DEFAULT_SCENARIOS = ("paper-nominal", "paper-fault", "paper-fault-accel", "paper-fault-printed",
                     "step-nominal")
#: The studies ``ftc report --study NAME`` renders: their scenarios.
STUDIES = {"paper": DEFAULT_SCENARIOS,
           "rotors": ("rotor-loss", "rotor-out", "gusty-hover", "noisy-helix")}
#: Channels whose loops get Bode plots.
BODE_CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")
TRACE_EVERY = 10


@dataclass
class Study:
    """Everything a report shows.

    Attributes
    ----------
    scenarios : list of Scenario
    results : list of SimResult
        ``results[i]`` is scenario ``i`` under every controller of ``controllers``, with
        traces.
    controllers : list of str
        The registered controllers compared.
    checks, linear : list of dict
        ``ftc check`` and ``ftc linear`` documents per scenario.
    bode : dict
        Frequency responses of the first scenario: ``loops[channel][controller]`` and
        ``observer[loop]`` -> ``(omega, magnitude dB, phase deg)``.
    timings : dict
        Wall time (s) per stage.
    tuned : dict
        With ``ftc report --tuned``: the tuned gains per controller
        (:func:`ftcanalysis.report.tuned.load_tuned`) and ``source``, the folder.
    """

    scenarios: list
    controllers: list = field(default_factory=controller_names)
    results: list = field(default_factory=list)
    checks: list = field(default_factory=list)
    linear: list = field(default_factory=list)
    bode: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    tuned: dict = field(default_factory=dict)
    _finish: object = field(default=None, init=False, repr=False, compare=False)

    def complete(self):
        """Wait for the symbolic conditions and linear analyses of ``run_study(...,
        wait=False)`` (``checks``, ``linear``, ``bode`` and their ``timings`` are filled
        then); returns the study."""
        finish, self._finish = self._finish, None
        if finish is not None:
            finish()
        return self

    def runs(self, i):
        """JSON documents of scenario ``i``'s runs (as ``ftc compare --json`` prints them)."""
        r = self.results[i]
        return [r.run_json(k) for k in range(len(r))]


def _bode(lin):
    """Frequency responses ``(omega, magnitude dB, phase deg)`` as lists (JSON, cached)."""
    from ..analysis import linear as la

    omega = np.logspace(-2, 3, 400)

    def response(system):
        return [omega.tolist(), *(np.asarray(v).tolist() for v in la.bode(system, omega))]

    loops = {ch: {name: response(L) for name, L in lin.loops[ch].items()}
             for ch in BODE_CHANNELS}
    observers = {name: response(G) for name, G in lin.observers.items()
                 if lin.numbers["observer"][name]["stable"]}
    return {"loops": loops, "observer": observers}


def _arrays(doc):
    """The cached responses as ``(omega, magnitude, phase)`` tuples of arrays."""
    return {"loops": {ch: {name: tuple(np.asarray(v) for v in r) for name, r in by.items()}
                      for ch, by in doc["loops"].items()},
            "observer": {name: tuple(np.asarray(v) for v in r)
                         for name, r in doc["observer"].items()}}


def _linear(scenarios, controllers, use_cache, indices):
    """``(linear, bode, seconds)`` of ``scenarios[i]`` for ``i`` in ``indices``: the
    :func:`linear_numbers` document, the Bode responses of the first scenario (else None) and
    the seconds they took. Loops the scenarios share are analysed once."""
    margins = {}
    out = []
    for i in indices:
        s = scenarios[i]
        t0 = time.perf_counter()
        first = bode = None
        if i == 0:      # the first scenario's python-control objects also give the Bode plots
            def responses():
                nonlocal first
                first = linear_analysis(s, controllers, cache=margins)
                return _bode(first)

            bode = cached_document("bode", s, responses, use_cache, controllers)
        linear = linear_numbers(s, use_cache=use_cache, controllers=controllers, analysis=first,
                                margins=margins)
        out.append((linear, bode, time.perf_counter() - t0))
    return out


def _linear_cached(study, i, use_cache):
    s, names = study.scenarios[i], study.controllers
    return use_cache and is_cached("linear", s, names) and (i > 0 or is_cached("bode", s, names))


def _checks(scenarios, use_cache, indices):
    """``(document, seconds)`` of :func:`~ftcanalysis.analysis.cached.check` of
    ``scenarios[i]`` for ``i`` in ``indices``."""
    out = []
    for i in indices:
        t0 = time.perf_counter()
        out.append((check(scenarios[i], use_cache=use_cache), time.perf_counter() - t0))
    return out


def _in_a_process(compute, indices, say, what):
    """Start ``compute(indices)`` in a forked process where :func:`ftcanalysis._fork.can_fork`
    and there is something to compute; returns :func:`_results`'s ``collect`` (or None)."""
    if not indices or not _fork.can_fork():
        return None
    say(f"{what} of {len(indices)} scenarios in a process of its own")
    return _fork.start(compute, [indices])


def _results(collect, indices, n, compute, say, what):
    """``{i: compute([i])[0]}`` for ``i`` in ``range(n)``: ``indices``' from the forked
    process of :func:`_in_a_process` (``collect``, or None), the others (and all of them if
    that process failed) computed here."""
    done = dict(zip(indices, collect()[0] or ())) if collect else {}
    rest = [i for i in range(n) if i not in done]
    if rest:
        say(f"{what} of {len(rest)} scenarios")
        done.update(zip(rest, compute(rest)))
    return done


def run_study(scenarios, progress=None, use_cache=True, controllers=None, wait=True):
    """Simulate, check and linearise every scenario.

    The symbolic conditions and the linear analyses that are not cached are computed in two
    forked processes (where :func:`ftcanalysis._fork.can_fork`) while this one simulates: the
    checks (SymPy) from the start, the linear analyses (python-control) once the first scenario
    is simulated. The documents do not depend on where they were computed, and the
    ``symbolic`` and ``linear`` timings are then those processes' seconds, beside the
    ``simulation`` one. With ``wait=False`` the study returns once it is simulated, and
    :meth:`Study.complete` waits for the checks and the linear analyses (a report draws the
    simulation's figures meanwhile).

    Parameters
    ----------
    scenarios : sequence of Scenario
    controllers : sequence of str, optional
        Registered controller names (default: every one).
    progress : callable, optional
        ``progress(message)`` is called before each step.
    use_cache : bool
        Read and write the on-disk cache of the symbolic and linear analyses.

    Returns
    -------
    Study
    """
    say = progress or (lambda message: None)
    controllers = controller_names() if controllers is None else list(controllers)
    for name in controllers:
        get_controller(name)
    study = Study(scenarios=list(scenarios), controllers=controllers)
    n = len(study.scenarios)
    linear = functools.partial(_linear, study.scenarios, controllers, use_cache)
    checks = functools.partial(_checks, study.scenarios, use_cache)
    pending = [i for i in range(n) if not _linear_cached(study, i, use_cache)]
    unchecked = [i for i in range(n)
                 if not (use_cache and is_cached("check", study.scenarios[i]))]
    # SymPy needs nothing this process loads to simulate: the checks start at once, on the
    # core this process leaves idle while it loads numba's compiler context
    collect_checks = _in_a_process(checks, unchecked, say, "symbolic conditions")
    collect = None
    clock = time.perf_counter
    t = {"simulation": 0.0, "symbolic": 0.0, "linear": 0.0}
    for i, s in enumerate(study.scenarios):
        say(f"[{i + 1}/{n}] {s.name}: simulating {', '.join(controllers)}")
        t0 = clock()
        study.results.append(compare(s, controllers, traces=True, trace_every=TRACE_EVERY))
        t["simulation"] += clock() - t0
        if i == 0 and pending and _fork.can_fork():
            # forked once numba's compiler context is loaded (the first call of a compiled
            # function, about 0.6 s of CPU), which the linear analysis would load again, and
            # with matplotlib's figure modules, which python-control imports there and the
            # report's figures here (0.4-0.5 s)
            import matplotlib.backends.backend_svg  # noqa: F401
            import matplotlib.figure  # noqa: F401

            collect = _in_a_process(linear, pending, say, "linear analysis")
    study.timings = t

    def finish():
        docs = _results(collect_checks, unchecked, n, checks, say, "symbolic conditions")
        study.checks = [docs[i][0] for i in range(n)]
        t["symbolic"] += sum(docs[i][1] for i in range(n))
        done = _results(collect, pending, n, linear, say, "linear analysis")
        for i in range(n):
            doc, bode, seconds = done[i]
            study.linear.append(doc)
            if bode is not None:
                study.bode = _arrays(bode)
            t["linear"] += seconds

    study._finish = finish
    return study.complete() if wait else study
