"""The cascade shared by all controllers, one control instant of one run (layer L3).

1. Position loop (PID or SMC) gives virtual accelerations ``U_x, U_y, U_z`` (``U_z`` with ``g``).
2. Allocation gives thrust ``U1`` and raw desired roll / pitch.
3. The command filter gives the attitude references and their first two derivatives.
4. Attitude loop (PID or SMC) gives the moments ``U2..U4``.
5. NDO-SMC only: the observer of every channel is advanced one step.

Controller state (``cs``, shape ``(N_CSTATE,)``, zero at the start of a run) and outputs
(``out``, shape ``(N_COUT,)``) are laid out by the constants below.
"""

import numpy as np

from .._jit import njit
from ..model.dynamics import drift
from ..observers import ndo_update
from . import (
    G_CODE,
    G_FILTER,
    G_OBS_ATT,
    G_OBS_POS,
    G_PID_ATT,
    G_PID_POS,
    G_SIGMA,
    G_SMC_ATT,
    G_SMC_POS,
    G_SWITCH,
)
from .allocation import allocate, filter_output, filter_update
from .pid import pid_law
from .smc import attitude_law, position_law

__all__ = ["control_step", "N_CSTATE", "N_COUT", "OUT_U", "OUT_BU", "OUT_CMD", "OUT_S",
           "OUT_DHAT", "N_WORK", "PID", "SMC", "NDO_SMC"]

PID, SMC, NDO_SMC = 0, 1, 2

# controller state
CS_FILTER = 0   # roll_f, roll_f', pitch_f, pitch_f'
CS_XHAT = 4     # observer rate estimates, 6 channels
CS_DHAT = 10    # observer disturbance estimates, 6 channels
CS_INT = 16     # PID integrators, 6 channels
CS_INIT = 22
N_CSTATE = 23

# outputs
OUT_U = 0       # U1..U4 commanded (N, N*m)
OUT_BU = 4      # b U per channel: virtual accelerations and U_i / I_i (m/s^2, rad/s^2)
OUT_CMD = 10    # attitude references roll, pitch, yaw (rad)
OUT_S = 13      # sliding variables (NaN for PID)
OUT_DHAT = 19   # observer estimates (NaN without observer)
N_COUT = 25
N_WORK = 15


@njit
def control_step(x, ref, cs, g, veh, dt, out, work):
    """Compute the commands at one control instant and advance the controller state by ``dt``.

    Parameters
    ----------
    x : ndarray, shape (12,)
        Measured plant state.
    ref : ndarray, shape (12,)
        Reference from :func:`ftcanalysis.trajectory.reference`.
    cs : ndarray, shape (N_CSTATE,)
        Controller state, updated in place.
    g : ndarray, shape (N_GAINS,)
        Gains from :func:`ftcanalysis.controllers.pack_gains`.
    veh : ndarray, shape (11,)
        ``VehicleParams.pack()``.
    dt : float
        Control period (s).
    out : ndarray, shape (N_COUT,)
        Output, see the ``OUT_*`` offsets.
    work : ndarray, shape (N_WORK,)
        Scratch space; on return ``work[:6]`` holds the drift ``f`` of every channel.
    """
    code = int(g[G_CODE])
    kind = int(g[G_SWITCH])
    f = work[:6]
    drift(x, veh, f)
    if cs[CS_INIT] == 0.0:
        for i in range(6):
            cs[CS_XHAT + i] = x[6 + i]
    use_obs = code == NDO_SMC

    # 1. position loop
    for i in range(3):
        e = ref[i] - x[i]
        edot = ref[3 + i] - x[6 + i]
        if code == PID:
            p = G_PID_POS
            bu, cs[CS_INT + i] = pid_law(e, edot, ref[6 + i], cs[CS_INT + i],
                                         g[p], g[p + 1], g[p + 2], g[p + 3], dt)
            if i == 2:
                bu += veh[1]
            s = np.nan
        else:
            p = G_SMC_POS
            dhat = cs[CS_DHAT + i] if use_obs else 0.0
            bu, s = position_law(e, edot, ref[6 + i], f[i], dhat,
                                 g[p], g[p + 1], g[p + 2], kind, g[p + 3])
        out[OUT_BU + i] = bu
        out[OUT_S + i] = s

    # 2. allocation
    thrust, roll_raw, pitch_raw = allocate(out[OUT_BU], out[OUT_BU + 1], out[OUT_BU + 2],
                                           x[5], veh[0])
    out[OUT_U] = thrust

    # 3. command filter (started at the first command, at rest)
    if cs[CS_INIT] == 0.0:
        cs[CS_FILTER], cs[CS_FILTER + 1] = roll_raw, 0.0
        cs[CS_FILTER + 2], cs[CS_FILTER + 3] = pitch_raw, 0.0
        cs[CS_INIT] = 1.0
    omega, zeta = g[G_FILTER], g[G_FILTER + 1]
    att = work[6:15]   # reference, rate, acceleration of roll, pitch, yaw
    for j in range(2):
        raw = roll_raw if j == 0 else pitch_raw
        value, rate = cs[CS_FILTER + 2 * j], cs[CS_FILTER + 2 * j + 1]
        acc = filter_output(raw, value, rate, omega, zeta)
        att[3 * j], att[3 * j + 1], att[3 * j + 2] = value, rate, acc
        cs[CS_FILTER + 2 * j], cs[CS_FILTER + 2 * j + 1] = filter_update(value, rate, acc, dt)
    att[6], att[7], att[8] = ref[9], ref[10], ref[11]

    # 4. attitude loop
    for j in range(3):
        ch = 3 + j
        e = att[3 * j] - x[ch]
        edot = att[3 * j + 1] - x[6 + ch]
        if code == PID:
            p = G_PID_ATT
            bu, cs[CS_INT + ch] = pid_law(e, edot, att[3 * j + 2], cs[CS_INT + ch],
                                          g[p], g[p + 1], g[p + 2], g[p + 3], dt)
            s = np.nan
        else:
            p = G_SMC_ATT
            dhat = cs[CS_DHAT + ch] if use_obs else 0.0
            bu, s = attitude_law(e, edot, att[3 * j + 2], f[ch], dhat, g[p], g[p + 1],
                                 g[p + 2], g[p + 3], g[p + 4], kind, g[p + 5])
        out[OUT_BU + ch] = bu
        out[OUT_U + 1 + j] = bu * veh[2 + j]
        out[OUT_CMD + j] = att[3 * j]
        out[OUT_S + ch] = s

    # 5. observer
    for i in range(6):
        if use_obs:
            out[OUT_DHAT + i] = cs[CS_DHAT + i]
            p = G_OBS_POS if i < 3 else G_OBS_ATT
            cs[CS_XHAT + i], cs[CS_DHAT + i] = ndo_update(
                x[6 + i], cs[CS_XHAT + i], cs[CS_DHAT + i], f[i], out[OUT_BU + i],
                g[p], g[p + 1], g[p + 2], g[p + 3], g[p + 4], g[G_SIGMA], dt)
        else:
            out[OUT_DHAT + i] = np.nan
