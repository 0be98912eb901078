"""The vectorised elementary functions (ftcanalysis.fastmath) against mpmath, and the kernels
with them against the kernels with libm's (``FTC_STRICT_MATH=1``, the strict kernels)."""

import json
import os
import re
import subprocess
import sys

import mpmath
import numpy as np
import pytest
from conftest import nice_command

from ftcanalysis._jit import njit
from ftcanalysis.controllers import controller_names
from ftcanalysis.controllers.smc import _TANH_SLOTS
from ftcanalysis.fastmath import STRICT, sincos, sincos_unreduced, tanh_inplace, unreduced
from ftcanalysis.scenarios import builtin_names, load_scenario
from ftcanalysis.simulator import composition_of, simulate

pytestmark = pytest.mark.skipif(STRICT, reason="compares the vectorised functions with libm's")


@njit
def _tanh_array(x):
    out = x.copy()
    tanh_inplace(out, 0, out.size)
    return out


def _ulps(got, exact):
    return np.abs(got - exact) / np.spacing(np.abs(exact))


def test_tanh_is_within_one_ulp_of_the_correctly_rounded_value():
    """Reference: mpmath's tanh at 40 digits, rounded to double; 2,000 random points in each
    band (log-uniform magnitude, both signs), from subnormal to past the point where tanh
    rounds to 1, and the band edges of the implementation."""
    mpmath.mp.dps = 40
    rng = np.random.default_rng(7)
    bands = [(1e-310, 1e-8), (1e-8, 1e-3), (1e-3, 0.3), (0.3, 0.7), (0.6, 1.5), (1.5, 5.0),
             (5.0, 19.5), (19.0, 1e3)]
    edges = np.array([0.625, np.nextafter(0.625, 0), 19.1, np.nextafter(19.1, 0), 19.06])
    for lo, hi in bands:
        x = np.exp(rng.uniform(np.log(lo), np.log(hi), 2000)) * rng.choice([-1.0, 1.0], 2000)
        x = np.concatenate([x, edges, -edges]) if hi == 19.5 else x
        exact = np.array([float(mpmath.tanh(mpmath.mpf(float(v)))) for v in x])
        assert _ulps(_tanh_array(x), exact).max() <= 1.0, (lo, hi)


def test_tanh_of_special_values():
    x = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -5e-324, 1e308, -1e308])
    got = _tanh_array(x)
    assert np.array_equal(got, np.tanh(x), equal_nan=True)
    assert list(np.signbit(got[:2])) == [False, True]


def test_tanh_gives_the_same_bits_whether_or_not_a_value_needs_its_exp_side():
    """``tanh_inplace`` computes only the rational side when every value is below 0.625 in
    magnitude, else both sides of every value: the small values' bits must not depend on which
    loop ran (a run's numbers must not depend on its other observer channels)."""
    rng = np.random.default_rng(3)
    x = rng.uniform(-0.625, 0.625, 4000)
    x[:4] = [0.0, -0.0, np.nextafter(0.625, 0), -np.nextafter(0.625, 0)]
    alone = _tanh_array(x)
    for other in (0.625, -3.0, 1e3, np.inf, np.nan):
        mixed = _tanh_array(np.append(x, other))
        assert np.array_equal(mixed[:-1], alone), other
        assert np.array_equal(mixed[-1:], _tanh_array(np.array([other, 0.7]))[:1],
                              equal_nan=True), other


def test_the_tanh_loop_is_vectorised():
    """LLVM turns the loop into vector instructions (the point of the module)."""
    _tanh_array(np.zeros(4))
    ir = _tanh_array.inspect_llvm(_tanh_array.signatures[0])
    assert " x double>" in ir


@njit
def _observer_tanh(x):
    tanh_inplace(x, 0, _TANH_SLOTS)     # NDO-SMC's call: a count LLVM knows when it compiles


def test_the_tanh_loops_of_a_constant_count_are_vectorised_too():
    """With NDO-SMC's constant count (twelve then, now sixteen), LLVM unrolled the rational loop
    into twelve scalar copies before its vectoriser ran (twelve scalar divisions, about 6 % of
    NDO-SMC's kernel); the trip counts are hidden from it, so both loops are vector loops (a scalar
    remainder loop of each may stay, one division each for the rational side and three for
    the full one)."""
    if STRICT:
        pytest.skip("libm's tanh under FTC_STRICT_MATH")
    _observer_tanh(np.zeros(_TANH_SLOTS))
    ir = _observer_tanh.inspect_llvm(_observer_tanh.signatures[0])
    vector = re.findall(r"= fdiv <\d+ x double>", ir)
    scalar = re.findall(r"= fdiv double", ir)
    assert len(vector) >= 2 and len(scalar) <= 4, (len(vector), len(scalar))


@njit
def _sincos_array(x):
    s, c = np.empty_like(x), np.empty_like(x)
    for i in range(x.size):
        s[i], c[i] = sincos(x[i])
    return s, c


def test_sincos_is_within_one_ulp_of_the_correctly_rounded_values():
    """Reference: mpmath's sin and cos at 40 digits, rounded to double; 2,000 random points in
    each band (log-uniform magnitude, both signs) from subnormal to 2^20 pi/2 (the reduction's
    range; a run's angles stay far inside it), the multiples of pi/4 and pi/2 nearest to the
    quadrant boundaries, and points near the zeros of sin and cos (where the reduction's
    cancellation is worst; within one ulp of the value there, which is tiny)."""
    mpmath.mp.dps = 40
    rng = np.random.default_rng(11)
    bands = [(1e-310, 1e-8), (1e-8, 0.1), (0.1, 0.8), (0.7, 4.0), (4.0, 100.0),
             (100.0, 2.0 ** 20 * np.pi / 2)]
    near = np.array([k * np.pi / 4 for k in range(1, 400)])
    near = np.concatenate([near, np.nextafter(near, 0), np.nextafter(near, 10 * near)])
    for lo, hi in bands:
        x = np.exp(rng.uniform(np.log(lo), np.log(hi), 2000)) * rng.choice([-1.0, 1.0], 2000)
        if hi == 4.0:
            x = np.concatenate([x, near[:30], -near[:30]])
        if hi == 100.0:
            x = np.concatenate([x, near, -near])
        s, c = _sincos_array(x)
        es = np.array([float(mpmath.sin(mpmath.mpf(float(v)))) for v in x])
        ec = np.array([float(mpmath.cos(mpmath.mpf(float(v)))) for v in x])
        assert _ulps(s, es).max() <= 1.0, (lo, hi)
        assert _ulps(c, ec).max() <= 1.0, (lo, hi)


def test_sincos_of_special_values():
    x = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -5e-324])
    s, c = _sincos_array(x)
    with np.errstate(invalid="ignore"):
        assert np.array_equal(s, np.sin(x), equal_nan=True)
        assert np.array_equal(c, np.cos(x), equal_nan=True)
    assert list(np.signbit(s[:2])) == [False, True]


def test_the_sincos_loop_is_vectorised():
    _sincos_array(np.zeros(4))
    ir = _sincos_array.inspect_llvm(_sincos_array.signatures[0])
    assert " x double>" in ir


@njit
def _sincos_unreduced_array(x):
    s, c, ok = np.empty_like(x), np.empty_like(x), np.empty(x.size, np.bool_)
    for i in range(x.size):
        s[i], c[i] = sincos_unreduced(x[i])
        ok[i] = unreduced(x[i])
    return s, c, ok


def test_sincos_without_the_reduction_gives_its_bits_wherever_it_applies():
    """The block (``model/block.py``) takes the sines and cosines of angles below pi/4 without
    the reduction by pi/2: ``unreduced`` must hold below pi/4, up to the last double before
    it, and not at or after it, nor for inf or NaN (where ``sincos`` may reduce by a multiple
    of pi/2), and where it holds ``sincos_unreduced`` must give ``sincos``' bits."""
    rng = np.random.default_rng(5)
    quarter = np.pi / 4
    edge = np.array([quarter, np.nextafter(quarter, 0), np.nextafter(quarter, 1),
                     np.nextafter(np.nextafter(quarter, 0), 0)])
    x = np.concatenate([np.exp(rng.uniform(np.log(1e-310), np.log(0.8), 20000)),
                        edge, [0.0, 5e-324, 1.0, 3.0, np.inf, np.nan]])
    x = np.concatenate([x, -x])
    s, c, ok = _sincos_unreduced_array(x)
    with np.errstate(invalid="ignore"):
        assert np.array_equal(ok, np.abs(x) < quarter)
    rs, rc = _sincos_array(x[ok])
    assert s[ok].tobytes() == rs.tobytes() and c[ok].tobytes() == rc.tobytes()


_STRICT_RUN = """
import json, sys
import numpy as np
from ftcanalysis.fastmath import STRICT
assert STRICT
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import simulate
runs = json.loads(sys.argv[1])
from ftcanalysis.kernel import _KERNELS
r = simulate([load_scenario(s) for s, _ in runs], [c for _, c in runs], traces=True,
             trace_every=50)
stats = [k.stats for k in _KERNELS.values()]
np.savez(sys.argv[2], status=np.asarray(r.status, dtype=str), t_end=r.t_end,
         traces=r.traces, hits=[sum(s.cache_hits.values()) for s in stats],
         misses=[sum(s.cache_misses.values()) for s in stats],
         **{f"metric/{k}": v for k, v in r.metrics.items()})
"""


def _runs():
    return [(s, c) for s in builtin_names() for c in controller_names()]


def _start_strict(folder):
    """The strict kernels' batch, in a fresh interpreter with an empty cache of its own."""
    env = {**os.environ, "FTC_STRICT_MATH": "1", "FTC_CACHE_DIR": str(folder / "cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    with open(folder / "stderr", "w") as err:
        return [subprocess.Popen(nice_command([sys.executable, "-c", _STRICT_RUN,
                                               json.dumps(_runs()), str(folder / "strict.npz")]),
                                 env=env, stdout=subprocess.DEVNULL, stderr=err)]


@pytest.mark.slow
@pytest.mark.early.with_args(_start_strict)
def test_the_kernels_equal_the_strict_kernels_on_every_builtin_scenario_and_controller(early):
    """Every built-in scenario (its full duration) under every built-in controller, with the
    vectorised functions and, in a fresh interpreter with an empty cache, with libm's: the same
    status and end time (a divergence at the same step); each metric within 1e-9 of its largest
    magnitude over the runs, and within 1e-9 relative in every run but one; the traces (every
    50th step) within 1e-9 of their column's largest magnitude in the run.

    The one run: step-nominal under NDO-SMC, whose yaw channel nothing excites, so that its
    error (1.8e-7 rad RMS) and the total variation of U4 (0.026 N m) are the rounding of the
    other channels fed back through the sliding law: there the two kernels differ by 5.6e-9 and
    9.0e-8 relative (1.0e-15 rad and 2.4e-9 N m; measured when this test was written). The
    traces allow 1e-12 (m, rad, m/s^2, N, ...) besides: the lumped disturbances ``D_*`` of the
    runs without disturbances are rounding residues of about 1e-14 around zero.

    The strict kernels, missing from the empty cache, compile at the same time in forked
    processes that fill numba's disk cache (``simulator._precompile``): the batch itself loads
    every one (a cache hit each, no miss).
    """
    folder, (proc,) = early
    assert proc.wait(timeout=1200) == 0, (folder / "stderr").read_text()[-3000:]
    runs = _runs()
    strict = np.load(folder / "strict.npz")
    kernels = {composition_of(load_scenario(s), c) for s, c in runs}
    assert len(kernels) > 2
    assert list(strict["hits"]) == [1] * len(kernels) and list(strict["misses"]) == [0] * len(
        kernels)
    fast = simulate([load_scenario(s) for s, _ in runs], [c for _, c in runs], traces=True,
                    trace_every=50)
    assert list(fast.status) == list(strict["status"])
    assert np.array_equal(fast.t_end, strict["t_end"])
    assert any(s != "ok" for s in fast.status)        # a divergence is among the compared
    noise = runs.index(("step-nominal", "ndo-smc"))
    for k, v in fast.metrics.items():
        ref = strict[f"metric/{k}"]
        assert np.array_equal(np.isnan(v), np.isnan(ref)), k
        assert np.nanmax(np.abs(v - ref)) <= 1e-9 * np.nanmax(np.abs(ref)), k
        others = np.arange(len(runs)) != noise
        np.testing.assert_allclose(v[others], ref[others], rtol=1e-9, atol=1e-15,
                                   equal_nan=True, err_msg=k)
    assert np.array_equal(np.isnan(fast.traces), np.isnan(strict["traces"]))
    scale = np.max(np.nan_to_num(np.abs(strict["traces"])), axis=1, keepdims=True)
    diff = np.nan_to_num(np.abs(fast.traces - strict["traces"]))
    assert np.all(diff <= 1e-9 * scale + 1e-12)
