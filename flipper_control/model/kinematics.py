"""Servo angle -> toe angles -> spread angles (section 3.1), and the inverse.

The gear train turns toes a and f with the servo (Wa = Wt, Wf = -Wt) and toes b and e at
1/gear_ratio of it (Wb = Wt/1.5625, We = -Wt/1.5625); toe c is fixed. Toe angles are
signed rotations from the closed pose, a and b to one side of c, e and f to the other.
The right flipper mirrors the left: its signs are flipped, every magnitude is equal.
"""

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flipper_control.model.errors import checked_array, ModelError
from flipper_control.model.geometry import Geometry

SIDES = ('left', 'right')
# Toes a and f turn with the servo, one to each side: the total spread is twice the servo
# angle (servo 0-90 deg gives a 0-180 deg fan). The one owner of that factor.
SPREAD_PER_SERVO = 2.0
# The spread servo's travel, 0..90 deg: the one range every config is checked against (the
# geometry schema's servo_range_rad limit and the calibration's spread joints; a test ties
# the schema's number to this).
SERVO_TRAVEL_RAD = (0.0, np.pi / 2)


def servo_of_spread(spread: ArrayLike) -> NDArray[np.float64]:
    """Return the servo angle (rad) of a total spread (rad), unchecked (the driver clamps)."""
    return np.asarray(spread, dtype=np.float64) / SPREAD_PER_SERVO


def checked_servo(geometry: Geometry, servo_angle: ArrayLike) -> NDArray[np.float64]:
    """Validate a servo angle (rad) against the configured servo range."""
    return checked_array('servo_angle', servo_angle, geometry.servo_min, geometry.servo_max)


def _side_sign(side: str) -> float:
    if side not in SIDES:
        raise ModelError(f'side must be one of {SIDES}, got {side!r}')
    return 1.0 if side == 'left' else -1.0


def toe_angles(geometry: Geometry, servo_angle: ArrayLike, side: str = 'left') -> NDArray:
    """Rotation (rad) of toes a, b, e, f; shape (..., 4)."""
    theta = checked_servo(geometry, servo_angle)
    inner = theta / geometry.gear_ratio
    return _side_sign(side) * np.stack([theta, inner, -inner, -theta], axis=-1)


def spread_angle(geometry: Geometry, servo_angle: ArrayLike) -> NDArray:
    """Total spread (rad) between toes a and f: the paper's thetaz, twice the servo angle."""
    return SPREAD_PER_SERVO * checked_servo(geometry, servo_angle)


def sub_spread_angles(geometry: Geometry, servo_angle: ArrayLike) -> NDArray:
    """Spread (rad) of sub-flippers 1 (a-b), 2 (b-c), 3 (c-e), 4 (e-f); shape (..., 4)."""
    theta = checked_servo(geometry, servo_angle)
    inner = theta / geometry.gear_ratio
    return np.stack([theta - inner, inner, inner, theta - inner], axis=-1)


def servo_from_spread(geometry: Geometry, spread: ArrayLike) -> NDArray:
    """Inverse kinematics: the servo angle (rad) that gives a total spread (rad)."""
    checked = checked_array('spread_angle', spread, SPREAD_PER_SERVO * geometry.servo_min,
                            SPREAD_PER_SERVO * geometry.servo_max)
    return servo_of_spread(checked)
