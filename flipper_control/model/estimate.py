"""Both flippers through the model at once: what the estimator publishes (plain Python)."""

from dataclasses import dataclass

import numpy as np

from flipper_control.model.evaluate import evaluate, ModelTable, OperatingPoint
from flipper_control.model.geometry import Geometry
from flipper_control.model.hydro import MAX_SWING_RATE_RAD_S
from flipper_control.model.kinematics import checked_servo, SIDES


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


def _pair(left: dict, right: dict, arm: float) -> FlipperPairEstimate:
    """Sum the sides; yaw moment = (right - left net force) x lateral offset (+ turns left)."""
    left_net, right_net = left['thrust'] - left['drag'], right['thrust'] - right['drag']
    return FlipperPairEstimate(left, right, left['thrust'] + right['thrust'],
                               left['drag'] + right['drag'], left_net + right_net,
                               (right_net - left_net) * arm)


def table_estimate_pair(table: ModelTable, servo_angles: tuple[float, float],
                        swing_rates: tuple[float, float],
                        flows: tuple[float, float]) -> FlipperPairEstimate:
    """estimate_pair on the table: the same fields, interpolated (about 30x faster).

    The estimator's default: its interpolation error (docs/model.md) is far below what the
    servo feedback resolves.
    """
    sides = [table.side_estimate(float(servo), min(max(float(rate), -MAX_SWING_RATE_RAD_S),
                                                   MAX_SWING_RATE_RAD_S), flow, side)
             for servo, rate, flow, side in zip(servo_angles, swing_rates, flows, SIDES)]
    return _pair(*sides, table.geometry.body.flipper_lateral_offset_m)


def estimate_pair(geometry: Geometry, servo_angles: tuple[float, float],
                  swing_rates: tuple[float, float],
                  flows: tuple[float, float]) -> FlipperPairEstimate:
    """Model both sides (servo angles rad, swing rates rad/s, flows m/s) in one call.

    flows: the water each flipper meets (model/body.SwimmingBody.flows; the current alone
    for a body at rest). Thrust is counted forward while the swing pushes (positive rate)
    and backward while it recovers.
    """
    servo = checked_servo(geometry, servo_angles)
    rates = np.clip(np.asarray(swing_rates, dtype=float), -MAX_SWING_RATE_RAD_S,
                    MAX_SWING_RATE_RAD_S)
    point = evaluate(geometry, servo, rates, np.asarray(flows, dtype=float))
    return _pair(_side(point, 0, 1.0), _side(point, 1, -1.0),
                 geometry.body.flipper_lateral_offset_m)
