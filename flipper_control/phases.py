"""The stroke phases, for the plain-Python cores: FlipperCommand.PHASE_* is the contract.

test_interfaces.py checks these values against the message constants, so the cores need
no rclpy or message import and the wire cannot drift from them.
"""

from enum import IntEnum


class Phase(IntEnum):
    IDLE = 0
    PUSH = 1
    GLIDE = 2
    RECOVER = 3
    HOLD = 4


SWIMMING = (Phase.PUSH, Phase.GLIDE, Phase.RECOVER)   # the stroke, in order


def phase_name(value: int) -> str:
    """Return the phase's name, or 'phase <n>' for a value outside the contract."""
    return Phase(value).name if value in Phase._value2member_map_ else f'phase {value}'
