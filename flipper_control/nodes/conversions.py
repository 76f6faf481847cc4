"""Plain gait and model objects <-> flipper_interfaces_msgs messages."""

from geometry_msgs.msg import Vector3Stamped

from flipper_control.gait.machine import SideCommand
from flipper_control.gait.params import FIELDS, Gait
from flipper_control.model.hydro import incident_water_speed, MAX_WATER_SPEED_M_S
from flipper_control.robot.description import BASE_FRAME
from flipper_interfaces_msgs.msg import FlipperSide, GaitParams


def gait_from_msg(message: GaitParams) -> Gait:
    return Gait(mode=message.mode, preset=message.preset,
                **{name: float(getattr(message, name)) for name in FIELDS})


def gait_to_msg(gait: Gait) -> GaitParams:
    return GaitParams(mode=gait.mode, preset=gait.preset,
                      **{name: float(getattr(gait, name)) for name in FIELDS})


def side_to_msg(side: SideCommand, message: FlipperSide | None = None) -> FlipperSide:
    """Fill message (a 50 Hz publisher reuses its own), or a new one."""
    message = FlipperSide() if message is None else message
    message.spread_angle, message.swing_angle = side.spread, side.swing
    message.swing_velocity = side.swing_velocity
    return message


def water_speed_from_msg(message: Vector3Stamped, base_frame: str) -> tuple[float | None, str]:
    """Va (m/s) of a water_current message, or None and why it cannot be used.

    The current is taken in the robot's frame only: its base_link (prefixed or not) or an
    empty frame_id; any other frame is refused rather than used untransformed.
    """
    frame = message.header.frame_id
    if frame not in ('', BASE_FRAME, base_frame):
        return None, (f"frame {frame!r} is not {base_frame!r} (or ''); no transform is "
                      'applied')
    speed = incident_water_speed(message.vector.x)
    if speed is None:
        return None, f'NaN, inf or beyond {MAX_WATER_SPEED_M_S:g} m/s'
    return speed, ''
