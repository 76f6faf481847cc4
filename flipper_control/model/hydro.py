"""Hydrodynamics of a flipper (section 4, eqs. 21-24).

  Fd = k CD rho S sin(gamma) Uw^2,   FM = k CD rho S sin(gamma) Ut^2,   UM = omega * r_omega
k = 1 as printed (force_form 'paper') or 1/2 (force_form 'textbook'). The speeds Ut (thrust)
and Uw (drag) depend on water.flow_form (flow_speeds); Re = rho U D / zeta.
"""

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flipper_control.model.errors import checked_array
from flipper_control.model.geometry import Geometry

MAX_SWING_RATE_RAD_S = 200.0
MAX_WATER_SPEED_M_S = 20.0


class Hydro(NamedTuple):
    swing_speed: NDArray   # UM (m/s)
    thrust: NDArray        # FM (N)
    drag: NDArray          # Fd (N)
    reynolds: NDArray


def incident_water_speed(velocity_x: float) -> float | None:
    """Va (m/s) from water_current's x (robot frame); None if NaN, inf or beyond the model.

    The incident flow of eq. 23 moves toward -x, backward, in the direction of the push;
    water moving forward counts as 0. A current beyond MAX_WATER_SPEED_M_S is no river.
    """
    if not math.isfinite(velocity_x) or abs(velocity_x) > MAX_WATER_SPEED_M_S:
        return None
    return max(-velocity_x, 0.0)


def swing_speed(geometry: Geometry, omega: ArrayLike) -> NDArray:
    """UM = omega * r_omega (m/s); omega in rad/s."""
    rate = checked_array('omega', omega, -MAX_SWING_RATE_RAD_S, MAX_SWING_RATE_RAD_S)
    return rate * geometry.swing_radius


def flow_speeds(flow_form: str, um: NDArray, va: NDArray) -> tuple[NDArray, NDArray]:
    """(Ut, Uw) >= 0 (m/s): the speeds of eq. 21's thrust and drag for swing UM in water Va.

    relative (default): the flipper's speed through the water, u = UM - Va, pushes forward
      while u > 0 and drags backward while u < 0, so the net force is zero at Va = UM as the
      paper's CFD (fig. 15c, appendix 4) and fig. 20(iii) show.
    literal: eqs. 21-23 as printed: thrust from UM alone, drag from Uw = Va - UM when
      Va >= UM; the net push force is then zero only at Va = 2 UM.
    In both, a recovering swing (UM < 0) gives one backward term, not a thrust and a drag.
    """
    if flow_form == 'relative':
        speed = um - va
        return np.maximum(speed, 0.0), np.maximum(-speed, 0.0)
    return np.maximum(um, 0.0), np.where(va >= um, va - um, 0.0)


def point_flow_speeds(flow_form: str, um: float, va: float) -> tuple[float, float]:
    """flow_speeds for one point in plain floats (the control path's table, no numpy)."""
    if flow_form == 'relative':
        speed = um - va
        return (speed, 0.0) if speed > 0.0 else (0.0, -speed)
    return max(um, 0.0), (va - um if va >= um else 0.0)


def reynolds(geometry: Geometry, speed: ArrayLike) -> NDArray:
    """Re = rho |U| D / zeta with D the maximum flipper width."""
    water = geometry.water
    return water.density_kg_m3 * np.abs(speed) * geometry.flipper_width / water.viscosity_pa_s


def drag_coefficient(geometry: Geometry, re: NDArray) -> NDArray:
    """CD = 1 below the Reynolds limit (the paper); the configured value above it."""
    water = geometry.water
    return np.where(re < water.reynolds_limit, water.drag_coefficient,
                    water.drag_coefficient_above_limit)


class PointHydro:
    """hydrodynamics for one point in plain floats: the control path and the body's loops.

    The flipper's speed through the water is its swing against the flow it meets: the
    current plus the body's own speed (model/body.SwimmingBody.flows), not the current alone.
    """

    def __init__(self, geometry: Geometry) -> None:
        water = geometry.water
        self.flow_form = water.flow_form
        self.swing_radius = geometry.swing_radius
        self.reynolds_limit = water.reynolds_limit
        force_scale = water.force_factor * water.density_kg_m3 * math.sin(
            water.incidence_angle_rad)
        self.scale_below = force_scale * water.drag_coefficient
        self.scale_above = force_scale * water.drag_coefficient_above_limit
        self.re_scale = water.density_kg_m3 * geometry.flipper_width / water.viscosity_pa_s

    def forces(self, area: float, omega: float,
               flow: float) -> tuple[float, float, float, float]:
        """(UM, thrust, drag, Re) of a flipper of area (m^2) at omega (rad/s) in flow (m/s)."""
        um = omega * self.swing_radius
        thrust_speed, drag_speed = point_flow_speeds(self.flow_form, um, flow)
        re = self.re_scale * max(abs(um), abs(flow))
        scale = (self.scale_below if re < self.reynolds_limit else self.scale_above) * area
        return um, scale * thrust_speed**2, scale * drag_speed**2, re

    def net_force(self, area: float, omega: float, flow: float) -> float:
        """Thrust - drag (N) of forces()."""
        _, thrust, drag, _ = self.forces(area, omega, flow)
        return thrust - drag


def hydrodynamics(geometry: Geometry, area: ArrayLike, omega: ArrayLike,
                  water_speed: ArrayLike = 0.0) -> Hydro:
    """Thrust and drag (N, both >= 0) of one flipper of area (m^2) at omega in water at Va (m/s).

    The net forward force is thrust - drag; while recovering (omega < 0) it is all drag.
    """
    surface = checked_array('area', area, 0.0, 1.0)
    va = checked_array('water_speed', water_speed, -MAX_WATER_SPEED_M_S, MAX_WATER_SPEED_M_S)
    um = swing_speed(geometry, omega)
    thrust_speed, drag_speed = flow_speeds(geometry.water.flow_form, um, va)
    re = reynolds(geometry, np.maximum(np.abs(um), np.abs(va)))
    scale = (geometry.water.force_factor * drag_coefficient(geometry, re)
             * geometry.water.density_kg_m3 * surface
             * np.sin(geometry.water.incidence_angle_rad))
    return Hydro(um, scale * thrust_speed**2, scale * drag_speed**2, re)
