"""The cascade the built-in controllers share: position loop -> allocation -> command filter ->
attitude loop (layer L3).

1. The position law gives virtual accelerations ``U_x, U_y, U_z`` (``U_z`` with ``g``).
2. :func:`~ftcanalysis.controllers.allocation.allocate` gives the thrust ``U1`` and the raw
   desired roll and pitch.
3. :func:`attitude_references` filters them (second-order command filter, started at the
   measured attitude with zero rate, so a level vehicle at rest is first asked to stay level)
   into references with their first two derivatives; yaw comes from the trajectory.
4. The attitude law gives ``b U`` of each angle; the moments are ``U_i = I_i b U``.

A cascade controller's state starts with :data:`FILTER_STATE`, its parameters with
:data:`FILTER_PARAMS` and its outputs with :data:`CASCADE_OUTPUTS`.
"""

import functools

from .._jit import njit
from ..components import REQUIRED_OUTPUTS, Controller, Layout
from ..model.state import CHANNELS
from ..params import CommandFilter
from ..trajectory import REFERENCE
from .allocation import filter_output, filter_update

__all__ = ["FILTER_STATE", "FILTER_PARAMS", "CASCADE_OUTPUTS", "attitude_references",
           "cascade_layout", "CascadeController"]

#: Command-filter state: whether the filter has started, then value and rate of roll and pitch.
FILTER_STATE = Layout(("started", "roll_f", "roll_f_rate", "pitch_f", "pitch_f_rate"))
#: The ``[command_filter]`` table of the scenario, first in every cascade controller's vector.
FILTER_PARAMS = Layout.of(CommandFilter, "filter_")
#: Outputs of every cascade controller: the required ones and the virtual controls ``bU_*``.
CASCADE_OUTPUTS = Layout(REQUIRED_OUTPUTS + tuple(f"bU_{c}" for c in CHANNELS))

_F = FILTER_STATE.at
_R = REFERENCE.at


@functools.lru_cache(maxsize=None)
def cascade_layout(params_cls):
    """Parameter layout of a cascade controller: the command filter, then ``params_cls``."""
    return FILTER_PARAMS + Layout.of(params_cls)


class CascadeController(Controller):
    """A controller on this cascade: its gains vector is the command filter, then ``Params``."""

    @classmethod
    def layout(cls):
        return cascade_layout(cls.Params)

    @classmethod
    def pack(cls, scenario):
        """The command filter's and ``Params``' values (a subclass that extends ``layout()``
        appends its derived numbers to these)."""
        return cascade_layout(cls.Params).pack(scenario.command_filter, cls.params(scenario))


@njit(inline="always")
def attitude_references(roll_raw, pitch_raw, roll, pitch, ref, cs, omega, zeta, dt):
    """Filtered attitude references; advances the filter state (``cs[:FILTER_STATE.size]``).

    At the first call the filter starts at the measured ``roll`` and ``pitch`` (rad) with zero
    rate. (They are passed as numbers: passing the state array here cost about 15 % of the
    kernel's throughput.)

    Returns
    -------
    value, rate, acceleration : tuple of 3 float each
        Roll, pitch (filtered) and yaw (from ``ref``): rad, rad/s, rad/s^2.
    """
    if cs[_F.started] == 0.0:
        cs[_F.roll_f], cs[_F.roll_f_rate] = roll, 0.0
        cs[_F.pitch_f], cs[_F.pitch_f_rate] = pitch, 0.0
        cs[_F.started] = 1.0
    rv, rr = cs[_F.roll_f], cs[_F.roll_f_rate]
    ra = filter_output(roll_raw, rv, rr, omega, zeta)
    cs[_F.roll_f], cs[_F.roll_f_rate] = filter_update(rv, rr, ra, dt)
    pv, pr = cs[_F.pitch_f], cs[_F.pitch_f_rate]
    pa = filter_output(pitch_raw, pv, pr, omega, zeta)
    cs[_F.pitch_f], cs[_F.pitch_f_rate] = filter_update(pv, pr, pa, dt)
    return ((rv, pv, ref[_R.yaw]), (rr, pr, ref[_R.yaw_rate]), (ra, pa, ref[_R.yaw_acc]))
