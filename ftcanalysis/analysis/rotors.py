"""Can the vehicle still hover with its faulty rotors? (layer L6).

With the mixer ``U = M T`` (:func:`ftcanalysis.model.rotors.mixer`, invertible for both layouts)
hovering needs ``U = (m g, 0, 0, 0)``, whose only solution is ``T_i = m g / 4`` for every rotor:

* a rotor at effectiveness ``e`` must be commanded ``m g / (4 e)``, within its limit
  ``thrust_max`` (the margin is what is left);
* a rotor that stops (``off``, or ``loss`` with ``e = 0``) or is stuck at another thrust
  leaves three rotors for four equations: they can still give ``m g`` and zero roll and pitch
  moments, but then a yaw moment that nothing cancels, so the vehicle cannot hold its yaw
  (the standard result for a quadrotor that has lost a rotor).

Each fault is taken at its full extent (a ramp at its end, an intermittent fault while on).
"""

import numpy as np

from ..model.rotors import mixer

__all__ = ["hover_trim", "rotor_effectiveness", "channel_effectiveness"]


def rotor_effectiveness(scenario):
    """What each rotor delivers per unit command at the full extent of its faults (1 healthy,
    ``e`` for a loss, 0 stopped or stuck: a stuck rotor does not answer commands)."""
    e = np.ones(4)
    for f in scenario.faults.rotor:
        e[f.rotor - 1] *= f.effectiveness if f.kind == "loss" else 0.0
    return e


def channel_effectiveness(scenario):
    """Effective gain of each virtual input (thrust, roll, pitch, yaw) at the faults.

    The diagonal of ``M diag(e) M^-1`` (the rotors' effectiveness seen by each virtual input;
    its off-diagonal terms couple the channels) times the virtual-input fault's ``rho``; just
    ``rho`` without ``vehicle.rotors``.
    """
    rho = np.asarray(scenario.faults.rho, dtype=float)
    if scenario.vehicle.rotors.layout == "none":
        return rho
    M = mixer(scenario.vehicle.rotors)
    return rho * np.diag(M @ np.diag(rotor_effectiveness(scenario)) @ np.linalg.inv(M))


def hover_trim(scenario):
    """What the rotors need at hover with the scenario's rotor faults.

    Returns
    -------
    dict or None
        None without ``vehicle.rotors``. Otherwise ``hover_thrust`` (N, per rotor),
        ``commanded`` (N per rotor, None where the rotor cannot be commanded to it),
        ``margin`` (``thrust_max`` minus the command, N), ``feasible`` (every rotor within
        its limit and able to deliver), ``lost`` (rotors that cannot deliver their share,
        numbered 1-4) and, when rotors are lost, ``yaw_moment`` (N*m): the yaw moment left
        when the others give ``m g`` and zero roll and pitch moments (None when they cannot,
        or when they do not stay within the limits).
    """
    v = scenario.vehicle
    rotors = v.rotors
    if rotors.layout == "none":
        return None
    M = mixer(rotors)
    share = v.mass * v.g / 4.0
    state = {i: ("healthy", 1.0) for i in range(4)}
    for f in scenario.faults.rotor:
        i = f.rotor - 1
        if f.kind == "off" or (f.kind == "loss" and f.effectiveness == 0.0):
            state[i] = ("off", 0.0)
        elif f.kind == "stuck":
            state[i] = ("stuck", f.value)
        elif state[i][0] == "healthy" or state[i][0] == "loss":
            state[i] = ("loss", state[i][1] * f.effectiveness)
    commanded, lost = [], []
    for i in range(4):
        kind, x = state[i]
        if kind in ("healthy", "loss"):
            commanded.append(share / x)
        else:
            commanded.append(None)
            if not (kind == "stuck" and np.isclose(x, share, rtol=1e-9, atol=0.0)):
                lost.append(i + 1)
    margin = [None if c is None else rotors.thrust_max - c for c in commanded]
    out = {"hover_thrust": share, "commanded": commanded, "margin": margin,
           "feasible": not lost and all(m >= 0 for m in margin if m is not None),
           "lost": lost, "yaw_moment": None}
    if lost:
        # the others (held ones at their thrust) solve the thrust, roll and pitch rows
        free = [i for i in range(4) if i + 1 not in lost and state[i][0] != "stuck"]
        held = {i: state[i][1] for i in range(4) if state[i][0] in ("stuck", "off")}
        target = np.array([v.mass * v.g, 0.0, 0.0]) - sum(
            M[:3, i] * t for i, t in held.items())
        T = np.zeros(4)
        for i, t in held.items():
            T[i] = t
        if len(free) == 3:
            T[free] = np.linalg.solve(M[:3][:, free], target)
            gains = [state[i][1] for i in free]
            within = all(0.0 <= T[i] / g <= rotors.thrust_max for i, g in zip(free, gains))
            out["yaw_moment"] = float(M[3] @ T) if within else None
    return out
