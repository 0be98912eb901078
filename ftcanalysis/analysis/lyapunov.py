"""Lyapunov conditions of both sliding-mode loops and the observer's checks, with SymPy (layer L6).

Symbolic results (functions without arguments, cached per process) are derived once:

* :func:`position_loop`: ``s' = -eps sgn(s) - eta s - D~`` and
  ``V' = -eps |s| - eta s^2 - s D~`` for ``V = s^2 / 2``, ``D~ = D - Dhat`` (the paper's
  ``e = q_d - q``; with ``D~ = Dhat - D`` the last term reads ``+ s D~``). ``V' <= -eta s^2``
  whenever ``eps >= sup |D~|``.
* :func:`attitude_loop`: ``V' = -k1 |s|^(alpha+1) - k2 |s|^(beta+1) - s D~``; the largest ``M``
  with ``V' <= -M V`` (``D~ = 0``) is ``2 (k1 r*^(alpha-1) + k2 r*^(beta-1))`` at
  ``r* = (k2 (1 - beta) / (k1 (alpha - 1)))^(1 / (alpha - beta))``; the reaching time is at most
  ``1 / (k1 (alpha - 1)) + 1 / (k2 (1 - beta))`` from any initial ``s``. With ``|D~| <= Delta``,
  ``V' < 0`` outside ``|s| <= r_Delta``, the root of ``k1 r^alpha + k2 r^beta = Delta``.
* :func:`observer_linearisation`: the error dynamics' Jacobian, its characteristic polynomial
  ``l^2 - sigma R a2 w2 l + R a1 w1`` and the Routh-Hurwitz conditions; the printed sign
  (``sigma = +1``) violates them for every positive choice of gains.
* :func:`reach_time_expr`: with ``a1 = a2`` the estimate needs at least
  ``T(D) = ((exp(2Y) - 1) / 4 + Y / 2) / (R a1 w2)``, ``Y = w2 D / R``, to reach ``D``
  (DESIGN.md, reading 3); :func:`reach_time` has the closed form for any gains.

:func:`check` evaluates them for a scenario.
"""

import functools

import numpy as np
import sympy as sp
from scipy.optimize import brentq

from ..model.state import CHANNELS
from ..observers import reach_time, reachable_range, sign_coefficient
from .hover import hover_disturbance
from .numeric import NUMERIC_ERRORS, not_computable
from .rotors import hover_trim

__all__ = ["position_loop", "attitude_loop", "observer_linearisation", "reach_time_expr",
           "reach_time", "reachable_range", "ultimate_bound", "observer_residual", "check"]

_t = sp.Symbol("t", real=True)


def _sign_to_abs(expr, s):
    """Replace ``sgn(s)`` by ``|s| / s`` (equal for s != 0; both sides vanish at s = 0)."""
    return sp.powsimp(sp.expand(expr.subs(sp.sign(s), sp.Abs(s) / s)), force=True)


def _sliding_derivative(reaching):
    """``s'`` of a channel ``q'' = f + b U + D`` under the law ``b U = q_d'' - f - Dhat + c e'
    + reaching(s)``, derived by differentiating ``s = e' + c e`` along the plant."""
    qd, q = sp.Function("q_d", real=True)(_t), sp.Function("q", real=True)(_t)
    c, b = sp.symbols("c b", positive=True)
    f, D, Dhat, s = sp.symbols("f D Dhat s", real=True)
    e = qd - q
    s_expr = sp.diff(e, _t) + c * e
    U = (sp.diff(qd, _t, 2) - f - Dhat + c * sp.diff(e, _t) + reaching(s)) / b
    s_dot = sp.diff(s_expr, _t).subs(sp.diff(q, _t, 2), f + b * U + D)
    return sp.expand(s_dot), dict(s=s, D=D, Dhat=Dhat, c=c)


@functools.lru_cache(maxsize=None)
def position_loop():
    """Symbolic ``s'`` and ``V'`` of the exponential-reaching-law position loop."""
    eps, eta = sp.symbols("epsilon eta", positive=True)
    s_dot, S = _sliding_derivative(lambda s: eps * sp.sign(s) + eta * s)
    s, Dt = S["s"], sp.Symbol("Dtilde", real=True)
    s_dot = sp.expand(s_dot.subs(S["D"], Dt + S["Dhat"]))
    v_dot = _sign_to_abs(s * s_dot, s)
    return dict(s_dot=s_dot, V_dot=v_dot, s=s, Dtilde=Dt, eps=eps, eta=eta,
                V_dot_bound=-eta * s ** 2,
                condition=sp.GreaterThan(eps, sp.Symbol("supDtilde")))


@functools.lru_cache(maxsize=None)
def attitude_loop():
    """Symbolic ``V'``, ``M`` and the fixed-time reaching bound of the attitude loop."""
    k1, k2 = sp.symbols("k1 k2", positive=True)
    a, b = sp.symbols("a b", positive=True)            # alpha = 1 + a, beta = 1 - b
    alpha, beta = sp.symbols("alpha beta", positive=True)
    s_dot, S = _sliding_derivative(
        lambda s: (k1 * sp.Abs(s) ** alpha + k2 * sp.Abs(s) ** beta) * sp.sign(s))
    s, Dt = S["s"], sp.Symbol("Dtilde", real=True)
    s_dot = sp.expand(s_dot.subs(S["D"], Dt + S["Dhat"]))
    v_dot = _sign_to_abs(s * s_dot, s)
    r = sp.Symbol("r", positive=True)
    h = 2 * (k1 * r ** (alpha - 1) + k2 * r ** (beta - 1))     # -V'/V at |s| = r, D~ = 0
    r_star = (k2 * (1 - beta) / (k1 * (alpha - 1))) ** (1 / (alpha - beta))
    M = h.subs(r, r_star)         # sp.simplify leaves it as it is (and took 0.4 s)
    # reaching time: |s| from any value to 1 with rate >= k1 |s|^alpha, then to 0 with k2 |s|^beta
    # (power laws: SymPy's Meijer G method finds the same integrals, ten times slower)
    t_outer = sp.integrate(1 / (k1 * r ** (1 + a)), (r, 1, sp.oo), meijerg=False)
    t_inner = sp.integrate(1 / (k2 * r ** (1 - b)), (r, 0, 1), meijerg=False)
    T = t_outer.subs(a, alpha - 1) + t_inner.subs(b, 1 - beta)
    return dict(s_dot=s_dot, V_dot=v_dot, s=s, Dtilde=Dt, k1=k1, k2=k2, alpha=alpha,
                beta=beta, r=r, h=h, dh_dr=sp.diff(h, r), r_star=r_star, M=M,
                reaching_time=T)


@functools.lru_cache(maxsize=None)
def observer_linearisation():
    """Jacobian, characteristic polynomial and Routh-Hurwitz conditions of the NDO error dynamics.

    States ``(eps, Dhat)`` with ``eps = x2 - xhat2`` and a constant ``D``:
    ``eps' = D - Dhat``, ``Dhat' = R^2 (a1 tanh(w1 eps / R) + sigma a2 tanh(w2 Dhat / R))``.
    """
    R, a1, a2, w1, w2 = sp.symbols("R a1 a2 w1 w2", positive=True)
    sigma, lam = sp.symbols("sigma lambda", real=True)
    e, dh, D = sp.symbols("varepsilon Dhat D", real=True)
    rhs = sp.Matrix([D - dh,
                     R ** 2 * (a1 * sp.tanh(w1 / R * e) + sigma * a2 * sp.tanh(w2 / R * dh))])
    J = rhs.jacobian([e, dh]).subs({e: 0, dh: 0, D: 0})
    poly = sp.expand((lam * sp.eye(2) - J).det())
    c1, c0 = poly.coeff(lam, 1), poly.coeff(lam, 0)
    routh = (sp.StrictGreaterThan(c1, 0), sp.StrictGreaterThan(c0, 0))   # 2nd order: all > 0
    printed_c1 = c1.subs(sigma, 1)
    return dict(J=J, poly=poly, lam=lam, c1=c1, c0=c0, routh=routh, sigma=sigma,
                symbols=(R, a1, a2, w1, w2), trace=J.trace(),
                printed_unstable=bool(sp.ask(sp.Q.negative(printed_c1))),
                stable_poly=poly.subs(sigma, -1))


@functools.lru_cache(maxsize=None)
def reach_time_expr():
    """Closed-form least time for the estimate to reach ``D`` from 0 when ``a1 = a2``."""
    R, a1, w2, D, y = sp.symbols("R a1 w2 D y", positive=True)
    Y = w2 * D / R
    integral = sp.integrate((1 / (1 - sp.tanh(y))).rewrite(sp.exp), (y, 0, Y), meijerg=False)
    # one fraction; sp.simplify (which imports sympy.physics.units, 0.6 s, on its first call)
    # gave the same value as (2 D w2 - R (1 - exp(2 D w2 / R))) / (4 R^2 a1 w2)
    return dict(T=sp.together(integral / (R * a1 * w2)), D=D, symbols=(R, a1, w2))


def ultimate_bound(delta, gains):
    """``r`` with ``k1 r^alpha + k2 r^beta = delta``: ``V' < 0`` for ``|s| > r``."""
    if delta <= 0:
        return 0.0
    if not np.isfinite(delta):
        return np.inf
    f = lambda r: gains.k1 * r ** gains.alpha + gains.k2 * r ** gains.beta - delta  # noqa: E731
    hi = 1.0
    while f(hi) < 0:
        hi *= 2.0
    return float(brentq(f, 0.0, hi, xtol=1e-14))


def observer_residual(omega, gains):
    """``|1 - G(j omega)|`` with ``G = R a1 w1 / (s^2 + R a2 w2 s + R a1 w1)`` (stable sign)."""
    s = 1j * np.asarray(omega, dtype=float)
    k = gains.R * gains.a1 * gains.w1
    return np.abs(1.0 - k / (s * s + gains.R * gains.a2 * gains.w2 * s + k))


def _poles(gains, sigma):
    c1 = -sigma * gains.R * gains.a2 * gains.w2
    roots = np.roots([1.0, c1, gains.R * gains.a1 * gains.w1])
    return sorted(([float(r.real), float(r.imag)] for r in roots), key=lambda p: -p[0])


def _reach_expr(ch):
    return sp.LessThan(sp.Function("treach")(sp.Abs(sp.Symbol(f"D_{ch}"))), sp.Symbol("T_run"))


def reaching_bounds(att):
    """``(M, T_reach, r_star)`` of fixed-time attitude gains ``att`` (k1, k2, alpha, beta).

    ``V' <= -M V`` without disturbance, ``s`` reaches 0 within ``T_reach`` (s) from any initial
    value; raises one of :data:`~ftcanalysis.analysis.numeric.NUMERIC_ERRORS` for gains whose
    numbers overflow.
    """
    al = attitude_loop()
    sym = {al["k1"]: att.k1, al["k2"]: att.k2, al["alpha"]: att.alpha, al["beta"]: att.beta}
    with np.errstate(all="ignore"):
        return (float(al["M"].subs(sym)), float(al["reaching_time"].subs(sym)),
                float(al["r_star"].subs(sym)))


@functools.lru_cache(maxsize=None)
def _observer_coefficients():
    """``(c1, c0)`` of the observer's characteristic polynomial as a function of
    ``(R, a1, a2, w1, w2, sigma)``."""
    lin = observer_linearisation()
    return sp.lambdify((*lin["symbols"], lin["sigma"]), (lin["c1"], lin["c0"]), modules="numpy")


def _tex(expr):
    return sp.latex(expr)


_DTILDE = '<mover accent="true"><mi>D</mi><mo>&#732;</mo></mover>'
#: The SymPy names of the toolkit's symbols: presentation MathML and plain text (``expression``,
#: ``ftc check``). Longer names first: the text is replaced by substring.
_SYMBOLS = (
    ("supDtilde", f"<mrow><mo>sup</mo><mo>|</mo>{_DTILDE}<mo>|</mo></mrow>", "sup|D̃|"),
    ("Dtilde", _DTILDE, "D̃"),
    ("Dhat", '<mover accent="true"><mi>D</mi><mo>^</mo></mover>', "D̂"),
    ("Vdot", '<mover accent="true"><mi>V</mi><mo>&#729;</mo></mover>', "V̇"),
    ("treach", "<msub><mi>T</mi><mtext>reach</mtext></msub>", "T_reach"),
    ("fderived", "<msub><mi>f</mi><mtext>derived</mtext></msub>", "derived"),
    ("fpaper", "<msub><mi>f</mi><mtext>paper</mtext></msub>", "paper"),
)
#: Subscripts SymPy prints as identifiers that are words, not products of letters.
_MATHML_WORDS = {"<msub><mi>T</mi><mi>reach</mi></msub>":
                 "<msub><mi>T</mi><mtext>reach</mtext></msub>",
                 "<msub><mi>T</mi><mi>run</mi></msub>": "<msub><mi>T</mi><mtext>run</mtext></msub>"}


def _mathml(expr):
    """Presentation MathML of ``expr`` with the toolkit's symbols as mathematics (D&#771;,
    V&#775;, subscripts as text)."""
    text = sp.mathml(expr, printer="presentation")
    for name, markup, _ in _SYMBOLS:
        text = text.replace(f"<mi>{name}</mi>", markup)
    for word, markup in _MATHML_WORDS.items():
        text = text.replace(word, markup)
    return text


def _polynomial(c1, c0):
    """``λ² + c1 λ + c0`` with the signs written as signs."""
    def term(c, rest):
        return f"{'−' if c < 0 else '+'} {abs(c):g}{rest}"

    return f"λ² {term(c1, ' λ')} {term(c0, '')}"


def _text(expr):
    text = str(expr)
    for name, _, shown in _SYMBOLS:
        text = text.replace(name, shown)
    return text


@functools.lru_cache(maxsize=256)
def _rendered(expr):
    """Text, LaTeX and MathML of a condition's expression (the same for every set of gains:
    rendered once)."""
    return _text(expr), _tex(expr), _mathml(expr)


def _cond(cid, holds, expr, detail, values=None):
    text, latex, mathml = _rendered(expr)
    return {"id": cid, "holds": bool(holds), "expression": text, "latex": latex,
            "mathml": mathml, "detail": detail, "values": values or {}}


def check(scenario, trace=None):
    """Evaluate the symbolic conditions for a scenario (the NDO-SMC design of the paper).

    Parameters
    ----------
    scenario : Scenario
    trace : dict, optional
        Traces of an NDO-SMC run of the scenario (``SimResult.trace(i)``); when given, the
        estimation-error bound ``sup |D - Dhat|`` after the transient is taken from it instead
        of from the observer's linear analysis.

    Returns
    -------
    dict
        ``conditions`` (list of ``{id, holds, expression, latex, mathml, detail, values}``),
        ``observer``, ``position_smc``, ``attitude_smc``, ``required`` (see ``ftc check``).
    """
    ndo = scenario.controllers["ndo-smc"]
    obs = ndo.observer
    sigma = sign_coefficient(obs.sign)
    lin = observer_linearisation()
    req = hover_disturbance(scenario)
    conditions = []

    from ..model.symbolic import difference

    same = all(d == 0 for d in difference())
    difference_expr = sp.Eq(sp.Symbol("fderived") - sp.Symbol("fpaper"), 0)
    conditions.append(_cond("model.newton_euler", same, difference_expr,
                            "Newton-Euler (ZYX rotation, body thrust, linear drag, Euler rates "
                            "as body rates) minus the paper's six equations simplifies to "
                            "zero" if same else "the derivation differs from the paper"))

    observer = {"printed_sign_stable": not lin["printed_unstable"], "sign": obs.sign}
    reach = {}
    for loop, gains, chans in (("position", obs.position, CHANNELS[:3]),
                               ("attitude", obs.attitude, CHANNELS[3:])):
        R, a1, a2, w1, w2 = lin["symbols"]
        subs = {R: gains.R, a1: gains.a1, a2: gains.a2, w1: gains.w1, w2: gains.w2,
                lin["sigma"]: sp.Integer(int(sigma))}
        hurwitz = sp.Eq(lin["poly"].subs(lin["sigma"], sp.Integer(int(sigma))), 0)
        need = {ch: abs(req["constant"][ch]) + req["amplitude"][ch] for ch in chans}
        try:
            with np.errstate(all="ignore"):
                c1, c0 = (float(c) for c in _observer_coefficients()(
                    gains.R, gains.a1, gains.a2, gains.w1, gains.w2, sigma))
                stable = c1 > 0 and c0 > 0
                rng = reachable_range(scenario.duration, gains)
                t_need = {ch: reach_time(need[ch], gains) for ch in chans}
                observer[loop] = {
                    "poles": _poles(gains, sigma), "stable": stable,
                    "characteristic_polynomial": str(lin["poly"].subs(subs)),
                    "rate_bound": gains.R ** 2 * gains.a1, "reachable_range": rng,
                }
        except NUMERIC_ERRORS as exc:
            # valid but extreme gains (1e308, 5e-324): the conditions cannot be evaluated,
            # so they do not hold, and say why
            note = not_computable(exc)
            observer[loop] = {"poles": None, "stable": False, "note": note,
                              "characteristic_polynomial": str(lin["poly"].subs(subs)),
                              "rate_bound": None, "reachable_range": None}
            conditions.append(_cond(f"observer.{loop}.hurwitz", False, hurwitz,
                                    f"{loop} NDO ({obs.sign} sign): {note}", {"note": note}))
            for ch in chans:
                reach[ch] = (0.0, np.inf)
                conditions.append(_cond(
                    f"observer.{ch}.range", False, _reach_expr(ch),
                    f"{ch}: hover needs |D| up to {need[ch]:.4g}; reach time {note}",
                    {"required": need[ch], "note": note}))
            continue
        conditions.append(_cond(
            f"observer.{loop}.hurwitz", stable, hurwitz,
            f"{loop} NDO ({obs.sign} sign): {_polynomial(c1, c0)}; Routh-Hurwitz needs both "
            f"coefficients > 0", {"c1": c1, "c0": c0}))
        for ch in chans:
            reach[ch] = (rng, t_need[ch])
            conditions.append(_cond(
                f"observer.{ch}.range", stable and t_need[ch] <= scenario.duration,
                _reach_expr(ch),
                f"{ch}: hover needs |D| up to {need[ch]:.4g} (constant "
                f"{req['constant'][ch]:.4g}, oscillating {req['amplitude'][ch]:.4g}); the "
                f"estimate's rate bound R² (a₁ − a₂ tanh(w₂ D / R)) reaches it after at least "
                f"{t_need[ch]:.4g} s; reachable in {scenario.duration:g} s: {rng:.4g}",
                {"required": need[ch], "reach_time_s": t_need[ch], "reachable_range": rng}))

    delta = _estimation_error_bounds(scenario, req, reach, trace)
    pos = ndo.position
    eps_required = {c: delta[c] for c in CHANNELS[:3]}
    pl = position_loop()
    for ch in CHANNELS[:3]:
        conditions.append(_cond(
            f"position_smc.{ch}.reaching", pos.eps >= eps_required[ch], pl["condition"],
            f"{ch}: ε = {pos.eps:g} against sup |D̃| = {eps_required[ch]:.4g} "
            f"({'trace' if trace is not None else 'observer analysis'}); then "
            f"V̇ ≤ −η s²", {"eps": pos.eps, "sup_dtilde": eps_required[ch]}))

    att = ndo.attitude
    al = attitude_loop()
    fixed_time = sp.LessThan(sp.Symbol("T_reach"), al["reaching_time"])
    try:
        M, T, r_star = reaching_bounds(att)
        conditions.append(_cond(
            "attitude_smc.fixed_time", M > 0 and T < scenario.duration, fixed_time,
            f"V̇ ≤ −{M:.4g} V without disturbance; s reaches 0 within {T:.4g} s from any "
            f"initial value", {"M": M, "reaching_time_bound_s": T}))
    except NUMERIC_ERRORS as exc:
        M = T = r_star = None
        note = not_computable(exc)
        conditions.append(_cond("attitude_smc.fixed_time", False, fixed_time,
                                f"reaching time bound: {note}", {"note": note}))
    bounds = {}
    for ch in CHANNELS[3:]:
        bound = sp.LessThan(sp.Symbol("r_Delta") / sp.Symbol("c"), sp.Symbol("theta_max"))
        try:
            with np.errstate(all="ignore"):
                r = ultimate_bound(delta[ch], att)
        except NUMERIC_ERRORS as exc:
            bounds[ch] = {"sup_dtilde": delta[ch], "s_bound": None, "error_bound_rad": None,
                          "note": not_computable(exc)}
            if ch != "yaw":
                conditions.append(_cond(f"attitude_smc.{ch}.ultimate_bound", False, bound,
                                        f"{ch}: ultimate bound {bounds[ch]['note']}",
                                        bounds[ch]))
            continue
        bounds[ch] = {"sup_dtilde": delta[ch], "s_bound": r, "error_bound_rad": r / att.c}
        if ch == "yaw":
            continue
        conditions.append(_cond(
            f"attitude_smc.{ch}.ultimate_bound", r / att.c < scenario.divergence.tilt, bound,
            f"{ch}: with sup |D̃| = {delta[ch]:.4g}, V̇ < 0 for |s| > {r:.4g}; the error "
            f"settles within {r / att.c:.4g} rad (tilt limit {scenario.divergence.tilt:.4g})",
            bounds[ch]))

    trim = hover_trim(scenario)
    if trim is not None:
        conditions += _rotor_conditions(trim, scenario)
    return {
        "scenario": scenario.name,
        "rotors": trim,
        "identities": _identities(),
        "conditions": conditions,
        "observer": observer,
        "position_smc": {"V_dot": str(pl["V_dot"]), "eps": pos.eps, "eps_required": eps_required,
                         "eps_required_without_observer": {
                             c: abs(req["constant"][c]) + req["amplitude"][c]
                             for c in CHANNELS[:3]}},
        "attitude_smc": {"V_dot": str(al["V_dot"]), "M": M, "reaching_time_bound_s": T,
                         "r_star": r_star, "ultimate_bounds": bounds},
        "required": {"constant": req["constant"], "amplitude": req["amplitude"]},
    }


def _rotor_conditions(trim, scenario):
    """Hover with the faulty rotors (:func:`ftcanalysis.analysis.rotors.hover_trim`)."""
    tmax = scenario.vehicle.rotors.thrust_max
    m, g, e, T = sp.symbols("m g e_i T_max", positive=True)
    cells = ", ".join(f"{i + 1}: " + ("cannot deliver" if c is None else
                                      f"{c:.4g} N (margin {trim['margin'][i]:.4g} N)")
                      for i, c in enumerate(trim["commanded"]))
    out = [_cond("rotors.hover_trim", trim["feasible"], sp.LessThan(m * g / (4 * e), T),
                 f"hover needs m g / 4 = {trim['hover_thrust']:.4g} N delivered by each rotor; "
                 f"commands (limit {tmax:g} N): {cells}",
                 {"hover_thrust": trim["hover_thrust"], "commanded": trim["commanded"],
                  "margin": trim["margin"]})]
    if trim["lost"]:
        lost = ", ".join(str(i) for i in trim["lost"])
        yaw = trim["yaw_moment"]
        out.append(_cond(
            "rotors.yaw", False, sp.Eq(sp.Symbol("tau_psi"), 0),
            f"rotor {lost} lost: the other rotors give m g and zero roll and pitch moments "
            + (f"only with a yaw moment of {yaw:.4g} N·m, which nothing cancels: the vehicle "
               "cannot hold its yaw" if yaw is not None else
               "only beyond their limits: the vehicle cannot hover"),
            {"lost": trim["lost"], "yaw_moment": yaw}))
    return out


@functools.lru_cache(maxsize=None)
def _identities():
    """The derived identities, as text and MathML, for reports."""
    P, A, L = position_loop(), attitude_loop(), observer_linearisation()
    Vdot = sp.Symbol("Vdot")
    items = (
        ("position loop, V = s²/2", sp.Eq(Vdot, P["V_dot"])),
        ("attitude loop, V = s²/2", sp.Eq(Vdot, A["V_dot"])),
        ("largest M with V̇ ≤ −M V", sp.Eq(sp.Symbol("M"), A["M"])),
        ("reaching time bound", sp.LessThan(sp.Symbol("T_reach"), A["reaching_time"])),
        ("observer characteristic polynomial", sp.Eq(L["poly"], 0)),
        ("least time to reach D (a₁ = a₂)", sp.Eq(sp.Symbol("T_D"), reach_time_expr()["T"])),
    )
    return [{"name": name, "expression": _text(e), "latex": _tex(e), "mathml": _mathml(e)}
            for name, e in items]


def _estimation_error_bounds(scenario, req, reach, trace):
    """``sup |D~|`` per channel after the observer's transient."""
    if trace is not None:
        mask = trace["t"] >= scenario.transient
        if not mask.any():          # the run ended (diverged) before the transient did
            mask = np.ones_like(trace["t"], dtype=bool)
        return {c: float(np.max(np.abs(trace[f"D_{c}"][mask] - trace[f"Dhat_{c}"][mask])))
                for c in CHANNELS}
    obs = scenario.controllers["ndo-smc"].observer
    out = {}
    for ch in CHANNELS:
        gains = obs.position if ch in CHANNELS[:3] else obs.attitude
        rng, _ = reach[ch]
        waves = sum(a * float(observer_residual(w, gains)) for w, a in req["sinusoids"][ch])
        const = abs(req["constant"][ch])
        out[ch] = waves + max(0.0, const - rng) if np.isfinite(const) else np.inf
    return out
