"""Silicone membrane: 3rd-order incompressible Ogden tension (eqs. 16-19) and servo torque.

Nominal uniaxial stress of an incompressible Ogden solid:
  P(lambda) = sum_c mu_c [lambda^(alpha_c - 1) - lambda^(-alpha_c/2 - 1)]
            = sum_c mu_c lambda^(alpha_c - 1) (1 - lambda^(-3 alpha_c / 2))      (eq. 19)
The tension that matters to the servo is the force on the research unit at the toe tip
(section dR * dK), where the gap is measured and the toe's end force F_i = T_i / R_i acts:
F_i = dR dK P(lambda). Eq. 19 prints a factor 1/M_i (M_i = R_i / dR) in front; with it the
paper's 4-6 N would need lambda near 200, so the model leaves it out (docs/model.md, M1).
"""

from functools import lru_cache
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from flipper_control.model.area import tip_gaps
from flipper_control.model.errors import ModelError
from flipper_control.model.geometry import Geometry
from flipper_control.model.kinematics import checked_servo

_TORQUE_STEP_RAD = 1e-5
MAX_STRETCH = 100.0   # the design-stretch search bound; silicone tears long before


def nominal_stress(geometry: Geometry, stretch: ArrayLike) -> NDArray:
    """Ogden nominal (first Piola) stress (Pa) at stretch ratio lambda >= 1 (eq. 19)."""
    lam = np.asarray(stretch, dtype=np.float64)[..., None]
    mu = np.asarray(geometry.membrane.mu_pa)
    alpha = np.asarray(geometry.membrane.alpha)
    return np.sum(mu * lam ** (alpha - 1) * (1 - lam ** (-1.5 * alpha)), axis=-1)


def _section(geometry: Geometry) -> float:
    """Return the initial section (m^2) of one research unit, dR * dK."""
    return geometry.membrane.unit_width_m * geometry.membrane.thickness_m


@lru_cache(maxsize=16)
def design_stretch(geometry: Geometry) -> NDArray:
    """Stretch at which each sub-flipper carries its design end force (scipy brentq, cached)."""
    targets = np.asarray(geometry.membrane.design_end_force_n) / _section(geometry)
    strongest = float(nominal_stress(geometry, MAX_STRETCH))
    if not np.isfinite(strongest) or strongest < targets.max():
        raise ModelError(f'the membrane (mu_pa, alpha) carries at most {strongest:.3g} Pa at '
                         f'a stretch of {MAX_STRETCH:g}; design_end_force_n needs '
                         f'{targets.max():.3g} Pa')
    stretch = np.array([brentq(lambda lam, t=t: float(nominal_stress(geometry, lam)) - t,
                               1.0, MAX_STRETCH, xtol=1e-12) for t in targets])
    stretch.setflags(write=False)   # cached: callers share this array
    return stretch


def elongations(geometry: Geometry, servo_angle: ArrayLike) -> NDArray:
    """Toe-tip gap minus the closed gap (m) per sub-flipper; shape (..., 4)."""
    return tip_gaps(geometry, servo_angle) - tip_gaps(geometry, geometry.servo_min)


@lru_cache(maxsize=16)
def design_initial_lengths(geometry: Geometry) -> NDArray:
    """Return the initial membrane length (m) that meets the design force at full spread.

    The appendix-3 design: with the stretch fixed by the end force, the initial length is
    DeltaL = DeltaL1 / (lambda* - 1) for an elongation DeltaL1, a line through the origin.
    """
    lengths = elongations(geometry, geometry.servo_max) / (design_stretch(geometry) - 1.0)
    lengths.setflags(write=False)   # cached per geometry: computed once, not per estimate
    return lengths


def initial_length_curve(geometry: Geometry, elongation: ArrayLike) -> NDArray:
    """Appendix-3 curve: initial length (m) for elongations (m, shape (n,)); shape (n, 4)."""
    return np.asarray(elongation, dtype=np.float64)[:, None] / (design_stretch(geometry) - 1.0)


class MembraneState(NamedTuple):
    tension: NDArray           # N per sub-flipper, shape (..., 4)
    torque_required: NDArray   # N*m at the servo
    torque_margin: NDArray     # 1 - required / rated


def membrane_tension(geometry: Geometry, servo_angle: ArrayLike,
                     initial_lengths: NDArray | None = None) -> NDArray:
    """Tension (N) in each sub-flipper membrane at a servo angle; shape (..., 4)."""
    lengths = design_initial_lengths(geometry) if initial_lengths is None else initial_lengths
    stretch = 1.0 + elongations(geometry, servo_angle) / lengths
    return _section(geometry) * nominal_stress(geometry, stretch)


def membrane_state(geometry: Geometry, servo_angle: ArrayLike,
                   initial_lengths: NDArray | None = None) -> MembraneState:
    """Tensions and the servo torque to hold them, by virtual work: tau = sum F_i dgap_i/dtheta."""
    theta = checked_servo(geometry, servo_angle)
    lengths = design_initial_lengths(geometry) if initial_lengths is None else initial_lengths
    tension = membrane_tension(geometry, theta, lengths)
    low = np.maximum(theta - _TORQUE_STEP_RAD, geometry.servo_min)
    high = np.minimum(theta + _TORQUE_STEP_RAD, geometry.servo_max)
    rate = (tip_gaps(geometry, high) - tip_gaps(geometry, low)) / (high - low)[..., None]
    torque = np.sum(tension * rate, axis=-1)
    return MembraneState(tension, torque, 1.0 - torque / geometry.rated_torque_nm)
