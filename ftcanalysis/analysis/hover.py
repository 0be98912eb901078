"""The lumped disturbance a scenario imposes on each channel at hover (layer L6).

Each channel is ``q'' = f + b U + D``: ``D`` is what the controller's nominal model leaves out.
Holding hover against the faults ``u = rho U + alpha f`` and constant disturbances ``d_c``
needs, after the fault's onset:

* z: thrust ``U1 = m (g - d3c - f1/m) / rho1``, so ``D_z = g - U1 / m``;
* roll, pitch, yaw: ``U_i / I_i = -(f_i / I_i + d_c) / rho_i``, so
  ``D_i = (f_i / I_i + d_c) / rho_i``;
* x, y: the horizontal force scales with the thrust ratio ``kappa = (rho1 U1 + f1) / U1``, so
  ``D = d_c / kappa``.

Sinusoids and noise add an oscillating part whose amplitude scales with the same factor
(``1 / rho_i`` or ``1 / kappa``). Noise counts as three times its RMS. Rotor faults (with
``vehicle.rotors``) add the constant disturbance of their hover trim.
"""

import numpy as np

from ..model.state import CHANNEL_INDEX, CHANNELS

__all__ = ["hover_disturbance", "NOISE_PEAK_FACTOR"]

NOISE_PEAK_FACTOR = 3.0


def _rotor_disturbance(scenario):
    """The constant lumped disturbance of the rotor faults at hover (added to the others).

    Hover needs each rotor to deliver ``m g / 4``; a rotor at effectiveness ``e`` is commanded
    ``m g / (4 e)``, so the commanded virtual inputs are ``U = M T_cmd`` where the nominal model
    expects ``(m g, 0, 0, 0)``: ``D = b ((m g, 0, 0, 0) - U)`` (per unit mass or inertia). A
    rotor that cannot deliver its share makes the channels it cannot balance ``inf`` (yaw, for
    a stopped rotor; every attitude channel and z when even the others cannot hover).
    """
    from ..model.rotors import mixer
    from .rotors import hover_trim

    out = np.zeros(6)
    trim = hover_trim(scenario)
    if trim is None or not scenario.faults.rotor:
        return out
    v = scenario.vehicle
    if trim["lost"]:
        if trim["yaw_moment"] is None:
            out[2:] = np.inf
        else:
            out[5] = np.inf
        return out
    U = mixer(v.rotors) @ np.array(trim["commanded"], dtype=float)
    out[2] = (v.mass * v.g - U[0]) / v.mass
    out[3:] = -U[1:] / np.array([v.Ix, v.Iy, v.Iz])
    return out


def hover_disturbance(scenario):
    """Required lumped disturbance per channel at hover after the fault's onset.

    Parameters
    ----------
    scenario : Scenario

    Returns
    -------
    dict
        ``constant`` and ``amplitude`` (each a dict channel -> value, m/s^2 or rad/s^2; ``inf``
        where the actuator has no effectiveness left), ``sinusoids`` (channel -> list of
        ``(omega rad/s, amplitude)`` after scaling; noise as ``(band, 3 RMS)``).
    """
    v, f = scenario.vehicle, scenario.faults
    rho = np.asarray(f.rho, dtype=float)
    bias = f.bias_input(v) * np.asarray(f.active, dtype=float)
    d_const = np.zeros(6)
    waves = {c: [] for c in CHANNELS}
    for dist in scenario.scaled_disturbances:
        ch = CHANNEL_INDEX[dist.channel]
        if dist.kind in ("constant", "step"):
            d_const[ch] += dist.amplitude
        elif dist.kind == "noise":
            waves[dist.channel].append((dist.band, NOISE_PEAK_FACTOR * abs(dist.amplitude)))
        else:
            waves[dist.channel].append((dist.omega, abs(dist.amplitude)))
    scale = np.ones(6)
    const = np.zeros(6)
    with np.errstate(divide="ignore", invalid="ignore"):
        need = v.g - d_const[2] - bias[0] / v.mass          # thrust acceleration to deliver
        bu_z = need / rho[0] if rho[0] > 0 else np.inf
        const[2] = v.g - bu_z
        kappa = need / bu_z if np.isfinite(bu_z) and bu_z != 0 else 0.0
        for i in (0, 1):
            scale[i] = 1.0 / kappa if kappa > 0 else np.inf
            const[i] = d_const[i] * scale[i] if d_const[i] != 0 else 0.0
        inertia = (v.Ix, v.Iy, v.Iz)
        for j in range(3):
            ch = 3 + j
            scale[ch] = 1.0 / rho[1 + j] if rho[1 + j] > 0 else np.inf
            total = bias[1 + j] / inertia[j] + d_const[ch]
            const[ch] = total * scale[ch] if total != 0 else 0.0
    const += _rotor_disturbance(scenario)
    scale[2] = 1.0 / rho[0] if rho[0] > 0 else np.inf
    sinusoids = {c: [(w, a * scale[i]) for w, a in waves[c]] for i, c in enumerate(CHANNELS)}
    return {
        "constant": {c: float(const[i]) for i, c in enumerate(CHANNELS)},
        "amplitude": {c: float(sum(a for _, a in sinusoids[c])) for c in CHANNELS},
        "sinusoids": sinusoids,
    }
