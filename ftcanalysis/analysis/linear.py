"""Linear analysis of the loops and observers at hover, with python-control (layer L6).

1. The plant is a python-control ``nlsys`` on the numeric right-hand side, linearised at hover
   with ``linearize``; the channels decouple there. x and y are driven through the cascade: the
   virtual acceleration ``U_x`` becomes ``theta_d = U_x / g`` (allocation, small angles), the
   command filter ``F(s) = omega^2 / (s^2 + 2 zeta omega s + omega^2)`` and an attitude loop
   that tracks the filtered command exactly (both attitude laws have full reference
   feed-forward); z and the attitude channels are driven directly. Each channel is
   ``q'' = -a q' + rho U + d`` (in acceleration units) with the drag ``a`` read from ``linearize``.
2. Controllers in regulation form (zero reference). The sliding-mode laws enter through their
   linear part, the switching terms **dropped**: position ``U = a q' - (c + eta) q' - c eta q``
   (a PD law, ``Kp = c eta``, ``Kd = c + eta``; error poles ``-c`` and ``-eta``); attitude
   ``U = a q' - c q'`` (the double-power terms have zero slope at ``s = 0`` for ``alpha > 1`` and an
   unbounded one for ``beta < 1``, so the linear part has no restoring term in the angle: a pole
   at 0 that only the switching terms move). NDO-SMC adds the linearised observer
   (``Dhat/D = R a1 w1 / (s^2 + R a2 w2 s + R a1 w1)`` for the stable sign), fed with the
   commanded ``U``. PID: ``U = -kp q - kd q' - ki int q`` (anti-windup clamp inactive).
3. The loop is broken at the plant input, ``L = -K P``: gain margins (upper and lower), phase
   margin, crossovers, delay margin, closed-loop bandwidth (of ``L / (1 + L)``), peak sensitivity
   and the balanced disk margin (python-control's, its frequency loop batched:
   :func:`disk_margins`), of the healthy loop and of the loop at the scenario's faults
   (``at_faults``: ``rho L`` with the effectiveness ``rho`` of the channel's actuator, see
   :data:`ACTUATOR`; the biases do not enter a linear margin). ``rho_min`` is the smallest
   actuator effectiveness that keeps the linear closed loop stable (eigenvalues; it equals the
   lower gain margin), and
   ``rho_min_with_bias`` the smallest at which, in addition, the constant lumped disturbance the
   scenario's bias and disturbances impose at hover stays within what the controller can supply
   (PID: ``i_limit``; NDO-SMC: the observer's reachable range in the run's duration; SMC:
   position unlimited, attitude until its ultimate error bound reaches the tilt limit).
"""

import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from ..controllers import controller_names, get_controller
from ..model.dynamics import channel_drag
from ..model.state import CHANNELS, INPUT_NAMES, N_STATES, STATE, STATE_NAMES
from ..observers import sign_coefficient
from .hover import hover_disturbance
from .numeric import NUMERIC_ERRORS, not_computable
from .rotors import channel_effectiveness

__all__ = ["hover_plant", "linearize_hover", "channel_plant", "controller", "loop",
           "closed_loop", "loop_margins", "disk_margins", "observer_tf", "bode", "linear_analysis",
           "LinearAnalysis",
           "SWITCHING_TREATMENT", "ACTUATOR", "cascade_rho_min", "DRIVING_ANGLE", "MARGIN_KEYS",
           "NO_LINEAR_MODEL"]

#: What ``ftc linear`` and the report show for a controller without a ``linearize`` hook.
NO_LINEAR_MODEL = "no linear model"

#: Which actuator's effectiveness ``rho_i`` acts on each channel (thrust for x, y and z).
ACTUATOR = {"x": 0, "y": 0, "z": 0, "roll": 1, "pitch": 2, "yaw": 3}

SWITCHING_TREATMENT = (
    "dropped: position SMC enters as its PD part (c + eta) e' + c eta e, attitude SMC as c e' "
    "(no restoring term: a closed-loop pole at 0 that only the switching terms move)")

_STABLE_TOL = 1e-9
_OMEGA = np.logspace(-3, 3, 1200)


def _ct():
    import control as ct

    return ct


def hover_plant(vehicle):
    """The paper's model as a python-control ``nlsys``: inputs u1..u4, d1..d6; full state out."""
    from ..model.dynamics import rhs

    ct = _ct()

    def update(t, x, u, params):
        return rhs(x[None, :], u[None, :4], u[None, 4:], vehicle)[0]

    return ct.nlsys(update, None, states=list(STATE_NAMES), inputs=list(INPUT_NAMES)
                    + [f"d{i}" for i in range(1, 7)], outputs=list(STATE_NAMES),
                    name="quadcopter")


def linearize_hover(vehicle):
    """``StateSpace`` of the model linearised at hover (u1 = m g, level, at rest).

    Named ``hover``, with the plant's signal names: inputs u1..u4, d1..d6; states and outputs
    x .. yaw_rate.
    """
    ueq = np.zeros(10)
    ueq[0] = vehicle.mass * vehicle.g
    with warnings.catch_warnings():
        # finite differences of an extreme vehicle overflow; the loops then say so
        warnings.simplefilter("ignore", RuntimeWarning)
        return _ct().linearize(hover_plant(vehicle), np.zeros(N_STATES), ueq, copy_names=True,
                               name="hover")


def channel_plant(lin, ch, command_filter, vehicle):
    """Plant of one channel: inputs ``u`` (b U, acceleration units) and ``d``; outputs q, q'.

    Parameters
    ----------
    lin : StateSpace
        From :func:`linearize_hover`.
    ch : str
        Channel name.
    command_filter : CommandFilter
    vehicle : VehicleParams
    """
    ct = _ct()
    i = CHANNELS.index(ch)
    A, B = np.asarray(lin.A), np.asarray(lin.B)
    rate = STATE[f"v{ch}"] if ch in ("x", "y", "z") else STATE[f"{ch}_rate"]
    drag = -A[rate, rate]
    if ch in ("x", "y"):
        # acceleration per rad of the driving angle (pitch for x, roll for y) from linearize;
        # the allocation's small-angle command is U / (that gain), so the cascade is unity
        w, z = command_filter.omega, command_filter.zeta
        Ap = np.array([[0, 1, 0, 0], [0, -drag, 1, 0], [0, 0, 0, 1], [0, 0, -w * w, -2 * z * w]])
        Bp = np.array([[0, 0], [0, 1], [0, 0], [w * w, 0]])
        Cp = np.array([[1, 0, 0, 0], [0, 1, 0, 0]])
    else:
        # the input that drives the channel: thrust for z, the channel's moment otherwise
        u = "u1" if ch == "z" else f"u{i - 1}"
        inertia = {"z": vehicle.mass, "roll": vehicle.Ix, "pitch": vehicle.Iy,
                   "yaw": vehicle.Iz}[ch]
        gain = B[rate, INPUT_NAMES.index(u)] * inertia
        Ap = np.array([[0, 1], [0, -drag]])
        Bp = np.array([[0, 0], [gain, 1]])
        Cp = np.eye(2)
    return ct.ss(Ap, Bp, Cp, np.zeros((2, 2)), inputs=["u", "d"], outputs=["q", "v"],
                 name=f"plant_{ch}")


def _ss(law, inputs, output, name):
    """python-control ``StateSpace`` of a component's :class:`LinearLaw`."""
    ct = _ct()
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in law[:4])
    n = A.shape[0] if A.size else 0
    A = A.reshape(n, n)
    B = B.reshape(n, len(inputs))
    C = C.reshape(1, n)
    states = list(law.states) if law.states and len(law.states) == n else n
    return ct.ss(A, B, C, D.reshape(1, len(inputs)), inputs=inputs, outputs=[output],
                 states=states, name=name)


def controller(ch, name, scenario):
    """Linear controller of one channel: inputs q, q'; output U (acceleration units).

    The controller component's ``linearize`` hook gives the law; None when it has none (the
    analysis then reports :data:`NO_LINEAR_MODEL` for it).
    """
    cls = get_controller(name)
    law = cls.linearize(scenario, ch) if cls.linearize is not None else None
    if law is None:
        return None
    return _ss(law, ["q", "v"], "U", f"{name.replace('-', '_')}_{ch}")


def loop(plant, ctrl, name="loop"):
    """Loop transfer function broken at the plant input, ``L = -K P_u`` (SISO ``StateSpace``,
    input ``u``, output ``L``)."""
    ct = _ct()
    KP = ct.interconnect([plant, ctrl], inputs=["u"], outputs=["U"], check_unused=False)
    L = -KP
    return ct.ss(L.A, L.B, L.C, L.D, inputs=["u"], outputs=["L"], name=name)


def closed_loop(plant, ctrl, rho=1.0, name="closed_loop"):
    """Closed loop with actuator effectiveness ``rho``: input d, outputs q and the error e = -q."""
    ct = _ct()
    act = ct.ss([], np.zeros((0, 1)), np.zeros((1, 0)), [[rho]], inputs=["U"], outputs=["u"],
                name="actuator")
    neg = ct.ss([], np.zeros((0, 1)), np.zeros((1, 0)), [[-1.0]], inputs=["q"], outputs=["e"],
                name="error")
    return ct.interconnect([plant, ctrl, act, neg], inputs=["d"], outputs=["q", "e"],
                           check_unused=False, name=name)


def _rho_min(plant, ctrl):
    """Smallest rho in (0, 1] above which the closed loop is stable (eigenvalues, bisection).

    The closed-loop matrix is affine in rho (the plant has no feed-through), so it is built
    twice with python-control and interpolated.
    """
    return _rho_min_affine(np.asarray(closed_loop(plant, ctrl, 0.0).A),
                           np.asarray(closed_loop(plant, ctrl, 1.0).A))


def _rho_min_affine(a0, a1):
    def stable(rho):
        """Whether the closed loop at each rho of an array is stable (one LAPACK call per
        matrix, as for a single one: stacked, the same eigenvalues to the bit)."""
        a = a0 + np.multiply.outer(rho, a1 - a0)
        return np.max(np.linalg.eigvals(a).real, axis=-1) < _STABLE_TOL

    if not stable(1.0):
        return np.inf
    grid = np.linspace(1.0, 1e-4, 400)
    unstable = grid[~stable(grid)]
    if unstable.size == 0:
        return 0.0
    lo, hi = unstable[0], unstable[0] + (grid[0] - grid[1])
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if not stable(mid) else (lo, mid)
    return float(hi)


#: The attitude channel through which each horizontal channel is driven.
DRIVING_ANGLE = {"x": "pitch", "y": "roll"}


def _attitude_tracker(att, name, scenario):
    """Attitude law with its reference feed-forward: inputs r, r', r'', q, q'; output U."""
    cls = get_controller(name)
    law = cls.linear_tracker(scenario, att) if cls.linear_tracker is not None else None
    if law is None:
        return None
    return _ss(law, ["r", "rd", "rdd", "aq", "av"], "Ua", f"{name.replace('-', '_')}_{att}")


def cascade_rho_min(ch, name, scenario, cache=None):
    """Smallest effectiveness of the attitude actuator that keeps a horizontal cascade stable.

    The x (y) loop drives the pitch (roll) loop through the allocation and the command filter;
    here the attitude loop is not ideal but the channel's own linear attitude law with its
    feed-forward, behind an actuator of effectiveness rho. Angles are scaled by g so that the
    whole cascade is in acceleration units. ``cache``: as in :func:`linear_analysis`.
    """
    ct = _ct()
    att = DRIVING_ANGLE[ch]
    K = controller(ch, name, scenario)
    tracker = _attitude_tracker(att, name, scenario)
    if K is None or tracker is None:
        return None
    pos_ctrl = ct.ss(K.A, K.B, K.C, K.D, inputs=["xq", "xv"], outputs=["U"], name="pos")
    w, z = scenario.command_filter.omega, scenario.command_filter.zeta
    filt = ct.ss([[0, 1], [-w * w, -2 * z * w]], [[0], [w * w]],
                 [[1, 0], [0, 1], [-w * w, -2 * z * w]], [[0], [0], [w * w]],
                 inputs=["U"], outputs=["r", "rd", "rdd"], name="filter")
    a_att, a_pos = channel_drag(att, scenario.vehicle), channel_drag(ch, scenario.vehicle)
    key = ("cascade", w, z, a_att, a_pos) + _systems_key(K, tracker)
    if cache is not None and key in cache:
        return cache[key]
    att_plant = ct.ss([[0, 1], [0, -a_att]], [[0], [1]], np.eye(2), np.zeros((2, 1)),
                      inputs=["ua"], outputs=["aq", "av"], name="attitude")
    pos_plant = ct.ss([[0, 1], [0, -a_pos]], [[0, 0], [1, 1]], np.eye(2), np.zeros((2, 2)),
                      inputs=["aq", "d"], outputs=["xq", "xv"], name="position")

    def closed(rho):
        act = ct.ss([], np.zeros((0, 1)), np.zeros((1, 0)), [[rho]], inputs=["Ua"],
                    outputs=["ua"], name="actuator")
        return np.asarray(ct.interconnect([pos_ctrl, filt, tracker, act, att_plant, pos_plant],
                                          inputs=["d"], outputs=["xq"],
                                          check_unused=False).A)

    rho_min = _rho_min_affine(closed(0.0), closed(1.0))
    if cache is not None:
        cache[key] = rho_min
    return rho_min


def loop_margins(L, plant=None, ctrl=None):
    """Margins of a loop (dict of floats; ``inf`` / ``nan`` where one does not exist).

    ``rho_min`` is included when ``plant`` and ``ctrl`` are given.

    ``gain_margin`` is the smallest gain margin above 1 (``inf`` when the loop tolerates any
    gain increase) and ``gain_margin_lower`` the largest one below 1 (0 when any decrease is
    tolerated). python-control's ``margin`` / ``stability_margins`` return one of them, the one
    nearest to 1 on a log scale (for most loops here the lower one); ``rho_min`` equals
    ``gain_margin_lower``.
    """
    import contextlib
    import io

    ct = _ct()
    if not all(np.all(np.isfinite(np.asarray(m))) for m in (L.A, L.B, L.C, L.D)):
        raise ValueError("the loop has non-finite coefficients")
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        # python-control compares NaN phases while it looks for crossings of marginal loops,
        # and prints some conversion errors: neither may reach the user's stdout
        warnings.simplefilter("ignore", RuntimeWarning)
        gm, pm, _, wpc, wgc, _ = ct.stability_margins(L, returnall=True)
    gm, pm, wpc, wgc = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (gm, pm, wpc, wgc))
    upper = [g for g in gm if g > 1]
    lower = [g for g in gm if 0 < g < 1]
    pm_min = float(np.min(pm)) if pm.size else np.inf
    w_pm = float(wgc[np.argmin(pm)]) if pm.size else np.nan
    # the sliding-mode loops hide a pole-zero pair at s = 0: work on the minimal form
    Lt = ct.ss2tf(L).minreal()
    T = ct.feedback(Lt, 1, sign=-1)
    dc = float(np.abs(T.dcgain()))
    bandwidth = float(ct.bandwidth(T)) if np.isfinite(dc) and dc > 0 else np.nan
    resp = Lt(1j * _OMEGA)
    peak = float(np.max(np.abs(1.0 / (1.0 + resp))))
    try:
        dm, dgm, dpm = disk_margins(L, _OMEGA)
        disk = {"disk_margin": float(dm), "disk_gain_margin": float(dgm),
                "disk_phase_margin_deg": float(dpm)}
    except Exception as exc:  # python-control raises on some marginal loops   # noqa: BLE001
        disk = {"disk_margin": None, "disk_margin_error": str(exc)[:120]}
    return {
        "gain_margin": float(min(upper)) if upper else np.inf,
        "gain_margin_lower": float(max(lower)) if lower else 0.0,
        "phase_margin_deg": pm_min,
        "crossover_rad_s": w_pm,
        "phase_crossover_rad_s": [float(w) for w in wpc if np.isfinite(w)],
        "delay_margin_s": float(np.deg2rad(pm_min) / w_pm) if w_pm > 0 else np.inf,
        "bandwidth_rad_s": bandwidth,
        "peak_sensitivity": peak,
        **({"rho_min": _rho_min(plant, ctrl)} if plant is not None else {}),
        **disk,
    }


def disk_margins(L, omega):
    """Balanced disk margins of a SISO loop on the grid ``omega`` (rad/s): python-control's
    ``disk_margins(L, omega)`` (skew 0), its frequency loop written as one batched solve.

    ``alpha = 1 / max |S - 1/2|`` with ``S = 1 / (1 + L(jw))``, ``L(jw) = C (jwI - A)^-1 B + D``;
    gain margin ``20 log10((1 + alpha/2) / (1 - alpha/2))`` dB (``inf`` for ``alpha >= 2``) and
    phase margin ``2 atan(alpha / 2)`` (deg), the closed forms of python-control's real-axis
    intercepts of the disk at skew 0 (Seiler, Packard and Gahinet 2020). A loop singular or
    not finite on the grid goes to python-control itself. ``tests/test_linear.py`` compares
    the two on every loop of three built-in scenarios, healthy and at their faults.

    Returns
    -------
    tuple of float
        ``(alpha, gain margin dB, phase margin deg)``.
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (L.A, L.B, L.C, L.D))
    if A.shape[0] and B.shape[1] == C.shape[0] == 1:
        s = 1j * np.asarray(omega, dtype=float)[:, None, None]
        try:
            x = np.linalg.solve(s * np.eye(A.shape[0]) - A, np.broadcast_to(B, s.shape[:1]
                                                                           + B.shape))
        except np.linalg.LinAlgError:
            x = None
        if x is not None:
            resp = (C @ x)[:, 0, 0] + D[0, 0]
            with np.errstate(divide="ignore", invalid="ignore"):
                peak = np.abs(1.0 / (1.0 + resp) - 0.5)
            if np.all(np.isfinite(peak)) and peak.size:
                alpha = 1.0 / float(np.max(peak))
                half = alpha / 2
                gain = float(20 * np.log10((1 + half) / (1 - half))) if alpha < 2 else np.inf
                return alpha, gain, float(np.degrees(2 * np.arctan(half)))
    return _ct().disk_margins(L, omega)


#: Margins given both for the healthy loop and at the scenario's faults.
MARGIN_KEYS = ("gain_margin", "gain_margin_lower", "phase_margin_deg", "crossover_rad_s",
               "delay_margin_s", "bandwidth_rad_s", "peak_sensitivity", "disk_margin")


def observer_tf(gains, sign="stable", name="observer"):
    """``Dhat / D`` of the linearised observer, a python-control ``TransferFunction`` (input
    ``D``, output ``Dhat``)."""
    k = gains.R * gains.a1 * gains.w1
    return _ct().tf([k], [1.0, -sign_coefficient(sign) * gains.R * gains.a2 * gains.w2, k],
                    inputs="D", outputs="Dhat", name=name)


def bode(system, omega):
    """Magnitude (dB) and phase (deg, unwrapped) of a SISO system on ``omega`` (rad/s)."""
    resp = _ct().frequency_response(system, omega)
    mag = np.asarray(resp.magnitude).reshape(-1)
    phase = np.degrees(np.unwrap(np.asarray(resp.phase).reshape(-1)))
    # shift by whole turns so that the phase at the gain crossover (or at the highest frequency)
    # lies in (-360, 0], where margins are read
    cross = np.nonzero(np.diff(np.sign(mag - 1.0)))[0]
    ref = phase[cross[-1]] if cross.size else phase[-1]
    phase = phase - 360.0 * np.ceil(ref / 360.0)
    return 20 * np.log10(np.maximum(mag, 1e-300)), phase


def _capacity(ch, name, scenario):
    """Largest constant lumped disturbance (|D|) the controller can supply at hover, or None."""
    cls = get_controller(name)
    return None if cls.capacity is None else cls.capacity(scenario, ch)


def _rho_min_with_bias(ch, name, scenario, rho_min):
    capacity = _capacity(ch, name, scenario)
    if capacity is None:
        return None
    idx = ACTUATOR[ch]

    def fits(rho):
        faults = scenario.faults
        values = list(faults.rho)
        values[idx] = rho
        s = replace(scenario, faults=replace(faults, rho=tuple(values)))
        return abs(hover_disturbance(s)["constant"][ch]) <= capacity

    lo = max(rho_min, 1e-6)
    if not np.isfinite(lo) or not fits(1.0):
        return np.inf
    if fits(lo):
        return float(rho_min)
    hi = 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if not fits(mid) else (lo, mid)
    return hi


def _observer_text(gains, sign):
    """``Dhat / D`` as text with the signs written as signs, e.g. ``20 / (s² + 20 s + 20)``."""
    k = gains.R * gains.a1 * gains.w1
    c = -sign_coefficient(sign) * gains.R * gains.a2 * gains.w2
    return f"{k:g} / (s² {'−' if c < 0 else '+'} {abs(c):g} s + {k:g})"


def _frequencies(scenario, channels):
    return sorted({float(d.omega) for d in scenario.disturbances
                   if d.channel in channels and d.kind in ("sine", "cosine") and d.omega > 0})


@dataclass
class LinearAnalysis:
    """python-control objects and numbers of :func:`linear_analysis`.

    Attributes
    ----------
    linearization : StateSpace
        The full model at hover (12 states; inputs u1..u4, d1..d6).
    plants, controllers, loops, closed_loops : dict
        ``[channel]`` / ``[channel][controller]`` python-control systems.
    faulty_loops : dict
        ``[channel][controller]``: the loop at the scenario's faults, ``rho L`` (named
        ``loop_<channel>_<controller>_at_faults``).
    observers : dict
        ``"position"`` / ``"attitude"`` -> ``TransferFunction`` ``Dhat / D``.
    numbers : dict
        The JSON document of ``ftc linear``.
    """

    linearization: object
    plants: dict = field(default_factory=dict)
    controllers: dict = field(default_factory=dict)
    loops: dict = field(default_factory=dict)
    closed_loops: dict = field(default_factory=dict)
    faulty_loops: dict = field(default_factory=dict)
    observers: dict = field(default_factory=dict)
    numbers: dict = field(default_factory=dict)

    def _repr_html_(self):
        from .cached import linear_html

        return (linear_html(self.numbers) + f"<p>{self.numbers['scenario']}: python-control "
                "systems in <code>.loops</code>, <code>.closed_loops</code>, "
                "<code>.observers</code>.</p>")


def _content(*matrices):
    """A dictionary key of matrices' numbers (shapes and bytes)."""
    return tuple((np.shape(m), np.asarray(m, dtype=float).tobytes()) for m in matrices)


def _systems_key(*systems):
    """A dictionary key of state-space systems' numbers (A, B, C, D; not their names)."""
    return _content(*(m for sys_ in systems for m in (sys_.A, sys_.B, sys_.C, sys_.D)))


def _margins(cache, L, plant=None, ctrl=None):
    """:func:`loop_margins`, looked up in ``cache`` (a dict, or None) by the systems' numbers."""
    if cache is None:
        return loop_margins(L, plant, ctrl)
    key = _systems_key(L) if plant is None else _systems_key(L, plant, ctrl)
    if key not in cache:
        cache[key] = loop_margins(L, plant, ctrl)
    return dict(cache[key])


def _loop_systems(cache, plant, ctrl, label):
    """``(loop, closed_loop)`` of ``plant`` and ``ctrl`` named after ``label``, looked up in
    ``cache`` (a dict, or None) by the label and the systems' numbers: scenarios that share a
    loop (the paper's five share most) share these python-control systems, each interconnection
    made once (python-control linearises every interconnection numerically)."""
    def make():
        return (loop(plant, ctrl, name=f"loop_{label}"),
                closed_loop(plant, ctrl, name=f"closed_loop_{label}"))

    if cache is None:
        return make()
    key = ("loop systems", label) + _systems_key(plant, ctrl)
    if key not in cache:
        cache[key] = make()
    return cache[key]


def _loop_document(out, ch, name, plant, scenario, freqs, amps, cache=None):
    """The ``ftc linear`` entry of one loop; fills ``out``'s python-control systems."""
    K = controller(ch, name, scenario)
    if K is None:
        return {"linear_model": False, "note": NO_LINEAR_MODEL}
    rho = float(channel_effectiveness(scenario)[ACTUATOR[ch]])
    label = name.replace("-", "_")
    L, cl = _loop_systems(cache, plant, K, f"{ch}_{label}")
    out.controllers[ch][name], out.loops[ch][name] = K, L
    out.closed_loops[ch][name] = cl
    doc = {"linear_model": True, **_margins(cache, L, plant, K)}
    Lf = _ct().ss(L.A, L.B, rho * L.C, rho * L.D, inputs=["u"], outputs=["L"],
                  name=f"loop_{ch}_{label}_at_faults") if rho != 1.0 else L
    out.faulty_loops[ch][name] = Lf
    faulty = _margins(cache, Lf) if rho != 1.0 else doc
    doc["at_faults"] = {"rho": rho, **{k: faulty.get(k) for k in MARGIN_KEYS}}
    doc["rho_min_with_bias"] = _rho_min_with_bias(ch, name, scenario, doc["rho_min"])
    if ch in DRIVING_ANGLE:
        doc["rho_min_attitude"] = cascade_rho_min(ch, name, scenario, cache)
    e_of_d = cl[1, 0]
    gains = {w: float(np.abs(e_of_d(1j * w))) for w in freqs}
    doc["disturbance_gain"] = {f"{w:g}": g for w, g in gains.items()}
    doc["predicted_error_amplitude"] = {f"{w:g}": gains[w] * amps[w] for w in freqs}
    return doc


def fault_margins(scenario, name, cache=None):
    """Gain and phase margins of controller ``name``'s loops at the scenario's faults.

    The lean part of :func:`linear_analysis` that a tuner evaluates for every candidate: for each
    channel, the loop ``rho L`` (``rho`` the effectiveness of the channel's actuator) and its
    ``gain_margin`` (smallest above 1, ``inf`` if none) and ``phase_margin_deg``.

    Parameters
    ----------
    scenario : Scenario
    name : str
    cache : dict, optional
        Margins already computed, keyed by everything a loop depends on (the channel, ``rho``,
        the vehicle, the command filter and the controller's linear law): a tuner whose free
        keys leave a loop unchanged computes it once.

    Returns
    -------
    dict
        ``{channel: {"gain_margin": float, "phase_margin_deg": float}}``; a channel without a
        linear model is absent, and one whose numbers break has ``"note"`` instead.
    """
    import contextlib
    import io

    ct = _ct()
    cls = get_controller(name)
    rhos = channel_effectiveness(scenario)
    lin = None
    out = {}
    for ch in CHANNELS:
        try:
            with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
                warnings.simplefilter("ignore", RuntimeWarning)
                law = cls.linearize(scenario, ch) if cls.linearize is not None else None
                if law is None:
                    continue
                rho = float(rhos[ACTUATOR[ch]])
                key = (ch, rho, repr(scenario.vehicle), repr(scenario.command_filter),
                       *_content(*law[:4]))
                if cache is not None and key in cache:
                    out[ch] = cache[key]
                    continue
                lin = lin or linearize_hover(scenario.vehicle)
                plant = channel_plant(lin, ch, scenario.command_filter, scenario.vehicle)
                L = loop(plant, _ss(law, ["q", "v"], "U", f"{name.replace('-', '_')}_{ch}"))
                if not all(np.all(np.isfinite(np.asarray(m))) for m in (L.A, L.B, L.C, L.D)):
                    raise ValueError("the loop has non-finite coefficients")
                gm, pm, *_ = ct.stability_margins(
                    ct.ss(L.A, L.B, rho * L.C, rho * L.D), returnall=True)
            gm, pm = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (gm, pm))
            upper = [g for g in gm if g > 1]
            out[ch] = {"gain_margin": float(min(upper)) if upper else np.inf,
                       "phase_margin_deg": float(np.min(pm)) if pm.size else np.inf}
        except NUMERIC_ERRORS as exc:
            out[ch] = {"note": not_computable(exc)}
            continue
        if cache is not None:
            cache[key] = out[ch]
    return out


def linear_analysis(scenario, controllers=None, cache=None):
    """Linear analysis of every channel and controller of a scenario at hover.

    Parameters
    ----------
    scenario : Scenario
    controllers : sequence of str, optional
        Registered controller names (default: all). A controller without a ``linearize`` hook
        gets ``{"linear_model": False, "note": "no linear model"}`` in ``numbers`` and no
        python-control objects.
    cache : dict, optional
        Linearisations, loops (python-control systems, then shared by the analyses), margins
        and cascade limits already computed, keyed by everything they depend on (the vehicle;
        the loops' numbers): the analyses of several scenarios that share loops (the paper's
        five share most of them) compute each once.

    Returns
    -------
    LinearAnalysis
    """
    controllers = controller_names() if controllers is None else list(controllers)
    for name in controllers:
        get_controller(name)
    hover = ("hover", repr(scenario.vehicle))
    if cache is not None and hover in cache:
        lin = cache[hover]
    else:
        lin = linearize_hover(scenario.vehicle)
        if cache is not None:
            cache[hover] = lin
    out = LinearAnalysis(linearization=lin)
    loops_doc = {}
    for ch in CHANNELS:
        plant = channel_plant(lin, ch, scenario.command_filter, scenario.vehicle)
        out.plants[ch] = plant
        out.controllers[ch], out.loops[ch], out.closed_loops[ch] = {}, {}, {}
        out.faulty_loops[ch] = {}
        loops_doc[ch] = {}
        freqs = _frequencies(scenario, (ch,))
        amps = {}
        for d in scenario.scaled_disturbances:
            if d.channel == ch and d.kind in ("sine", "cosine") and d.omega > 0:
                amps[float(d.omega)] = amps.get(float(d.omega), 0.0) + abs(d.amplitude)
        for name in controllers:
            try:
                with warnings.catch_warnings():
                    # overflow in python-control's finite differences of extreme gains: the
                    # entry says "not computable" when the numbers break
                    warnings.simplefilter("ignore", RuntimeWarning)
                    loops_doc[ch][name] = _loop_document(out, ch, name, plant, scenario, freqs,
                                                         amps, cache)
            except NUMERIC_ERRORS as exc:
                # a valid but numerically extreme scenario (a mass of 1e-12 kg, gains of
                # 1e308): the entry says so instead of the analysis failing
                for table in (out.controllers, out.loops, out.closed_loops, out.faulty_loops):
                    table[ch].pop(name, None)
                loops_doc[ch][name] = {"linear_model": False,
                                       "note": not_computable(exc)}
    obs = scenario.controllers["ndo-smc"].observer
    obs_doc = {}
    for loop_name, gains, chans in (("position", obs.position, CHANNELS[:3]),
                                    ("attitude", obs.attitude, CHANNELS[3:])):
        G = observer_tf(gains, obs.sign, name=f"observer_{loop_name}")
        out.observers[loop_name] = G
        entry = {"poles": None, "stable": False,
                 "transfer_function": _observer_text(gains, obs.sign),
                 "bandwidth_rad_s": None, "residual_at": {}}
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                poles = sorted(G.poles(), key=lambda p: -p.real)
                stable = all(p.real < 0 for p in poles)
                entry.update(
                    poles=[[float(p.real), float(p.imag)] for p in poles], stable=bool(stable),
                    residual_at={f"{w:g}": float(np.abs(1 - G(1j * w)))
                                 for w in _frequencies(scenario, chans)})
                entry["bandwidth_rad_s"] = float(_ct().bandwidth(G)) if stable else None
        except NUMERIC_ERRORS as exc:
            entry["note"] = not_computable(exc)
        obs_doc[loop_name] = entry
    out.numbers = {"scenario": scenario.name, "switching": SWITCHING_TREATMENT,
                   "loops": loops_doc, "observer": obs_doc, "observer_sign": obs.sign}
    return out
