"""``ftc report --tuned DIR``: the paper's gains against gains tuned with equal effort.

``DIR`` is the output of ``ftc tune --controllers ...`` (or of one ``--controller``). Each
reading of the paper's faults (:data:`READINGS`) gets a twin, ``<reading>-tuned``, that flies
every controller with its tuned gains; the twins are ordinary scenarios of the study (their own
sections, checks and analyses), and :func:`comparison` sets each twin against its reading.
"""

import dataclasses
import json
import os

from .._config import ConfigError, line_safe, parse_key
from ..scenarios import load_scenario
from . import findings

__all__ = ["READINGS", "load_tuned", "tuned_scenarios", "comparison"]

#: The paper's faults read both ways: the moment biases in input units and in angular
#: accelerations.
READINGS = ("paper-fault", "paper-fault-accel")


def _read(path):
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except FileNotFoundError:
        raise ConfigError([f"{path}: --tuned: no such file (the folder of ftc tune's "
                           "outputs)"]) from None
    except (OSError, ValueError) as exc:
        raise ConfigError([f"{path}: --tuned: not a tune.json ({line_safe(exc)})"]) from None


def load_tuned(folder):
    """The tuned gains in an ``ftc tune`` output folder.

    Returns
    -------
    dict
        ``{controller: {"values": {key: value}, "budget", "candidates", "seed",
        "scenarios"}}``.

    Raises
    ------
    ConfigError
        A missing or unreadable ``tune.json``, a controller without a feasible candidate, or a
        tuned key outside the controller's own gains (it would change the other controllers'
        flights too).
    """
    path = os.path.join(folder, "tune.json")
    doc = _read(path)
    if not isinstance(doc, dict):
        raise ConfigError([f"{path}: --tuned: not a tune.json"])
    if "controllers" in doc:
        parts = {c: (os.path.join(folder, str(c), "tune.json"), None) for c in doc["controllers"]}
    else:
        parts = {doc.get("controller"): (path, doc)}
    out = {}
    for name, (part_path, part) in parts.items():
        part = part if part is not None else _read(part_path)
        try:
            best, prefix = part["best"], f"controllers.{name}."
            if best is None:
                raise ConfigError([f"{part_path}: --tuned: {name} has no tuned gains (no "
                                   "candidate met the conditions)"])
            values = {str(k): float(v) for k, v in best["values"].items()}
            entry = {"values": values, "budget": int(part["budget"]),
                     "candidates": len(part["candidates"]), "seed": part["seed"],
                     "scenarios": [str(s) for s in part["scenarios"]]}
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError([f"{part_path}: --tuned: not a tune.json ({line_safe(exc)})"]) \
                from None
        outside = [k for k in values if not k.startswith(prefix)]
        if outside:
            raise ConfigError([f"{part_path}: --tuned: {line_safe(outside[0])} is not a gain of "
                               f"{name}: only controllers' own gains can be compared"])
        out[name] = entry
    return out


def tuned_scenarios(tuned, overrides=()):
    """``<reading>-tuned`` for each of :data:`READINGS`: the reading with every tuned gain."""
    items = list(overrides) + [(k, parse_key(k), v) for entry in tuned.values()
                               for k, v in entry["values"].items()]
    out = []
    for reading in READINGS:
        s = load_scenario(reading, items)
        out.append(dataclasses.replace(
            s, name=f"{reading}-tuned",
            description=f"{reading} with the gains ftc tune found for "
                        + ", ".join(f"{c} ({e['candidates']} candidates)"
                                    for c, e in tuned.items())))
    return out


def comparison(study, claims):
    """The tuned section of a report: each reading's runs against its twin's, and the claims
    whose verdict on a reading changes with tuned gains."""
    names = [s.name for s in study.scenarios]
    rows, changes = [], []
    for reading in READINGS:
        twin = f"{reading}-tuned"
        if reading not in names or twin not in names:
            continue
        paper = {r["controller"]: r for r in findings.ranked_runs(study.runs(names.index(reading)))}
        tuned = {r["controller"]: r for r in findings.ranked_runs(study.runs(names.index(twin)))}
        for c in study.controllers:
            rows.append({"reading": reading, "twin": twin, "controller": c,
                         "paper": _cell(paper[c]), "tuned": _cell(tuned[c])})
        for claim in claims:
            by = {e["scenario"]: e for e in claim["evidence"]}
            if reading in by or twin in by:
                before = by.get(reading, {}).get("verdict", "not tested")
                after = by.get(twin, {}).get("verdict", "not tested")
                changes.append({"claim": claim["claim"], "reading": reading, "paper": before,
                                "tuned": after, "changed": before != after,
                                "measured": by.get(twin, {}).get("measured", "")})
    return {"rows": rows, "claims": changes}


def _cell(run):
    return {"status": run["status"], "t_end": run["t_end"], "rank": run["rank"],
            "rmse_3d": findings.position_rmse(run) if run["status"] == "ok" else None}
