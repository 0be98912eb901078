"""The search space of ``ftc tune``: which scenario keys are free, and within which box.

A free key is any numeric scenario key (``controllers.ndo-smc.observer.attitude.R``,
``command_filter.omega``, ``faults.rho[1]``). A box with a positive lower end is searched on a
log scale (gains span decades), otherwise on a linear one.
"""

import math
from dataclasses import dataclass

from .._config import ConfigError, check, format_value, line_safe, parse_key
from ..batch.spec import case_table
from ..scenarios import Scenario

__all__ = ["Free", "DEFAULT_FREE", "default_free", "parse_free"]


@dataclass(frozen=True)
class Free:
    """One free key and its box ``[lo, hi]`` (the key's units)."""

    key: str
    lo: float
    hi: float

    @property
    def log(self):
        """Whether the box is searched on a log scale (``lo > 0``)."""
        return self.lo > 0

    @property
    def bounds(self):
        """The box in search coordinates (``log10`` of the value on a log scale)."""
        return (math.log10(self.lo), math.log10(self.hi)) if self.log else (self.lo, self.hi)

    def value(self, z):
        """The key's value at search coordinate ``z``, clipped to the box."""
        v = 10.0 ** float(z) if self.log else float(z)
        return float(min(self.hi, max(self.lo, v)))


#: The default free gains of each built-in controller (keys under ``controllers.<name>.``) and
#: their boxes. NDO-SMC: the attitude observer (whose range decides survival under the paper's
#: faults) and the position sliding surface; SMC: its position surface and its fixed-time
#: attitude gains (its only means against the attitude disturbance); PID: the six gains of the
#: position and attitude loops.
DEFAULT_FREE = {
    "ndo-smc": (("observer.attitude.R", 1.0, 1000.0), ("observer.attitude.a1", 0.1, 30.0),
                ("observer.attitude.a2", 0.1, 30.0), ("observer.attitude.w1", 0.1, 100.0),
                ("observer.attitude.w2", 0.1, 100.0), ("position.eps", 0.05, 5.0),
                ("position.eta", 0.1, 10.0), ("position.c", 0.2, 10.0)),
    "smc": (("position.eps", 0.05, 5.0), ("position.eta", 0.1, 10.0), ("position.c", 0.2, 10.0),
            ("attitude.c", 0.2, 20.0), ("attitude.k1", 0.1, 100.0),
            ("attitude.k2", 0.1, 100.0)),
    "pid": (("position.kp", 0.4, 40.0), ("position.ki", 0.1, 20.0), ("position.kd", 0.3, 30.0),
            ("attitude.kp", 15.0, 1500.0), ("attitude.ki", 10.0, 2500.0),
            ("attitude.kd", 2.0, 200.0)),
}


def default_free(controller):
    """The :data:`DEFAULT_FREE` keys of ``controller`` as :class:`Free` entries.

    Raises
    ------
    ConfigError
        For a controller without defaults (name its keys with ``--free``).
    """
    if controller not in DEFAULT_FREE:
        raise ConfigError([f"--free: controller {line_safe(controller)} has no default free "
                           f"gains (defaults exist for {', '.join(DEFAULT_FREE)}); name them "
                           "with --free KEY=[lo,hi]"])
    return tuple(Free(f"controllers.{controller}.{k}", lo, hi)
                 for k, lo, hi in DEFAULT_FREE[controller])


def parse_free(items, base):
    """``--free KEY=[lo,hi]`` items as :class:`Free` entries, validated against ``base``.

    Parameters
    ----------
    items : sequence of str
    base : dict
        The scenario table the keys must exist in (both ends of each box must be valid values
        of the key).

    Raises
    ------
    ConfigError
        One line per problem (``--free: KEY: message``).
    """
    import tomllib

    free, problems, seen = [], [], []
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        where = f"--free: {line_safe(key or item)}"
        try:
            tokens = parse_key(key)
        except ValueError as exc:
            problems.append(f"{where}: {exc}")
            continue
        try:
            box = tomllib.loads(f"v = {text}")["v"] if sep else None
        except tomllib.TOMLDecodeError:
            box = None
        if (not isinstance(box, list) or len(box) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           and math.isfinite(v) for v in box) or not box[0] < box[1]):
            problems.append(f"{where}: must be KEY=[lo,hi] with finite lo < hi "
                            f"(got {format_value(text.strip())})")
            continue
        overlap = [k for k, t in seen if t[:min(len(t), len(tokens))]
                   == tokens[:min(len(t), len(tokens))]]
        if overlap:
            problems.append(f"{where}: frees what --free {line_safe(overlap[0])} frees: "
                            "keep one")
            continue
        bad = []
        for v in box:
            try:
                found = check(Scenario, case_table(base, [key], [float(v)], base.get("seed", 0)))
            except KeyError as exc:
                found = [(key, str(exc.args[0]))]
            bad += found
        if bad:
            problems.append(f"{where}: {bad[0][0]}: {bad[0][1]}")
            continue
        seen.append((key, tokens))
        free.append(Free(key, float(box[0]), float(box[1])))
    if problems:
        raise ConfigError(problems)
    return tuple(free)
