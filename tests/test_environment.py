"""Sensors (noise, bias, delay) and wind (Dryden turbulence) against their closed forms."""

import numba
import numpy as np
import pytest

from ftcanalysis.cli import main
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import simulate
from ftcanalysis.wind import WIND_STATE, WindSpec, dryden_psd, start_wind, wind_step


_N_Z = WIND_STATE.size


@numba.njit
def _gusts(wp, dt, n):
    z, W = np.zeros(_N_Z), np.zeros(3)
    start_wind(wp, z)
    out = np.empty((n, 3))
    for k in range(n):
        wind_step(wp, z, dt, k == 0, W)
        out[k] = W
    return out


def test_dryden_gusts_have_the_closed_form_spectrum_and_variance():
    """16000 s of gusts (L = 10 m, V = 5 m/s: a 2 s time constant) sampled at 100 Hz: the
    variance of each component within 20 % of sigma^2, and the Welch spectrum, averaged in five
    bands per decade from 0.1 to 1 rad/s (around the corner V / L = 0.5 rad/s), within 20 % of
    the Dryden forms ``sigma^2 (2 L / (pi V)) / (1 + (L w / V)^2)`` (u) and
    ``sigma^2 (L / (pi V)) (1 + 3 (L w / V)^2) / (1 + (L w / V)^2)^2`` (v, w)."""
    from scipy.signal import welch

    sigma, L, V, dt = (1.5, 1.0, 0.5), 10.0, 5.0, 0.01
    spec = WindSpec(kind="dryden", mean=(0.0, 0.0, 0.0), sigma=sigma, length=(L, L, L),
                    airspeed=V)
    g = _gusts(spec.pack(7), dt, 1_600_000)
    edges = np.logspace(-1, 0, 6)
    for j, axis in enumerate("uvw"):
        assert np.var(g[:, j]) == pytest.approx(sigma[j] ** 2, rel=0.2), axis
        f, S = welch(g[:, j], fs=1 / dt, nperseg=2 ** 14)
        omega, phi = 2 * np.pi * f, S / (2 * np.pi)        # one-sided, per rad/s
        for lo, hi in zip(edges[:-1], edges[1:]):
            band = (omega >= lo) & (omega < hi)
            want = np.mean(dryden_psd(axis, omega[band], sigma[j], L, V))
            assert np.mean(phi[band]) == pytest.approx(want, rel=0.2), (axis, lo)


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
    assert main(["simulate", "--scenario", "paper-nominal", "--controller", "pid", "--set",
                 override]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
