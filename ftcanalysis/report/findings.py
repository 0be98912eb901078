"""What a study finds about the paper's claims, computed from its runs (layer L8).

:func:`rank_runs` ranks the runs of a scenario: survivors by their 3-D position RMSE after the
transient (or after the fault onset when it is later; the whole run when the run is shorter
than the transient), diverged runs not at all. :func:`claims` evaluates each claim of the paper
(:data:`CLAIMS`) on the scenarios of the study where it can be tested and gives one verdict per
claim: ``holds`` (on every scenario tested), ``refuted`` (on none), ``partly`` (on some), or
``not tested`` (no scenario of the study tests it). Nothing here is typed in: every measured
number and every reason comes from the runs and from the symbolic conditions.
"""

import math

import numpy as np

from . import paper

__all__ = ["CLAIMS", "claims", "rank_runs", "ranked_runs", "ranking_window", "anchor",
           "position_rmse", "attitude_rmse", "VERDICTS",
           "OBSERVER_TOLERANCE", "COMPARABLE_FACTOR", "PAPER_AGREEMENT_FACTOR"]

VERDICTS = ("holds", "partly", "refuted", "not tested")
#: A channel's disturbance counts as estimated when RMS(D - Dhat) <= this fraction of RMS(D).
OBSERVER_TOLERANCE = 0.2
#: Efforts are "comparable" when the largest is at most this factor times the smallest.
COMPARABLE_FACTOR = 2.0
#: A measured error agrees with the paper's when their ratio is within this factor.
PAPER_AGREEMENT_FACTOR = 2.0

_POS, _ATT, _INPUTS = ("x", "y", "z"), ("roll", "pitch", "yaw"), ("u1", "u2", "u3", "u4")
_CHANNELS = _POS + _ATT


def ranking_window(run):
    """The metrics window runs are ranked by: after the transient, else the whole run."""
    late = run["metrics"]["after_transient"]
    return late if late["rmse"]["x"] is not None else run["metrics"]


def position_rmse(run, window=None):
    """3-D position RMSE (``rmse_3d``, m) of a run's ``window`` (default: the ranking window)."""
    return (window or ranking_window(run))["rmse_3d"]


def attitude_rmse(run, window=None):
    """Root of the summed squared roll, pitch and yaw RMSE (rad)."""
    r = (window or ranking_window(run))["rmse"]
    return math.sqrt(sum(r[c] ** 2 for c in _ATT))


def rank_runs(runs):
    """``{controller: rank}`` (1 = lowest position RMSE) of the survivors; None if diverged."""
    ok = sorted((r for r in runs if r["status"] == "ok"), key=position_rmse)
    ranks = {r["controller"]: k + 1 for k, r in enumerate(ok)}
    return {r["controller"]: ranks.get(r["controller"]) for r in runs}


def ranked_runs(runs):
    """``runs`` (JSON documents of one scenario) each with its ``rank`` added."""
    ranks = rank_runs(runs)
    return [{**r, "rank": ranks[r["controller"]]} for r in runs]


def _diverged(run):
    return f"{run['controller']} diverged ({run['status']}) at {run['t_end']:.3f} s"


def _g(v):
    return f"{v:.3g}"


class _Scene:
    """One scenario of the study as the claims see it."""

    def __init__(self, study, i):
        self.scenario = study.scenarios[i]
        self.name = self.scenario.name
        self.runs = {r["controller"]: r for r in study.runs(i)}
        self.result = study.results[i]
        self.check = study.checks[i]
        self.ranks = rank_runs(list(self.runs.values()))
        self.faulty = self.scenario.faults.any
        self.disturbed = bool(self.scenario.scaled_disturbances) or self.faulty
        self.step = any(v is not None for r in self.runs.values()
                        for v in r["metrics"]["overshoot_percent"].values())
        self.observers = study.linear[i]["observer"]

    def bandwidth(self, channel):
        """−3 dB bandwidth (rad/s) of the observer of ``channel``."""
        return self.observers["position" if channel in _POS else "attitude"]["bandwidth_rad_s"]

    def ok(self, name):
        return name in self.runs and self.runs[name]["status"] == "ok"

    def survivors(self):
        return [r for r in self.runs.values() if r["status"] == "ok"]

    def failed_conditions(self, prefixes):
        return [c for c in self.check["conditions"]
                if not c["holds"] and c["id"].startswith(prefixes)]


def _observer_cause(scene):
    failed = scene.failed_conditions(("observer.", "attitude_smc."))
    if not failed:
        return ""
    broken = [c for c in failed if "note" in c["values"]]
    if broken:                              # numbers too extreme to evaluate the condition
        return f"condition {broken[0]['id']} is {broken[0]['values']['note']}"
    unstable = [c for c in failed if c["id"].endswith(".hurwitz")]
    if unstable:
        c = unstable[0]
        return (f"the observer is unstable (condition {c['id']}: characteristic polynomial "
                f"coefficients {_g(c['values']['c1'])}, {_g(c['values']['c0'])})")
    ranges = [c for c in failed if c["id"].endswith(".range")]
    if ranges:
        worst = max(ranges, key=lambda c: c["values"]["required"])
        return (f"the observer cannot reach the lumped disturbance in time (condition "
                f"{worst['id']}: |D| up to {_g(worst['values']['required'])} needed, "
                f"{_g(worst['values']['reachable_range'])} reachable in the run)")
    return "symbolic conditions fail: " + ", ".join(c["id"] for c in failed)


# --- the claims: each returns (verdict, measured, reason, values) for one scenario, or None
# when the scenario cannot test it


def _lowest_error(scene):
    if not scene.faulty or "ndo-smc" not in scene.runs:
        return None
    run = scene.runs["ndo-smc"]
    if not scene.ok("ndo-smc"):
        cause = _observer_cause(scene)
        return ("refuted", _diverged(run),
                "NDO-SMC does not survive" + (f": {cause}" if cause else ""),
                {"status": run["status"], "t_end": run["t_end"]})
    ok = scene.survivors()
    pos = {r["controller"]: position_rmse(r) for r in ok}
    att = {r["controller"]: attitude_rmse(r) for r in ok}
    best_pos, best_att = min(pos, key=pos.get), min(att, key=att.get)
    lowest = (best_pos == "ndo-smc") + (best_att == "ndo-smc")
    verdict = ("refuted", "partly", "holds")[lowest]
    measured = (f"NDO-SMC position {_g(pos['ndo-smc'])} m (rank {scene.ranks['ndo-smc']} of "
                f"{len(ok)}), attitude {_g(att['ndo-smc'])} rad; lowest: position "
                f"{best_pos} {_g(pos[best_pos])} m, attitude {best_att} {_g(att[best_att])} rad")
    others = [_diverged(r) for r in scene.runs.values() if r["status"] != "ok"]
    reason = "NDO-SMC is lowest on both" if lowest == 2 else "; ".join(
        f"{best} has the lowest {what} error ({_g(vals[best])} against {_g(vals['ndo-smc'])})"
        for what, best, vals in (("position", best_pos, pos), ("attitude", best_att, att))
        if best != "ndo-smc")
    if others:
        reason += "; " + "; ".join(others)
    return verdict, measured, reason, {"position_rmse": pos, "attitude_rmse": att}


def _smc_worse(scene):
    if not scene.faulty or "ndo-smc" not in scene.runs or "smc" not in scene.runs:
        return None
    ndo, smc = scene.runs["ndo-smc"], scene.runs["smc"]
    values = {c: {"status": r["status"], "t_end": r["t_end"],
                  "position_rmse": position_rmse(r) if r["status"] == "ok" else None}
              for c, r in (("ndo-smc", ndo), ("smc", smc))}
    if not scene.ok("ndo-smc"):
        cause = _observer_cause(scene)
        both = "" if scene.ok("smc") else f" and {_diverged(smc)}"
        return ("refuted", _diverged(ndo) + both,
                "the observer does not save the run" + (f": {cause}" if cause else ""), values)
    if not scene.ok("smc"):
        return ("holds", f"{_diverged(smc)}; NDO-SMC {_g(position_rmse(ndo))} m",
                "without the observer the sliding-mode law does not hold the faults", values)
    a, b = position_rmse(smc), position_rmse(ndo)
    verdict = "holds" if a > b else "refuted"
    return (verdict, f"SMC {_g(a)} m against NDO-SMC {_g(b)} m ({_g(a / b)}x)",
            "the observer removes the steady error the biases leave" if a > b else
            "the switching term alone already rejects what the observer would", values)


def _pid_error(scene):
    if not scene.faulty or "pid" not in scene.runs:
        return None
    run = scene.runs["pid"]
    want = dict(zip(paper.POSITION_COLUMNS, paper.POSITION_TABLE["pid"]))
    if run["status"] != "ok":
        return ("holds", _diverged(run), "PID does not survive the faults",
                {"status": run["status"]})
    got = {c: run["metrics"]["rmse"][c] for c in _POS}
    ratio = {c: got[c] / want[("rmse", c)] for c in _POS}
    agree = sum(1 / PAPER_AGREEMENT_FACTOR <= ratio[c] <= PAPER_AGREEMENT_FACTOR for c in _POS)
    verdict = "holds" if agree == 3 else "refuted" if agree == 0 else "partly"
    measured = "PID RMSE x/y/z " + " / ".join(_g(got[c]) for c in _POS) + " m"
    smaller = min(ratio.values())
    reason = ("the paper gives no PID gains; the toolkit's cascade PID (feed-forward, clamped "
              f"integrator) has {_g(1 / smaller)}x smaller errors at best" if smaller < 1 else
              "the toolkit's cascade PID has larger errors than the paper's")
    if agree == 3:
        reason = f"within a factor {PAPER_AGREEMENT_FACTOR:g} of the paper on every axis"
    return verdict, measured, reason, {"rmse": got, "ratio_to_paper": ratio}


def _pid_slower(scene):
    if not scene.step or "pid" not in scene.runs:
        return None
    ok = scene.survivors()
    if not scene.ok("pid") or len(ok) < 2:
        return None

    def worst(r, key):
        vals = [v for v in r["metrics"][key].values() if v is not None]
        return max(vals) if vals else math.inf      # never settles: slowest

    settle = {r["controller"]: worst(r, "settling_time") for r in ok}
    over = {r["controller"]: worst(r, "overshoot_percent") for r in ok}
    rise = {r["controller"]: worst(r, "rise_time") for r in ok}
    slower = settle["pid"] >= max(settle.values())
    higher = over["pid"] >= max(over.values())
    verdict = ("refuted", "partly", "holds")[slower + higher]
    measured = "; ".join(f"{c} settling {_g(settle[c])} s, overshoot {_g(over[c])} %, rise "
                         f"{_g(rise[c])} s" for c in settle)
    reason = ("PID settles last and overshoots most" if slower and higher else
              "PID " + ("settles last" if slower else "does not settle last") + " and "
              + ("overshoots most" if higher else "does not overshoot most"))
    if rise["pid"] < min(v for c, v in rise.items() if c != "pid"):
        reason += ", although it rises fastest"
    return verdict, measured, reason, {"settling_time": settle, "overshoot_percent": over,
                                       "rise_time": rise}


def _chattering(scene):
    if not scene.ok("ndo-smc") or len(scene.survivors()) < 2:
        return None
    ok = scene.survivors()
    chat = {r["controller"]: r["metrics"]["chattering"] for r in ok}
    lowest = [u for u in _INPUTS if chat["ndo-smc"][u] <= min(c[u] for c in chat.values())]
    below_smc = "smc" in chat and all(chat["ndo-smc"][u] < chat["smc"][u] for u in _INPUTS)
    verdict = "holds" if len(lowest) == 4 else "partly" if lowest or below_smc else "refuted"
    smooth = min(chat, key=lambda c: chat[c]["u1"])
    measured = "thrust chattering " + ", ".join(f"{c} {_g(chat[c]['u1'])}" for c in chat) \
        + " N/s"
    switching = scene.scenario.controllers["ndo-smc"].switching
    reason = (f"with '{switching}' switching the sliding-mode laws switch at the control rate; "
              f"{smooth} is smoothest")
    if below_smc:
        reason += "; NDO-SMC is below plain SMC on every input"
    return verdict, measured, reason, {"chattering": chat, "lowest_inputs": lowest}


def _observer(scene):
    if not scene.disturbed or "ndo-smc" not in scene.runs:
        return None
    if not scene.ok("ndo-smc"):
        run = scene.runs["ndo-smc"]
        cause = _observer_cause(scene)
        return ("refuted", _diverged(run), cause or "the run diverges",
                {"status": run["status"]})
    k = scene.result.controllers.index("ndo-smc")
    tr = scene.result.trace(k)
    late = tr["t"] >= scene.scenario.steady_from
    if not late.any():
        return None
    rel = {}
    for c in _CHANNELS:
        d = tr[f"D_{c}"][late]
        size = float(np.sqrt(np.mean(d ** 2)))
        if size > 1e-9:
            rel[c] = float(np.sqrt(np.mean((d - tr[f"Dhat_{c}"][late]) ** 2))) / size
    if not rel:
        return None
    good = [c for c in rel if rel[c] <= OBSERVER_TOLERANCE]
    verdict = "holds" if len(good) == len(rel) else "partly" if good else "refuted"
    measured = "RMS(D − D̂) / RMS(D) after the transient: " + ", ".join(
        f"{c} {_g(v)}" for c, v in rel.items())
    bad = [c for c in rel if c not in good]
    fast = {c: _share_above(tr["t"][late], tr[f"D_{c}"][late], scene.bandwidth(c)) for c in bad}
    reason = (f"every channel within {OBSERVER_TOLERANCE:g}" if not bad else
              "share of D's variance above the observer's −3 dB bandwidth: " + ", ".join(
                  f"{c} {100 * v:.0f} %" for c, v in fast.items() if v is not None)
             )
    return verdict, measured, reason, {"relative_error": rel, "share_above_bandwidth": fast}


def _share_above(t, d, bandwidth):
    """Fraction of the variance of ``d`` (uniformly sampled at ``t``) above ``bandwidth``
    (rad/s), from its periodogram."""
    if bandwidth is None or len(t) < 4:
        return None
    d = d - d.mean()
    power = np.abs(np.fft.rfft(d)) ** 2
    omega = 2 * np.pi * np.fft.rfftfreq(len(d), t[1] - t[0])
    total = power[1:].sum()
    return float(power[1:][omega[1:] > bandwidth].sum() / total) if total > 0 else None


def _effort(scene):
    ok = scene.survivors()
    if not scene.faulty or len(ok) < 2:
        return None
    eff = {r["controller"]: r["metrics"]["control_effort"] for r in ok}
    spread = {}
    for u in _INPUTS:
        vals = [e[u] for e in eff.values()]
        spread[u] = max(vals) / min(vals) if min(vals) > 0 else math.inf
    close = [u for u in _INPUTS if spread[u] <= COMPARABLE_FACTOR]
    verdict = "holds" if len(close) == 4 else "partly" if close else "refuted"
    measured = "largest over smallest effort: " + ", ".join(
        f"U{u[1]} {_g(spread[u])}x" for u in _INPUTS)
    far = [f"U{u[1]}" for u in _INPUTS if u not in close]
    reason = (f"every input within a factor {COMPARABLE_FACTOR:g}" if not far else
              f"{', '.join(far)} differ by more than a factor {COMPARABLE_FACTOR:g} (switching "
              "laws spend more on the moments)")
    return verdict, measured, reason, {"effort": eff, "spread": spread}


def _paper_numbers(table, columns):
    return {c: " / ".join(f"{v:g}" for (m, _), v in zip(columns, table[c]) if m == "rmse")
            for c in table}


_P = _paper_numbers(paper.POSITION_TABLE, paper.POSITION_COLUMNS)
_A = _paper_numbers(paper.ATTITUDE_TABLE, paper.ATTITUDE_COLUMNS)

#: The paper's claims: id, claim, what the paper says, and the test on one scenario.
CLAIMS = (
    ("ndo-smc-lowest-error-under-faults",
     "NDO-SMC has the lowest position and attitude error under faults",
     f"RMSE x/y/z: NDO-SMC {_P['ndo-smc']} m, SMC {_P['smc']} m, PID {_P['pid']} m; attitude "
     f"NDO-SMC {_A['ndo-smc']} rad", _lowest_error),
    ("smc-worse-than-ndo-smc",
     "SMC without the observer tracks worse than NDO-SMC under faults",
     f"SMC {_P['smc']} m against NDO-SMC {_P['ndo-smc']} m (steady errors from "
     "uncompensated disturbances)", _smc_worse),
    ("pid-fails-under-faults",
     "PID fails to track accurately under faults",
     f"PID RMSE x/y/z {_P['pid']} m, 4-6 times NDO-SMC's", _pid_error),
    ("pid-slower-more-overshoot",
     "PID is slower, with more overshoot, than the sliding-mode controllers",
     "without faults PID responds more slowly, overshoots more and takes longer to settle",
     _pid_slower),
    ("ndo-smc-minimal-chattering",
     "NDO-SMC's control inputs have minimal chattering",
     "smooth control signals with minimal chattering; plain SMC oscillates at higher "
     "frequency", _chattering),
    ("observer-estimates-disturbance",
     "The observer estimates the lumped disturbance",
     "the NDO accurately estimates the lumped disturbances of faults and external inputs",
     _observer),
    ("effort-comparable",
     "The control effort is comparable among the controllers",
     "the integral of the squared inputs is comparable among all methods", _effort),
)


def anchor(name):
    """The id of a scenario's section on the report page."""
    return "scenario-" + "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in name)


def _reasons(evidence):
    """The reasons of the evidence, each once, with the scenarios it applies to."""
    by = {}
    for e in evidence:
        by.setdefault(e["reason"], []).append(e["scenario"])
    return [{"scenarios": names, "reason": reason} for reason, names in by.items()]


def claims(study):
    """The claims of :data:`CLAIMS` evaluated on ``study`` (list of JSON-ready dicts).

    Each has ``id``, ``claim``, ``scenario`` (the scenarios that test it, comma-separated),
    ``paper``, ``measured``, ``verdict``, ``reason`` and ``evidence`` (per scenario: its
    verdict, the numbers and the page anchor of its section).
    """
    scenes = [_Scene(study, i) for i in range(len(study.scenarios))]
    out = []
    for cid, text, said, test in CLAIMS:
        evidence = []
        for scene in scenes:
            got = test(scene)
            if got is None:
                continue
            verdict, measured, reason, values = got
            evidence.append({"scenario": scene.name, "verdict": verdict, "measured": measured,
                             "reason": reason, "values": values, "anchor": anchor(scene.name)})
        verdicts = {e["verdict"] for e in evidence}
        if not evidence:
            verdict = "not tested"
        elif len(verdicts) == 1:
            verdict = verdicts.pop()
        else:
            verdict = "partly"
        out.append({
            "id": cid, "claim": text, "paper": said, "verdict": verdict,
            "scenario": ", ".join(e["scenario"] for e in evidence),
            "measured": "; ".join(f"{e['scenario']}: {e['measured']}" for e in evidence)
            or "no scenario of this study tests it",
            "reason": "; ".join(f"{', '.join(g['scenarios'])}: {g['reason']}"
                                for g in _reasons(evidence))
            or "no scenario of this study tests it",
            "reasons": _reasons(evidence),
            "evidence": evidence,
        })
    return out
