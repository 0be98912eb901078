"""The one definition of the state, input and channel layouts (layer L1).

Everything else indexes states by these names, never by bare numbers.
"""

from ..layout import Layout

__all__ = [
    "STATE", "STATE_NAMES", "N_STATES", "STATE_INDEX",
    "INPUT_NAMES", "N_INPUTS", "CHANNELS", "N_CHANNELS", "CHANNEL_INDEX",
    "X", "Y", "Z", "ROLL", "PITCH", "YAW",
    "VX", "VY", "VZ", "ROLL_RATE", "PITCH_RATE", "YAW_RATE",
]

#: Plant state: inertial position (m), Euler angles ZYX (rad), their time derivatives.
STATE_NAMES = (
    "x", "y", "z", "roll", "pitch", "yaw",
    "vx", "vy", "vz", "roll_rate", "pitch_rate", "yaw_rate",
)
#: The state layout: ``STATE.at.roll`` is the index of roll.
STATE = Layout(STATE_NAMES)
N_STATES = len(STATE_NAMES)
STATE_INDEX = {name: i for i, name in enumerate(STATE_NAMES)}

X, Y, Z, ROLL, PITCH, YAW = range(6)
VX, VY, VZ, ROLL_RATE, PITCH_RATE, YAW_RATE = range(6, 12)

#: Actuator inputs: total thrust u1 (N) and the roll, pitch, yaw moments u2..u4 (N*m).
INPUT_NAMES = ("u1", "u2", "u3", "u4")
N_INPUTS = len(INPUT_NAMES)

#: The six second-order channels; channel i has position STATE i and rate STATE i + 6.
CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")
N_CHANNELS = len(CHANNELS)
CHANNEL_INDEX = {name: i for i, name in enumerate(CHANNELS)}
