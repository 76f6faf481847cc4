"""cmd_vel and water_current -> gait changes, through the flipper model.

cmd_vel: linear.x (m/s) picks the push velocity whose predicted steady speed (stroke
model, the base gait's spreads) is linear.x; angular.z (rad/s) picks the left/right spread
difference whose predicted yaw rate is angular.z (right wider turns left, + yaw). Both are
monotonic tables computed once from the model and inverted by interpolation, clipped to
what the servos can do. A zero twist stops (at the safe point).

water_current: when the water comes faster than the swing speed UM = omega r_omega, the
flipper makes no net thrust (drag takes it all, eq. 23). As the paper's flowing-water tests
do, raise the push velocity above Va / r_omega (within the servo limit) and, if that is not
enough, widen both spreads to at least flow_spread.
"""

from dataclasses import dataclass
import math

import numpy as np

from flipper_control.gait.params import Gait, GaitLimits, MODE_STOP, MODE_SWIM
from flipper_control.model.geometry import Geometry
from flipper_control.model.stroke import predict_swim

FLOW_MARGIN = 1.2                 # UM target = 1.2 Va
FLOW_SPREAD = math.radians(145)   # the paper's widened spread in flowing water
TABLE_POINTS = 9
TWIST_DEADBAND = 1e-3


def _stroke(gait: Gait, left: float, right: float, push: float) -> Gait:
    return gait.with_values(left_spread=left, right_spread=right, push_velocity=push)


@dataclass
class TwistMap:
    """Inverse model tables for one base gait."""

    push_velocities: np.ndarray
    speeds: np.ndarray
    differences: np.ndarray
    yaw_rates: np.ndarray

    @classmethod
    def build(cls, geometry: Geometry, base: Gait, limits: GaitLimits) -> 'TwistMap':
        pushes = np.linspace(0.5, limits.max_swing_velocity, TABLE_POINTS)
        spread = max(base.left_spread, base.right_spread)
        speeds = np.array([predict_swim(geometry, _stroke(base, spread, spread, w), 3)
                           .mean_velocity_last_stroke for w in pushes])
        differences = np.linspace(-spread, spread, TABLE_POINTS)
        yaws = np.array([predict_swim(geometry, _stroke(
            base, spread - max(d, 0.0), spread + min(d, 0.0), base.push_velocity), 2).yaw_rate
            for d in differences])
        return cls(pushes, np.maximum.accumulate(speeds), differences, yaws)

    def gait_for(self, base: Gait, linear_x: float, angular_z: float) -> Gait:
        """Return the gait for a twist; zero twist is STOP."""
        if abs(linear_x) < TWIST_DEADBAND and abs(angular_z) < TWIST_DEADBAND:
            return base.with_values(mode=MODE_STOP)
        push = float(np.interp(max(linear_x, 0.0), self.speeds, self.push_velocities))
        difference = float(np.interp(angular_z, self.yaw_rates, self.differences))
        spread = max(base.left_spread, base.right_spread)
        return base.with_values(mode=MODE_SWIM, push_velocity=push, preset='',
                                left_spread=spread - max(difference, 0.0),
                                right_spread=spread + min(difference, 0.0))


def adapt_to_current(gait: Gait, water_speed: float, geometry: Geometry,
                     limits: GaitLimits) -> tuple[Gait, str]:
    """Raise push velocity and widen the spread when the water outruns the swing (eq. 23)."""
    if gait.mode != MODE_SWIM or not math.isfinite(water_speed) or water_speed <= 0:
        return gait, ''
    um = gait.push_velocity * geometry.swing_radius
    if water_speed < um:
        return gait, ''
    wanted = FLOW_MARGIN * water_speed / geometry.swing_radius
    push = min(wanted, limits.max_swing_velocity)
    adapted = gait.with_values(push_velocity=max(push, gait.push_velocity))
    note = (f'water {water_speed:.3g} m/s >= UM {um:.3g} m/s: push_velocity '
            f'{gait.push_velocity:.3g} -> {adapted.push_velocity:.3g} rad/s')
    if push < wanted:
        adapted = adapted.with_values(left_spread=max(gait.left_spread, FLOW_SPREAD),
                                      right_spread=max(gait.right_spread, FLOW_SPREAD))
        note += (f' (servo limit {limits.max_swing_velocity:.3g} rad/s), spread widened to '
                 f'{math.degrees(adapted.left_spread):.0f}/'
                 f'{math.degrees(adapted.right_spread):.0f} deg')
    return adapted, note
