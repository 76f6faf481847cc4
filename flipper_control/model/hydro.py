"""Hydrodynamics of a flipper (section 4, eqs. 21-24).

  Fd = k CD rho S sin(gamma) Uw |Uw|,   FM = k CD rho S sin(gamma) UM |UM|
  UM = omega * r_omega;  Uw = Va - UM when Va >= UM, else 0;  Re = rho U D / zeta
k = 1 as printed (force_form 'paper') or 1/2 (force_form 'textbook').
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


def reynolds(geometry: Geometry, speed: ArrayLike) -> NDArray:
    """Re = rho |U| D / zeta with D the maximum flipper width."""
    water = geometry.water
    return water.density_kg_m3 * np.abs(speed) * geometry.flipper_width / water.viscosity_pa_s


def drag_coefficient(geometry: Geometry, re: NDArray) -> NDArray:
    """CD = 1 below the Reynolds limit (the paper); the configured value above it."""
    water = geometry.water
    return np.where(re < water.reynolds_limit, water.drag_coefficient,
                    water.drag_coefficient_above_limit)


def hydrodynamics(geometry: Geometry, area: ArrayLike, omega: ArrayLike,
                  water_speed: ArrayLike = 0.0) -> Hydro:
    """Thrust and drag (N) of one flipper of area (m^2) swung at omega in water at Va (m/s)."""
    surface = checked_array('area', area, 0.0, 1.0)
    va = checked_array('water_speed', water_speed, -MAX_WATER_SPEED_M_S, MAX_WATER_SPEED_M_S)
    um = swing_speed(geometry, omega)
    uw = np.where(va >= um, va - um, 0.0)
    re = reynolds(geometry, np.maximum(np.abs(um), np.abs(va)))
    scale = (geometry.water.force_factor * drag_coefficient(geometry, re)
             * geometry.water.density_kg_m3 * surface
             * np.sin(geometry.water.incidence_angle_rad))
    return Hydro(um, scale * um * np.abs(um), scale * uw * np.abs(uw), re)
