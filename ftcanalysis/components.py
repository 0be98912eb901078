"""The component contract: what a controller declares so that the toolkit can run it (layer L3).

This module is the public surface for writing a component; a component file imports only from
here (and from numpy / numba / python-control). The contract of a **controller**, modelled on
scipy's ``solve_ivp`` methods (a numbered list, not an abstract base full of stubs):

1. ``name`` and ``description``: the command-line name and one line for ``ftc controllers``.
2. ``Params``: a frozen dataclass whose fields are made with :func:`param` (unit, range,
   description). They are the keys of the scenario table ``[controllers.<name>]``, validated like
   every other key; ``param_layout`` (default ``Layout.of(Params)``) is the vector the compiled
   step receives and ``pack(scenario)`` (default: the scenario's ``Params`` instance packed)
   fills it; override both to hand the step derived numbers (gains computed in Python).
3. ``state``: a :class:`Layout` of the controller's own state. It is zero at ``t = 0``; a
   controller that starts otherwise keeps a flag in its state. Optional ``work``: a
   :class:`Layout` of scratch slots that ``step`` finds after the state in the same array
   (``state[cls.state.size + i]``), for loops over arrays that LLVM vectorises (an array
   allocated in ``step`` costs more than it saves); they are not state (reference solvers do
   not integrate them, :func:`ftcanalysis.simulator.closed_loop_step`) and hold nothing
   between calls.
4. ``outputs``: a :class:`Layout` that contains :data:`REQUIRED_OUTPUTS` (the commanded inputs
   ``U1..U4`` in N and N*m, the attitude references ``roll_cmd, pitch_cmd, yaw_cmd`` in rad that
   the attitude metrics are taken against). Optional names with a meaning for the toolkit:
   ``bU_<channel>`` (the virtual control of each channel in m/s^2 or rad/s^2; the traced lumped
   disturbance ``D`` is taken against it), ``s_<channel>`` (sliding variables) and
   ``Dhat_<channel>`` (disturbance estimates). Every output becomes a trace column.
5. ``step``: a compiled function (:func:`njit`)
   ``step(t, y, ref, state, params, vehicle, dt, out)`` called at each control instant:
   ``t`` (s), ``y`` the measured plant state (:data:`STATE`), ``ref`` the reference
   (:data:`REFERENCE`), ``state`` (updated in place, advanced by ``dt``), ``params`` (the
   ``param_layout`` vector), ``vehicle`` (:data:`VEHICLE`), ``dt`` the control period (s) and
   ``out`` (written in place, the ``outputs`` layout). It must not allocate per call if speed
   matters, and must not keep state anywhere else.
6. Optional ``linearize(scenario, channel)``: the law of one channel at hover in regulation form,
   as a :class:`LinearLaw` with inputs ``(q, q')`` and output ``b U`` (acceleration units), or
   None. ``linear_tracker(scenario, channel)`` (attitude channels, inputs ``r, r', r'', q, q'``)
   and ``capacity(scenario, channel)`` (largest constant lumped disturbance the law can supply)
   refine ``ftc linear``'s ``rho_min`` numbers. A controller without them is reported as
   "no linear model", never analysed as another controller.
7. Optional ``sources``: extra files whose change must invalidate the compiled kernel (the files
   of the class and of ``step`` are always included).

Register it with :func:`ftcanalysis.register_controller`, from a ``--plugin PATH.py`` file, or
from the entry-point group ``ftcanalysis.controllers`` of an installed package.
"""

import dataclasses
import functools
import inspect
from typing import NamedTuple

import numpy as np

from ._jit import njit
from .layout import Layout
from .model.dynamics import VEHICLE, drift_terms
from .model.state import CHANNELS, STATE
from .params import param
from .trajectory import REFERENCE

__all__ = ["Controller", "LinearLaw", "Layout", "njit", "param", "REQUIRED_OUTPUTS", "STATE",
           "REFERENCE", "VEHICLE", "CHANNELS", "check_controller", "drift_terms"]

# STATE: the plant state (m, rad, m/s, rad/s), ``STATE.at.x`` ... ``STATE.at.yaw_rate``;
# VEHICLE: the vehicle vector every step receives, ``VEHICLE.at.mass``, ``.g``, ``.Ix`` ... ``.K6``;
# REFERENCE: ``REFERENCE.at.x`` ... ``.az``, ``.yaw``, ``.yaw_rate``, ``.yaw_acc``.
#: Outputs every controller has.
REQUIRED_OUTPUTS = ("U1", "U2", "U3", "U4", "roll_cmd", "pitch_cmd", "yaw_cmd")


class LinearLaw(NamedTuple):
    """A linear law ``x' = A x + B v``, ``U = C x + D v`` (numpy arrays; ``states`` names x)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple = ()

    @classmethod
    def static(cls, D):
        """A law without states, ``U = D v`` (``D`` of shape ``(1, inputs)``)."""
        D = np.atleast_2d(np.asarray(D, dtype=float))
        return cls(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((1, 0)), D)


@functools.lru_cache(maxsize=None)
def _params_layout(params_cls):
    return Layout.of(params_cls)


class Controller:
    """Base of controller components (see the module docstring for the contract).

    Subclasses set class attributes; nothing is instantiated.
    """

    name = None
    description = ""
    Params = None
    state = Layout(())
    work = Layout(())
    outputs = None
    step = None
    sources = ()

    @classmethod
    def params(cls, scenario):
        """The scenario's ``Params`` of this controller."""
        return scenario.controllers[cls.name]

    @classmethod
    def layout(cls):
        """Layout of the vector handed to ``step`` (``Layout.of(Params)`` unless overridden)."""
        return _params_layout(cls.Params)

    @classmethod
    def pack(cls, scenario):
        """The ``params`` vector of a scenario's run (shape ``(layout().size,)``)."""
        return cls.layout().pack(cls.params(scenario))

    linearize = None
    linear_tracker = None
    capacity = None

    @classmethod
    def source_files(cls):
        """Files whose content keys this controller's compiled kernels."""
        files = {inspect.getfile(cls), inspect.getfile(cls.step.py_func)}
        return tuple(sorted(files | {str(s) for s in cls.sources}))


def check_controller(cls):
    """Problems of a controller class against the contract (list of str, empty when it fits)."""
    problems = []
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        return [f"{cls!r} is not a subclass of ftcanalysis.components.Controller"]
    label = cls.__name__
    if not isinstance(cls.name, str) or not cls.name.strip() or any(
            c in cls.name for c in " ,.[]=\"'") or not cls.name.isprintable():
        problems.append(f"{label}.name must be a non-empty name without spaces, commas, dots, "
                        f"brackets or quotes (got {cls.name!r})")
    if not isinstance(cls.description, str):
        problems.append(f"{label}.description must be a string")
    if not (dataclasses.is_dataclass(cls.Params) and isinstance(cls.Params, type)
            and cls.Params.__dataclass_params__.frozen):
        problems.append(f"{label}.Params must be a frozen dataclass")
    if not isinstance(cls.state, Layout):
        problems.append(f"{label}.state must be a Layout")
    if not isinstance(cls.work, Layout):
        problems.append(f"{label}.work must be a Layout")
    if not isinstance(cls.outputs, Layout):
        problems.append(f"{label}.outputs must be a Layout")
    else:
        missing = [n for n in REQUIRED_OUTPUTS if n not in cls.outputs]
        if missing:
            problems.append(f"{label}.outputs lacks {', '.join(missing)}")
    if not hasattr(cls.step, "py_func"):
        problems.append(f"{label}.step must be a compiled function (ftcanalysis.components.njit)")
    if not problems:
        try:
            layout = cls.layout()
            if not isinstance(layout, Layout):
                problems.append(f"{label}.layout() must return a Layout")
        except Exception as exc:  # noqa: BLE001 - reported as a contract problem
            problems.append(f"{label}.layout() fails: {exc.__class__.__name__}: {exc}")
    return problems
