"""The whole model at an operating point, exact (vectorised) or from a precomputed table.

Field names equal those of flipper_interfaces_msgs/FlipperSideEstimate, so the estimator
copies them across and `flipper_model eval --json` prints them (SI units).
"""

from bisect import bisect_right
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flipper_control.model.area import sub_areas, tip_gaps
from flipper_control.model.errors import checked_array
from flipper_control.model.geometry import Geometry
from flipper_control.model.hydro import (
    hydrodynamics,
    MAX_SWING_RATE_RAD_S,
    MAX_WATER_SPEED_M_S,
    PointHydro,
)
from flipper_control.model.kinematics import (
    checked_servo,
    SIDES,
    spread_angle,
    SPREAD_PER_SERVO,
    toe_angles,
)
from flipper_control.model.membrane import design_initial_lengths, membrane_state


@dataclass
class OperatingPoint:
    servo_angle: NDArray
    spread_angle: NDArray
    toe_angles: NDArray
    sub_areas: NDArray
    area: NDArray
    tip_gaps: NDArray
    membrane_tension: NDArray
    servo_torque_required: NDArray
    servo_torque_margin: NDArray
    swing_speed: NDArray
    thrust: NDArray
    drag: NDArray
    reynolds: NDArray

    def as_dict(self) -> dict:
        """Plain floats and lists (JSON-ready)."""
        return {k: np.asarray(v).tolist() for k, v in asdict(self).items()}


def evaluate(geometry: Geometry, servo_angle: ArrayLike, omega: ArrayLike = 0.0,
             water_speed: ArrayLike = 0.0, side: str = 'left') -> OperatingPoint:
    """Every model quantity at servo angle (rad), swing rate omega (rad/s), water Va (m/s)."""
    theta = checked_servo(geometry, servo_angle)
    areas = sub_areas(geometry, theta)
    area = areas.sum(axis=-1)
    membrane = membrane_state(geometry, theta)
    hydro = hydrodynamics(geometry, area, omega, water_speed)
    return OperatingPoint(
        servo_angle=theta, spread_angle=spread_angle(geometry, theta),
        toe_angles=toe_angles(geometry, theta, side), sub_areas=areas, area=area,
        tip_gaps=tip_gaps(geometry, theta), membrane_tension=membrane.tension,
        servo_torque_required=membrane.torque_required,
        servo_torque_margin=membrane.torque_margin, swing_speed=hydro.swing_speed,
        thrust=hydro.thrust, drag=hydro.drag, reynolds=hydro.reynolds)


class ModelTable:
    """The geometric part of the model sampled over the servo range, for the control path.

    Areas, gaps, tension and torque depend on the servo angle alone, so they are tabulated
    once and linearly interpolated; the hydrodynamics stay exact. The interpolation error is
    measured by bench/model_bench.py, bounded by test_model.py and stated in docs/model.md.
    """

    def __init__(self, geometry: Geometry, samples: int = 4097) -> None:
        self.geometry = geometry
        self.grid = np.linspace(geometry.servo_min, geometry.servo_max, samples)
        lengths = design_initial_lengths(geometry)
        membrane = membrane_state(geometry, self.grid, lengths)
        self.sub_areas = sub_areas(geometry, self.grid)
        self.area = self.sub_areas.sum(axis=-1)
        self.tip_gaps = tip_gaps(geometry, self.grid)
        self.torque = membrane.torque_required
        self.tension = membrane.tension
        self._grid_list = self.grid.tolist()
        self._area_list = self.area.tolist()
        # One flat row per sample: 4 sub-areas, 4 tip gaps, 4 tensions, the torque, so that
        # side_estimate interpolates them all in one pass (the estimator's per-message cost).
        self._rows = np.column_stack([self.sub_areas, self.tip_gaps, self.tension,
                                      self.torque]).tolist()
        self._toe_rates = {side: toe_angles(geometry, 1.0, side).tolist() for side in SIDES}
        self._step = (geometry.servo_max - geometry.servo_min) / (samples - 1)
        self._hydro = PointHydro(geometry).forces

    def area_at(self, servo_angle: ArrayLike) -> NDArray:
        """Interpolated total area (m^2), vectorised."""
        return np.interp(checked_servo(self.geometry, servo_angle), self.grid, self.area)

    def forces(self, servo_angle: ArrayLike, omega: ArrayLike,
               water_speed: ArrayLike = 0.0) -> tuple[NDArray, NDArray, NDArray]:
        """(area, thrust, drag) for arrays: tabulated area, exact hydrodynamics."""
        area = self.area_at(servo_angle)
        hydro = hydrodynamics(self.geometry, area, omega, water_speed)
        return area, hydro.thrust, hydro.drag

    def _locate(self, servo_angle: float, omega: float, water_speed: float) -> tuple[int, float]:
        """Check one point (the standard messages) and find its grid cell and fraction."""
        geometry = self.geometry
        if not geometry.servo_min <= servo_angle <= geometry.servo_max:
            checked_servo(geometry, servo_angle)  # raises with the standard message
        if not (abs(omega) <= MAX_SWING_RATE_RAD_S and abs(water_speed) <= MAX_WATER_SPEED_M_S):
            checked_array('omega', omega, -MAX_SWING_RATE_RAD_S, MAX_SWING_RATE_RAD_S)
            checked_array('water_speed', water_speed, -MAX_WATER_SPEED_M_S, MAX_WATER_SPEED_M_S)
        index = min(bisect_right(self._grid_list, servo_angle) - 1, len(self._grid_list) - 2)
        return index, (servo_angle - self._grid_list[index]) / self._step

    def scalar_forces(self, servo_angle: float, omega: float,
                      water_speed: float = 0.0) -> tuple[float, float, float]:
        """(area, thrust, drag) for one point in plain Python (microseconds, no numpy)."""
        index, fraction = self._locate(servo_angle, omega, water_speed)
        area = self._area_list[index] * (1 - fraction) + self._area_list[index + 1] * fraction
        _, thrust, drag, _ = self._hydro(area, omega, water_speed)
        return area, thrust, drag

    def clipped_net_force(self, servo_angle: float, omega: float, flow: float = 0.0) -> float:
        """Net force thrust - drag (N) of a measured shaft, clipped into the model's domain.

        For a simulated body driven by servo shafts (the mock, and tests that re-drive it):
        a shaft may sit a hair beyond its travel, and a rate differentiated over a jittered
        step may exceed MAX_SWING_RATE_RAD_S; neither should stop the body. flow (m/s): the
        water the flipper meets (SwimmingBody.flows).
        """
        geometry = self.geometry
        servo = min(max(servo_angle, geometry.servo_min), geometry.servo_max)
        rate = min(max(omega, -MAX_SWING_RATE_RAD_S), MAX_SWING_RATE_RAD_S)
        flow = min(max(flow, -MAX_WATER_SPEED_M_S), MAX_WATER_SPEED_M_S)
        _, thrust, drag = self.scalar_forces(servo, rate, flow)
        return thrust - drag

    def side_estimate(self, servo_angle: float, omega: float, water_speed: float,
                      side: str) -> dict:
        """Every FlipperSideEstimate field for one side, interpolated (plain Python)."""
        index, fraction = self._locate(servo_angle, omega, water_speed)
        row = [a + (b - a) * fraction for a, b in zip(self._rows[index], self._rows[index + 1])]
        areas, torque = row[0:4], row[12]
        area = areas[0] + areas[1] + areas[2] + areas[3]
        um, thrust, drag, re = self._hydro(area, omega, water_speed)
        return {'servo_angle': servo_angle, 'spread_angle': SPREAD_PER_SERVO * servo_angle,
                'toe_angles': [rate * servo_angle for rate in self._toe_rates[side]],
                'sub_areas': areas, 'area': area, 'tip_gaps': row[4:8],
                'membrane_tension': row[8:12], 'servo_torque_required': torque,
                'servo_torque_margin': 1.0 - torque / self.geometry.rated_torque_nm,
                'swing_speed': um, 'thrust': thrust, 'drag': drag, 'reynolds': re}
