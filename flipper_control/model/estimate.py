"""Both flippers through the model at once: what the estimator publishes (plain Python)."""

from dataclasses import dataclass

import numpy as np

from flipper_control.model.evaluate import evaluate, OperatingPoint
from flipper_control.model.geometry import Geometry
from flipper_control.model.hydro import MAX_SWING_RATE_RAD_S
from flipper_control.model.kinematics import checked_servo


@dataclass
class FlipperPairEstimate:
    left: dict
    right: dict
    total_thrust: float
    total_drag: float
    net_force: float
    yaw_moment: float


def _side(point: OperatingPoint, index: int, sign: float) -> dict:
    values = {name: np.asarray(value)[index] for name, value in vars(point).items()}
    values['toe_angles'] = sign * values['toe_angles']  # the right flipper mirrors the left
    return {k: (v.tolist() if np.ndim(v) else float(v)) for k, v in values.items()}


def estimate_pair(geometry: Geometry, servo_angles: tuple[float, float],
                  swing_rates: tuple[float, float], water_speed: float) -> FlipperPairEstimate:
    """Model both sides (servo angles rad, swing rates rad/s, water Va m/s) in one call.

    Thrust is counted forward while the swing pushes (positive rate) and backward while it
    recovers; yaw moment = (right - left net force) x lateral offset (+ turns left).
    """
    servo = checked_servo(geometry, servo_angles)
    rates = np.clip(np.asarray(swing_rates, dtype=float), -MAX_SWING_RATE_RAD_S,
                    MAX_SWING_RATE_RAD_S)
    point = evaluate(geometry, servo, rates, water_speed)
    left, right = _side(point, 0, 1.0), _side(point, 1, -1.0)
    net = np.asarray(point.thrust) - np.asarray(point.drag)
    return FlipperPairEstimate(
        left, right, float(np.sum(point.thrust)), float(np.sum(point.drag)), float(net.sum()),
        float((net[1] - net[0]) * geometry.body.flipper_lateral_offset_m))
