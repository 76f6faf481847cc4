"""One push / glide / recover stroke as time series, and a simple body that it moves.

Per side, the swing runs at +push_velocity through swing_amplitude (PUSH), holds for
glide_duration (GLIDE) and returns at -recover_velocity (RECOVER). The flipper's net force
is hydro's thrust - drag with the signed swing speed: while recovering it is one backward
drag term. How the spread moves depends on the flipper type:
  active           open spread in PUSH, closed spread in GLIDE and RECOVER (commanded)
  fixed            the open spread always (it cannot close)
  passive_folding  the water opens it in PUSH; in RECOVER drag folds it against
                   holding_force_n (the folding force) down to where they balance
                   (closing_spread); in GLIDE the moving body's flow folds it the same way
                   (with no flow it holds)
  passive_spring   as passive_folding, the spring's force holding it open; in GLIDE the
                   spring reopens it as far as the body's flow lets it
The body (mass + added mass, quadratic body drag, model/body.SwimmingBody) moves under
the flippers' forces, and each flipper's force is computed at every step from its speed
through the water the body moves through: u = UM - (Va + v -+ r * arm) (coupled_track;
docs/model.md, "stroke model"). stroke_series alone is the flipper in the given water.
"""

from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from flipper_control.model.area import total_area
from flipper_control.model.body import SwimmingBody
from flipper_control.model.errors import ModelError
from flipper_control.model.geometry import Geometry
from flipper_control.model.hydro import hydrodynamics, PointHydro
from flipper_control.model.kinematics import servo_from_spread
from flipper_control.phases import Phase, SWIMMING

FLIPPER_TYPES = ('active', 'fixed', 'passive_folding', 'passive_spring')


# Phase bounds: shorter than a control tick cannot be commanded (and a tiny one would never
# advance the clock); longer would leave the flipper spread open for minutes.
MIN_SWING_PHASE_S = 0.01
MAX_PHASE_S = 30.0
STROKE_FIELDS = ('left_spread', 'right_spread', 'closed_spread', 'swing_amplitude',
                 'push_velocity', 'recover_velocity', 'glide_duration')
SPREAD_FIELDS = ('left_spread', 'right_spread', 'closed_spread')


@dataclass(frozen=True)
class StrokeParams:
    """One stroke: total spreads (rad), swing amplitude (rad), rates (rad/s), glide (s).

    The one stroke type: the gait core's Gait (gait/params.py) extends it with the mode and
    the preset name, so the model swims a Gait as it is, and both share these checks.
    """

    left_spread: float = 0.0
    right_spread: float = 0.0
    closed_spread: float = 0.0
    swing_amplitude: float = 0.8
    push_velocity: float = 5.0
    recover_velocity: float = 2.0
    glide_duration: float = 0.3

    @property
    def durations(self) -> tuple[float, float, float]:
        """(push, glide, recover) durations (s)."""
        return (self.swing_amplitude / self.push_velocity, self.glide_duration,
                self.swing_amplitude / self.recover_velocity)

    def value_problem(self) -> str | None:
        """Return why a value cannot be used (NaN, inf, a spread outside [0, pi]), or None."""
        for name in STROKE_FIELDS:
            if not math.isfinite(getattr(self, name)):
                return f'{name} must be finite, got {getattr(self, name)}'
        for name in SPREAD_FIELDS:
            if not 0.0 <= getattr(self, name) <= math.pi:
                return f'{name}={getattr(self, name):.4g} rad is outside [0, pi]'
        return None

    def swing_problem(self) -> str | None:
        """Return why the swing cannot be stroked (rates, amplitude, phase lengths), or None."""
        for name in ('push_velocity', 'recover_velocity'):
            if getattr(self, name) <= 0.0:
                return f'{name} must be > 0 rad/s'
        if not 0.0 < self.swing_amplitude <= 2 * math.pi:
            return 'swing_amplitude must be in (0, 2 pi] rad'
        if not 0.0 <= self.glide_duration <= MAX_PHASE_S:
            return f'glide_duration must be within [0, {MAX_PHASE_S:g}] s'
        push, _, recover = self.durations
        for phase, seconds, rate in (('push', push, 'push_velocity'),
                                     ('recover', recover, 'recover_velocity')):
            if not MIN_SWING_PHASE_S <= seconds <= MAX_PHASE_S:
                return (f'the {phase} phase would last {seconds:.3g} s (swing_amplitude / '
                        f'{rate}); it must be within [{MIN_SWING_PHASE_S:g}, {MAX_PHASE_S:g}] s')
        return None

    def validated(self) -> 'StrokeParams':
        """Raise ModelError naming the first problem; return self."""
        problem = self.value_problem() or self.swing_problem()
        if problem:
            raise ModelError(problem)
        return self


@dataclass
class StrokeSeries:
    """Time series of one stroke; per-side arrays have shape (2, n): row 0 left, row 1 right."""

    time: NDArray
    phase: NDArray
    spread: NDArray
    area: NDArray
    thrust: NDArray
    drag: NDArray
    net_force: NDArray
    yaw_moment: NDArray
    omega: NDArray    # swing rate (rad/s), shape (n,)
    step: NDArray     # how long each sample lasts (s), shape (n,)

    @property
    def impulse(self) -> float:
        """Forward impulse of both flippers over the stroke (N*s)."""
        return float(np.trapezoid(self.net_force.sum(axis=0), self.time))


def _phase_grid(params: StrokeParams, dt: float) -> tuple[NDArray, NDArray, NDArray]:
    """Time, phase and elapsed-in-phase arrays over one stroke."""
    times, phases, elapsed, start = [], [], [], 0.0
    for phase, duration in zip(SWIMMING, params.durations):
        count = max(int(np.ceil(duration / dt)), 1) if duration > 0 else 0
        local = np.linspace(0.0, duration, count, endpoint=False)
        times.append(start + local)
        elapsed.append(local)
        phases.append(np.full(count, phase))
        start += duration
    return np.concatenate(times), np.concatenate(phases), np.concatenate(elapsed)


def _relax(start: float, target: float, elapsed: NDArray, tau: float) -> NDArray:
    return target + (start - target) * np.exp(-elapsed / tau)


def _passive_spread(flipper: dict, open_spread: float, closed: float, phase: NDArray,
                    elapsed: NDArray, durations: tuple[float, ...], recover_target: float,
                    glide_target: float | None) -> NDArray:
    """Spread of a passive flipper: first-order moves toward each phase's target.

    PUSH: the water opens it (open_time_constant_s). RECOVER: drag closes it to
    recover_target (close_time_constant_s). GLIDE: to glide_target, where the moving body's
    flow balances the force holding it: a spring reopens (open_time_constant_s) while that
    flow is weaker than it, and both fold (close_time_constant_s) where it is stronger; None
    (a folding flipper in still water): it holds. Two passes over the stroke so that it
    starts where it ends (repeated strokes).
    """
    glide_tau = flipper['open_time_constant_s' if glide_target == open_spread
                        else 'close_time_constant_s']
    moves = {Phase.PUSH: (open_spread, flipper['open_time_constant_s']),
             Phase.GLIDE: None if glide_target is None else (glide_target, glide_tau),
             Phase.RECOVER: (recover_target, flipper['close_time_constant_s'])}
    spread, start = np.empty(phase.shape), closed
    for _ in range(2):
        for swim_phase, duration in zip(SWIMMING, durations):
            in_phase = phase == swim_phase
            if moves[swim_phase] is None:
                spread[in_phase] = start
                continue
            target, tau = moves[swim_phase]
            spread[in_phase] = _relax(start, target, elapsed[in_phase], tau)
            start = float(_relax(start, target, np.array(duration), tau))
    return spread


def closing_spread(geometry: Geometry, open_spread: float, closed: float, drag_open: float,
                   holding_force: float) -> float:
    """Total spread (rad) where the recovery drag on the flipper equals the force holding it.

    Drag scales with area at a given swing, so the flipper closes until drag_open (N, on the
    open flipper) times area / open area falls to holding_force (N); it stays open if the
    drag never beats that force (or no closed spread lies below the open one).
    """
    if drag_open <= holding_force or closed >= open_spread:
        return open_spread
    grid = np.linspace(closed, open_spread, 257)
    area = total_area(geometry, servo_from_spread(geometry, grid))
    return float(np.interp(holding_force / drag_open * area[-1], area, grid))


def _spread_series(geometry: Geometry, flipper_type: str, params: StrokeParams,
                   open_spread: float, phase: NDArray, elapsed: NDArray,
                   drags_open: tuple[float, float]) -> NDArray:
    """drags_open: (recovery, glide) drag (N) on the open flipper in the flow it meets."""
    closed = params.closed_spread
    if flipper_type == 'active':
        return np.where(phase == Phase.PUSH, open_spread, closed)
    if flipper_type == 'fixed':
        return np.full(phase.shape, open_spread)
    flipper = geometry.flipper_types[flipper_type]
    holding = flipper['holding_force_n']
    recover_target, glide_target = (closing_spread(geometry, open_spread, closed, drag, holding)
                                    for drag in drags_open)
    if flipper_type == 'passive_folding' and drags_open[1] <= holding:
        glide_target = None   # no flow to fold it, no spring to open it: it holds
    return _passive_spread(flipper, open_spread, closed, phase, elapsed, params.durations,
                           recover_target, glide_target)


def stroke_series(geometry: Geometry, params: StrokeParams, flipper_type: str = 'active',
                  water_speed: float = 0.0, dt: float = 0.001,
                  body_speed: float = 0.0) -> StrokeSeries:
    """Spread, area and forces over one stroke for both sides.

    body_speed (m/s): the body's mean speed, for the flow that folds a passive flipper in
    the recovery and the glide (predict_swim's second pass); the forces here are at rest.
    """
    if flipper_type not in FLIPPER_TYPES:
        raise ModelError(f'flipper_type must be one of {FLIPPER_TYPES}, got {flipper_type!r}')
    params.validated()
    time, phase, elapsed = _phase_grid(params, dt)
    omega = np.select([phase == Phase.PUSH, phase == Phase.RECOVER],
                      [params.push_velocity, -params.recover_velocity], 0.0)
    rows = []
    for open_spread in (params.left_spread, params.right_spread):
        open_area = total_area(geometry, servo_from_spread(geometry, open_spread))
        flow = water_speed + body_speed
        drags = tuple(float(hydrodynamics(geometry, open_area, swing, flow).drag)
                      for swing in (-params.recover_velocity, 0.0))
        spread = _spread_series(geometry, flipper_type, params, open_spread, phase, elapsed,
                                drags)
        area = total_area(geometry, servo_from_spread(geometry, spread))
        hydro = hydrodynamics(geometry, area, omega, water_speed)
        rows.append((spread, area, hydro.thrust, hydro.drag))
    spread, area, thrust, drag = (np.stack(values) for values in zip(*rows))
    net = thrust - drag
    yaw = (net[1] - net[0]) * geometry.body.flipper_lateral_offset_m
    step = np.diff(time, append=float(sum(params.durations)))
    return StrokeSeries(time, phase, spread, area, thrust, drag, net, yaw, omega, step)


@dataclass(frozen=True)
class SwimPrediction:
    impulse_per_stroke: float     # N*s
    distance: float               # m over all strokes, from rest
    distance_last_stroke: float   # m in the last stroke
    mean_velocity_last_stroke: float   # m/s
    yaw_rate: float               # rad/s, + turns left: the mean over the last stroke
    stroke_positions: tuple[float, ...] = (0.0,)   # m at each stroke boundary, from rest
    heading: float = 0.0          # rad turned over all strokes, + left

    def distance_after(self, strokes: int) -> float:
        """Distance (m) after a number of strokes; past the predicted ones, at the last pace."""
        predicted = len(self.stroke_positions) - 1
        if strokes <= predicted:
            return self.stroke_positions[strokes]
        return self.stroke_positions[-1] + (strokes - predicted) * self.distance_last_stroke


class CoupledTrack(NamedTuple):
    position: NDArray    # m along the path at every sample, one more at the start
    yaw_rate: NDArray    # rad/s at every sample
    heading: float       # rad at the end, + left


def coupled_track(geometry: Geometry, series: StrokeSeries, strokes: int,
                  water_speed: float = 0.0, keep: NDArray | None = None) -> CoupledTrack:
    """Body position (m, along its path) and yaw rate (rad/s) at every sample, from rest.

    Repeated strokes of series (only the samples where keep, if given), one more position
    at the start. Each step computes both flippers' forces from the flow they meet
    (SwimmingBody.flows: current + body speed -+ yaw rate x arm), then moves the body:
    the same body and forces as the mock's (nodes/mock_hardware). Plain floats: a node
    calls it (gait_phase's prediction); test_model checks it against solve_ivp.
    """
    body, point = SwimmingBody(geometry), PointHydro(geometry)
    columns = (series.area[0], series.area[1], series.omega, series.step)
    if keep is not None:
        columns = tuple(column[keep] for column in columns)
    samples = list(zip(*(column.tolist() for column in columns)))
    position, track, yaw_rates = 0.0, [0.0], []
    for _ in range(strokes):
        for left_area, right_area, omega, dt in samples:
            left_flow, right_flow = body.flows(water_speed)
            pose = body.step(dt, point.net_force(left_area, omega, left_flow),
                             point.net_force(right_area, omega, right_flow), water_speed)
            position += pose.speed * dt
            track.append(position)
            yaw_rates.append(pose.yaw_rate)
    return CoupledTrack(np.array(track), np.array(yaw_rates), body.pose.yaw)


def predict_swim(geometry: Geometry, params: StrokeParams, strokes: int = 5,
                 flipper_type: str = 'active', water_speed: float = 0.0) -> SwimPrediction:
    """Move the body over repeated strokes from rest; distance, speed and yaw rate."""
    if strokes < 1:
        raise ModelError(f'strokes must be >= 1, got {strokes}')
    series = stroke_series(geometry, params, flipper_type, water_speed)
    period = float(sum(params.durations))
    track = coupled_track(geometry, series, strokes, water_speed)
    samples = len(series.time)
    if flipper_type.startswith('passive'):   # fold in the flow of the body it swam at
        speed = float(track.position[-1] - track.position[-1 - samples]) / period
        series = stroke_series(geometry, params, flipper_type, water_speed, body_speed=speed)
        track = coupled_track(geometry, series, strokes, water_speed)
    position = track.position[::samples]
    last = float(position[-1] - position[-2])
    yaw_rate = float(np.mean(track.yaw_rate[-samples:]))
    return SwimPrediction(series.impulse, float(position[-1]), last, last / period, yaw_rate,
                          tuple(position.tolist()), track.heading)
