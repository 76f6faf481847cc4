"""The paper's swims (section 6) and CFD sweeps (section 5.2, appendix 4) on the model.

Where the paper is silent a swim uses StrokeParams' defaults (the gait defaults of
config/gaits.yaml: swing amplitude 0.8 rad, recovery 2 rad/s, glide 0.3 s, closed spread 0)
and starts from rest. Static-water swims last SWIM_STROKES strokes (the paper gives no
count); the flowing-water sequences of figs. 20 and 21 are one stroke each. The paper gives
no current speed for section 6.3, so the model uses a slow current (SLOW_FLOW x UM, "Va <
UM") and a fast one (FAST_FLOW x UM, "Va > UM"), both of the 45 deg, 15 rad/s swing.
Distances in m, angles in rad; claims.py turns them into the table of docs/model.md.
"""

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from flipper_control.model.area import total_area
from flipper_control.model.geometry import Geometry
from flipper_control.model.hydro import hydrodynamics, swing_speed
from flipper_control.model.kinematics import servo_from_spread
from flipper_control.model.stroke import (
    coupled_track,
    FLIPPER_TYPES,
    predict_swim,
    stroke_series,
    StrokeParams,
)
from flipper_control.phases import Phase

SWIM_STROKES = 5
MOST_STROKES = 20                        # strokes_to_reach gives up after these
STATIC_SPREADS_DEG = (35.0, 85.0, 155.0)
SWING_RATES = (13.0, 16.0, 20.0)                                # rad/s
TURNS_DEG = ((20.0, 155.0), (20.0, 85.0), (20.0, 65.0))         # (left, right) at 20 rad/s
TURN_RATE = 20.0
COMPARISON_SPREAD_DEG = 35.0
FLOW_SPREAD_DEG, FLOW_WIDE_DEG, FLOW_RATE = 45.0, 145.0, 15.0
SLOW_FLOW, FAST_FLOW = 0.5, 1.2          # current / UM of the 45 deg, 15 rad/s swing
CFD_RATE = 10.0                          # rad/s, appendix 4
CFD_SPREADS_DEG = (20.0, 60.0, 100.0, 140.0, 180.0)
CFD_SPREAD_VA = 0.0025                   # m/s, "0.25 cm/s" (appendix 4)
CFD_SWEEP_SPREAD_DEG = 100.0
CFD_SWEEP_UM = 0.9                              # m/s, "0.9 cm/s" in the text
CFD_SWEEP_VA = (0.1, 0.3, 0.6, 0.9, 1.2, 1.4)   # m/s, "cm/s" in the text


def stroke(left_deg: float, right_deg: float, omega: float,
           closed_deg: float = 0.0) -> StrokeParams:
    """Return a stroke of the paper's experiments: total spreads in deg, push in rad/s."""
    return StrokeParams(math.radians(left_deg), math.radians(right_deg),
                        math.radians(closed_deg), push_velocity=omega)


def _both(spread_deg: float, omega: float, closed_deg: float = 0.0) -> StrokeParams:
    return stroke(spread_deg, spread_deg, omega, closed_deg)


def static_water(geometry: Geometry) -> NDArray:
    """Distance (m) after SWIM_STROKES; rows STATIC_SPREADS_DEG, columns SWING_RATES."""
    return np.array([[predict_swim(geometry, _both(spread, omega), SWIM_STROKES).distance
                      for omega in SWING_RATES] for spread in STATIC_SPREADS_DEG])


def strokes_to_reach(geometry: Geometry, spread_deg: float, omega: float,
                     distance: float) -> int | None:
    """Return the strokes from rest that first reach distance (m), None within MOST_STROKES."""
    positions = predict_swim(geometry, _both(spread_deg, omega), MOST_STROKES).stroke_positions
    return next((count for count, x in enumerate(positions) if x >= distance), None)


def turning(geometry: Geometry) -> NDArray:
    """Heading change (rad, + left) after SWIM_STROKES for each of TURNS_DEG."""
    return np.array([predict_swim(geometry, stroke(left, right, TURN_RATE), SWIM_STROKES).heading
                     for left, right in TURNS_DEG])


def flipper_types(geometry: Geometry) -> dict[str, NDArray]:
    """Distance (m) after SWIM_STROKES per flipper type at 35 deg, one per SWING_RATES."""
    return {kind: np.array([predict_swim(geometry, _both(COMPARISON_SPREAD_DEG, omega),
                                         SWIM_STROKES, kind).distance
                            for omega in SWING_RATES]) for kind in FLIPPER_TYPES}


@dataclass(frozen=True)
class Track:
    """One swim sample by sample: time (s), phase and position (m) from rest."""

    time: NDArray
    phase: NDArray
    position: NDArray

    def moved_in(self, phases: tuple[int, ...]) -> float:
        """Return the distance (m) covered while the phase was one of phases."""
        inside = np.isin(self.phase, phases)
        steps = np.diff(self.position)
        return float(steps[inside].sum())


def swim_track(geometry: Geometry, params: StrokeParams, flipper_type: str = 'active',
               water_speed: float = 0.0, phases: tuple[int, ...] | None = None) -> Track:
    """One stroke from rest, sample by sample; only the given phases' forces if phases."""
    series = stroke_series(geometry, params, flipper_type, water_speed)
    keep = np.ones(series.phase.shape, bool) if phases is None else np.isin(series.phase, phases)
    position = coupled_track(geometry, series, 1, water_speed, keep).position
    return Track(series.time[keep], series.phase[keep], position)


def recovery_alone(geometry: Geometry) -> dict[str, float]:
    """Distance (m, < 0 backward) of a recovery swing alone, from rest, per flipper type.

    Figure 19(c): how far each flipper type drags the robot backward while it recovers.
    """
    params = _both(COMPARISON_SPREAD_DEG, SWING_RATES[-1])
    return {kind: float(swim_track(geometry, params, kind, 0.0, (Phase.RECOVER,)).position[-1])
            for kind in FLIPPER_TYPES}


def flow_currents(geometry: Geometry) -> tuple[float, float]:
    """(slow, fast) current (m/s) of the section 6.3 cases: SLOW_FLOW and FAST_FLOW x UM."""
    um = float(swing_speed(geometry, FLOW_RATE))
    return SLOW_FLOW * um, FAST_FLOW * um


def flowing_water(geometry: Geometry) -> dict[str, float]:
    """Figure 20's push cases: distance (m) of one stroke from rest."""
    slow, fast = flow_currents(geometry)
    faster_swing = FAST_FLOW * fast / geometry.swing_radius   # UM raised to 1.2 Va

    def one(spread: float, omega: float, va: float) -> float:
        return predict_swim(geometry, _both(spread, omega), 1, water_speed=va).distance

    return {'still': one(FLOW_SPREAD_DEG, FLOW_RATE, 0.0),
            'slow': one(FLOW_SPREAD_DEG, FLOW_RATE, slow),
            'fast': one(FLOW_SPREAD_DEG, FLOW_RATE, fast),
            'fast_wide': one(FLOW_WIDE_DEG, FLOW_RATE, fast),
            'fast_swing': one(FLOW_SPREAD_DEG, faster_swing, fast)}


def stall_current(geometry: Geometry) -> float:
    """Return the current (m/s) at which one 45 deg, 15 rad/s stroke makes no progress.

    UM if the stroke still gains there (scipy brentq on the distance within [0, UM]).
    """
    def swum(va: float) -> float:
        return predict_swim(geometry, _both(FLOW_SPREAD_DEG, FLOW_RATE), 1,
                            water_speed=va).distance

    um = float(swing_speed(geometry, FLOW_RATE))
    return um if swum(um) > 0 else brentq(swum, 0.0, um, xtol=1e-9)


def recovery_cases(geometry: Geometry) -> dict[str, float]:
    """Figure 21: distance (m) over glide and recovery after a 145 deg, 15 rad/s push.

    Keys: closed or kept open (the spread stays at 145 deg), in still water or the slow
    current.
    """
    slow, _ = flow_currents(geometry)
    cases = {}
    for name, closed in (('closed', 0.0), ('open', FLOW_WIDE_DEG)):
        for water, va in (('still', 0.0), ('flowing', slow)):
            track = swim_track(geometry, _both(FLOW_WIDE_DEG, FLOW_RATE, closed), water_speed=va)
            cases[f'{name}_{water}'] = track.moved_in((Phase.GLIDE, Phase.RECOVER))
    return cases


def pressure_difference(geometry: Geometry, spread_deg: float, omega: float,
                        water_speed: float) -> float:
    """Back-minus-front pressure (Pa): the model's net force over the flipper's area."""
    area = float(total_area(geometry, servo_from_spread(geometry, math.radians(spread_deg))))
    hydro = hydrodynamics(geometry, area, omega, water_speed)
    return float(hydro.thrust - hydro.drag) / area


def cfd_spread_sweep(geometry: Geometry) -> NDArray:
    """Pressure difference (Pa) at CFD_SPREADS_DEG, 10 rad/s, Va 0.25 cm/s."""
    return np.array([pressure_difference(geometry, spread, CFD_RATE, CFD_SPREAD_VA)
                     for spread in CFD_SPREADS_DEG])


def cfd_current_sweep(geometry: Geometry) -> NDArray:
    """Pressure difference (Pa) at 100 deg, UM = CFD_SWEEP_UM, for each of CFD_SWEEP_VA."""
    omega = CFD_SWEEP_UM / geometry.swing_radius
    return np.array([pressure_difference(geometry, CFD_SWEEP_SPREAD_DEG, omega, va)
                     for va in CFD_SWEEP_VA])


def zero_force_current(geometry: Geometry, spread_deg: float, omega: float) -> float:
    """Return the current Va (m/s) at which the push's net force is zero (scipy brentq)."""
    return brentq(lambda va: pressure_difference(geometry, spread_deg, omega, va), 0.0,
                  10.0 * float(swing_speed(geometry, omega)), xtol=1e-9)
