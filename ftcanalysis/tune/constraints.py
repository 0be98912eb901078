"""The conditions a tuning candidate must meet before it is simulated.

Cheap checks first: the symbolic conditions of ``ftc check`` that concern the tuned
controller, and the linear margins of its loops at the scenario's faults. A candidate that
fails one is never simulated; how far it falls short (``shortfall``, 0 to 1 per condition)
guides the search back to the feasible set.
"""

from dataclasses import dataclass

import numpy as np

from ..analysis.linear import fault_margins
from ..analysis.lyapunov import check as symbolic_check
from ..analysis.lyapunov import reaching_bounds
from ..analysis.numeric import NUMERIC_ERRORS, not_computable
from ..model.state import CHANNELS

__all__ = ["Targets", "conditions"]


@dataclass(frozen=True)
class Targets:
    """Linear margins each loop must keep at the scenario's faults."""

    phase_margin_deg: float = 30.0
    gain_margin: float = 2.0


def _shortfall(need, have):
    """How far ``have`` falls short of ``need`` (0 met, up to 1), relative to ``need``."""
    if not np.isfinite(have) or not np.isfinite(need) or need <= 0:
        return 1.0 if not have >= need else 0.0
    return float(min(1.0, max(0.0, (need - have) / need)))


def _symbolic_shortfall(c, tilt):
    v = c["values"]
    if c["holds"]:
        return 0.0
    if "note" in v:
        return 1.0
    kind = c["id"].rsplit(".", 1)[-1]
    if kind == "range":
        return _shortfall(v["required"], v["reachable_range"])
    if kind == "reaching":
        return _shortfall(v["sup_dtilde"], v["eps"])
    if kind == "ultimate_bound":
        return _shortfall(v["error_bound_rad"], tilt)
    return 1.0


def _ndo_smc(scenario):
    doc = symbolic_check(scenario)
    return [{"id": c["id"], "holds": c["holds"], "detail": c["detail"],
             "shortfall": _symbolic_shortfall(c, scenario.divergence.tilt)}
            for c in doc["conditions"] if not c["id"].startswith("model.")]


def _smc(scenario):
    """Plain SMC: the switching gain must exceed the whole disturbance (no observer), and the
    fixed-time attitude surface must reach zero within the run."""
    gains = scenario.controllers["smc"]
    need = symbolic_check(scenario)["position_smc"]["eps_required_without_observer"]
    out = [{"id": f"smc.position.{ch}.reaching", "holds": gains.position.eps >= need[ch],
            "detail": f"{ch}: ε = {gains.position.eps:.4g} against sup |D| = {need[ch]:.4g}",
            "shortfall": _shortfall(need[ch], gains.position.eps)} for ch in CHANNELS[:3]]
    try:
        M, T, _ = reaching_bounds(gains.attitude)
        out.append({"id": "smc.attitude.fixed_time", "holds": M > 0 and T < scenario.duration,
                    "detail": f"s reaches 0 within {T:.4g} s (run {scenario.duration:g} s)",
                    "shortfall": _shortfall(1.0, scenario.duration / T) if T > 0 else 0.0})
    except NUMERIC_ERRORS as exc:
        out.append({"id": "smc.attitude.fixed_time", "holds": False,
                    "detail": not_computable(exc), "shortfall": 1.0})
    return out


#: The symbolic conditions of each controller (a controller without an entry has none).
SYMBOLIC = {"ndo-smc": _ndo_smc, "smc": _smc}


def linear_conditions(scenario, controller, targets, cache=None):
    """The margins of ``controller``'s loops at the faults against ``targets`` (``cache``: see
    :func:`~ftcanalysis.analysis.linear.fault_margins`)."""
    out = []
    for ch, m in fault_margins(scenario, controller, cache).items():
        if "note" in m:
            out.append({"id": f"linear.{ch}.margins", "holds": False, "detail": m["note"],
                        "shortfall": 1.0})
            continue
        pm, gm = m["phase_margin_deg"], m["gain_margin"]
        out.append({"id": f"linear.{ch}.phase_margin", "holds": pm >= targets.phase_margin_deg,
                    "detail": f"{ch}: phase margin {pm:.4g} deg at the faults (target "
                              f"{targets.phase_margin_deg:g})",
                    "shortfall": _shortfall(targets.phase_margin_deg, pm)})
        out.append({"id": f"linear.{ch}.gain_margin", "holds": gm >= targets.gain_margin,
                    "detail": f"{ch}: gain margin {gm:.4g} at the faults (target "
                              f"{targets.gain_margin:g})",
                    "shortfall": _shortfall(targets.gain_margin, gm)})
    return out


def conditions(scenario, controller, targets, cache=None, stop_early=False):
    """The conditions of one candidate on one scenario: dicts with ``id``, ``holds``,
    ``detail`` and ``shortfall``; the symbolic ones (about 7 ms) first, then the linear margins
    (about 4 ms a loop that changed), which ``stop_early`` skips when a symbolic one fails."""
    symbolic = SYMBOLIC.get(controller, lambda s: [])(scenario)
    if stop_early and not all(c["holds"] for c in symbolic):
        return symbolic
    return symbolic + linear_conditions(scenario, controller, targets, cache)
