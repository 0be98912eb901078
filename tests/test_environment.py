"""Sensors (noise, bias, delay) and wind (Dryden turbulence) against their closed forms."""

import numba
import numpy as np
import pytest

from conftest import one_error_line
from ftcanalysis.noise import STREAMS, normal, seed_generator
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import simulate
from ftcanalysis.wind import WIND_STATE, WindSpec, dryden_psd, start_wind, wind_step


_N_Z = WIND_STATE.size


@numba.njit
def _gusts(wp, dt, n):
    z, W, g = np.zeros(_N_Z), np.zeros(3), np.zeros(1, np.uint64)
    start_wind(wp, z, g)
    out = np.empty((n, 3))
    for k in range(n):
        wind_step(wp, z, dt, k == 0, W, g)
        out[k] = W
    return out


def test_dryden_gusts_have_the_closed_form_spectrum_and_variance():
    """16000 s of gusts (L = 10 m, V = 5 m/s: a 2 s time constant) sampled at 100 Hz: the
    variance of each component within 20 % of sigma^2, and the Welch spectrum, averaged in five
    bands per decade from 0.1 to 1 rad/s (around the corner V / L = 0.5 rad/s), within 4.5
    standard errors of the Dryden forms ``sigma^2 (2 L / (pi V)) / (1 + (L w / V)^2)`` (u) and
    ``sigma^2 (L / (pi V)) (1 + 3 (L w / V)^2) / (1 + (L w / V)^2)^2`` (v, w).

    The standard error of a band mean: each Welch bin has ``nu = 36 K^2 / (19 K - 1)`` degrees
    of freedom for K half-overlapping Hann segments (Percival and Walden, Spectral Analysis for
    Physical Applications, sect. 6.17), and neighbouring bins are correlated, so a band of m
    bins counts as max(1, m / 2) independent ones: 7 % in the lowest band (two bins), 3 % in
    the highest (ten). A fixed 20 % was 2.7 standard errors in the lowest bands, where seeds 7
    and 9 of 7 to 12 fell outside it with the generator of ftcanalysis.noise; the deviations of
    ten seeds average within 2 % of zero in every band, as with NumPy's generator."""
    from scipy.signal import welch

    sigma, L, V, dt, n, seg = (1.5, 1.0, 0.5), 10.0, 5.0, 0.01, 1_600_000, 2 ** 14
    spec = WindSpec(kind="dryden", mean=(0.0, 0.0, 0.0), sigma=sigma, length=(L, L, L),
                    airspeed=V)
    g = _gusts(spec.pack(7), dt, n)
    edges = np.logspace(-1, 0, 6)
    K = 1 + (n - seg) // (seg // 2)
    nu = 36 * K ** 2 / (19 * K - 1)
    for j, axis in enumerate("uvw"):
        assert np.var(g[:, j]) == pytest.approx(sigma[j] ** 2, rel=0.2), axis
        f, S = welch(g[:, j], fs=1 / dt, nperseg=seg)
        omega, phi = 2 * np.pi * f, S / (2 * np.pi)        # one-sided, per rad/s
        for lo, hi in zip(edges[:-1], edges[1:]):
            band = (omega >= lo) & (omega < hi)
            want = np.mean(dryden_psd(axis, omega[band], sigma[j], L, V))
            se = np.sqrt(2.0 / (nu * max(1.0, band.sum() / 2)))
            assert np.mean(phi[band]) == pytest.approx(want, rel=4.5 * se), (axis, lo)


def test_a_constant_wind_pushes_through_the_drag():
    """3 m/s along x: an acceleration K1 W / m on x, which PID's integral action holds against
    (the trace's wind column is the mean)."""
    s = load_scenario("gusty-hover", ['wind.kind="constant"', "duration=10"])
    r = simulate(s, "pid", traces=True)
    tr = r.trace(0)
    assert np.all(tr["wind_x"] == 3.0) and np.all(tr["wind_y"] == 0.0)
    v = s.vehicle                           # the drag acceleration, traced with d_ext
    assert np.allclose(tr["d_ext_x"], v.K1 * 3.0 / v.mass, rtol=1e-15, atol=0)
    assert np.all(tr["d_ext_y"] == 0.0)
    still = simulate(load_scenario("gusty-hover", ['wind.kind="none"', "duration=10"]), "pid")
    assert r.metrics["rmse_x"][0] > still.metrics["rmse_x"][0]


def test_sensor_noise_bias_and_delay():
    """Position noise 1 cm with a 2 cm bias on x; attitude delayed by 7 control periods:
    the x error of what the controller read has the bias as mean and the noise as standard
    deviation (5000 samples: within 5 %), and the attitude it read is the true one 7 steps
    before, to the bit."""
    s = load_scenario("paper-nominal", ["duration=5", "sensors.position.noise=[0.01, 0, 0]",
                                        "sensors.position.bias=[0.02, 0, 0]",
                                        "sensors.attitude.delay=0.007"])
    r = simulate(s, "pid", traces=True, trace_every=1)
    tr = r.trace(0)
    e = tr["x_meas"][1:] - tr["x"][1:]
    assert np.mean(e) == pytest.approx(0.02, abs=0.01 * 4 / np.sqrt(len(e)))
    assert np.std(e) == pytest.approx(0.01, rel=0.05)
    assert np.array_equal(tr["y_meas"], tr["y"])
    assert np.array_equal(tr["roll_meas"][7:], tr["roll"][:-7])
    again = simulate(s, "pid", traces=True, trace_every=1).trace(0)
    assert np.array_equal(again["x_meas"], tr["x_meas"])
    other = simulate(load_scenario("paper-nominal", ["duration=5", "seed=3",
                                                     "sensors.position.noise=[0.01, 0, 0]"]),
                     "pid", traces=True, trace_every=1).trace(0)
    assert not np.array_equal(other["x_meas"], tr["x_meas"])


def test_runs_with_and_without_sensors_share_a_batch():
    """A run's numbers do not depend on the batch it is in (its noise is seeded per run)."""
    noisy = load_scenario("noisy-helix", ["duration=3"])
    alone = simulate(noisy, "ndo-smc", traces=False)
    mixed = simulate([load_scenario("paper-nominal", ["duration=3"]), noisy, noisy],
                     "ndo-smc", traces=False)
    for name in ("rmse_x", "rmse_roll", "chattering_u1"):
        assert mixed.metrics[name][1] == alone.metrics[name][0]
        assert mixed.metrics[name][2] == alone.metrics[name][0]


@pytest.mark.parametrize("override, message", [
    ("sensors.attitude.delay=0.0015", "sensors.attitude.delay: must be a whole number of "
                                      "control periods of 0.001 s"),
    ("sensors.rates.noise=[-1, 0, 0]", "sensors.rates.noise[0]: must be >= 0"),
    ('wind.kind="gale"', "wind.kind: must be one of none, constant, dryden"),
    ("wind.length=[0, 1, 1]", "wind.length[0]: must be > 0"),
])
def test_bad_sensor_and_wind_values_exit_2_naming_the_key(override, message, capsys):
    line = one_error_line(capsys, ["simulate", "--scenario", "paper-nominal", "--controller",
                                   "pid", "--set", override])
    assert message in line, line


@numba.njit
def _normals(seed, stream, n):
    g = np.zeros(1, np.uint64)
    seed_generator(g, seed, stream)
    out = np.empty(n)
    for i in range(n):
        out[i] = normal(g)
    return out


def test_the_stage_generators_draw_standard_normals():
    """SplitMix64 + ziggurat (ftcanalysis.noise) against the standard normal: 10^6 draws, the
    Kolmogorov-Smirnov distance below its 1 % critical value 1.63 / sqrt(n), the mean and
    variance within 5 standard errors, and the tail frequencies P(|x| > a), a = 1 .. 4 (the
    ziggurat's wedges and its tail beyond 3.44), inside their exact binomial 99.9 % intervals
    (scipy.stats.binomtest)."""
    from scipy import stats

    n = 1_000_000
    x = _normals(7, 1, n)
    assert stats.kstest(x, "norm").statistic < 1.63 / np.sqrt(n)
    assert abs(x.mean()) < 5 / np.sqrt(n)
    assert abs(x.var() - 1) < 5 * np.sqrt(2 / n)
    for a in (1.0, 2.0, 3.0, 3.44, 4.0):
        k = int(np.sum(np.abs(x) > a))
        ci = stats.binomtest(k, n).proportion_ci(0.999)
        assert ci.low <= 2 * stats.norm.sf(a) <= ci.high, a


def test_each_stage_has_its_own_stream_and_no_global_state():
    """The same seed gives each stage (stream) its own sequence (uncorrelated), the same seed
    and stream the same sequence, whatever numba's global generator did in between."""
    a, b = _normals(11, STREAMS["sensors"], 100_000), _normals(11, STREAMS["wind"], 100_000)
    assert abs(np.corrcoef(a, b)[0, 1]) < 0.02

    @numba.njit
    def disturb():
        np.random.seed(3)
        return np.random.standard_normal()

    disturb()
    assert np.array_equal(_normals(11, STREAMS["sensors"], 1000), a[:1000])
    assert not np.array_equal(_normals(12, STREAMS["sensors"], 1000), a[:1000])
