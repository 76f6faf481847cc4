"""Fitting the model's uncertain constants to measured swims (flipper_model fit).

A run is what was swum and what was measured (model/runs.py reads them): a table row (a
gait, strokes from rest, the distance and maybe the turn: the paper's format) or a track
(the shafts over time from a bag, and the pose a tracker saw). fit() moves the chosen
constants within their bounds (scipy least_squares) until the model swims each run as it
was measured, then says how well each is known: a 95 % interval from the Jacobian, and the
pairs the runs cannot tell apart (correlation above CORRELATED), with the run that would.

Every residual is a length (m): a heading counts HEADING_LENGTH_M per rad.
"""

from dataclasses import dataclass
import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.stats import t as student_t

from flipper_control.model.area import total_area
from flipper_control.model.body import SwimmingBody
from flipper_control.model.errors import ModelError
from flipper_control.model.geometry import Geometry, nested, OVERLAY_RECORD
from flipper_control.model.hydro import MAX_SWING_RATE_RAD_S, PointHydro
from flipper_control.model.stroke import predict_swim, StrokeParams
from flipper_control.phases import Phase

HEADING_LENGTH_M = 0.15    # a heading error of 1 rad swings the hull's ends this far
POSE_NOISE_M = 0.002       # a pool tracker's accuracy: the floor of the residual scatter
CORRELATED = 0.9
INTERVAL = 0.95
MAX_EVALUATIONS = 400


@dataclass(frozen=True)
class Constant:
    """A constant a fit may move: its bounds and what it is."""

    low: float
    high: float
    unit: str
    what: str
    ties: tuple[str, ...] = ()   # further paths scaled with it by the same factor


CONSTANTS = {
    'body.mass_kg': Constant(0.05, 50.0, 'kg', 'dry mass (weigh it: only mass + added '
                             'mass moves the body)'),
    'body.added_mass_kg': Constant(0.01, 50.0, 'kg', 'water the body carries along'),
    'body.drag_coefficient': Constant(0.01, 10.0, '-', 'body drag on frontal_area_m2'),
    'body.frontal_area_m2': Constant(1e-4, 0.5, 'm^2', 'body frontal area (drag and draft)'),
    'body.cross_flow_drag_coefficient': Constant(0.01, 10.0, '-', "the hull's yaw damping"),
    'body.hull_length_m': Constant(0.05, 2.0, 'm', 'yaw inertia and damping'),
    'water.drag_coefficient': Constant(
        0.01, 10.0, '-', 'the flipper force scale CD (eqs. 21-23), the same factor above '
        'the Reynolds limit', ('water.drag_coefficient_above_limit',)),
    'swing_radius_m': Constant(0.01, 0.3, 'm', 'r_omega: UM = omega r_omega'),
    'flipper_types.passive_folding.holding_force_n': Constant(0.0, 20.0, 'N',
                                                              'folding force'),
    'flipper_types.passive_spring.holding_force_n': Constant(0.0, 20.0, 'N', 'spring force'),
}
# The ones the paper does not state and a pool run moves: with the dry mass weighed, a
# turn separates the mass from the drags (the hull's yaw damping does not scale with it).
DEFAULT_CONSTANTS = ('body.added_mass_kg', 'body.drag_coefficient', 'water.drag_coefficient')


class Run(Protocol):
    name: str

    def observed(self) -> NDArray:
        """Return what was measured (m; headings x HEADING_LENGTH_M)."""

    def predicted(self, geometry: Geometry) -> NDArray:
        """Return the same quantities on the model."""


@dataclass(frozen=True)
class TableRun:
    """A swim from rest measured by hand: distance (m) and, if measured, the turn (rad)."""

    name: str
    stroke: StrokeParams
    strokes: int
    distance_m: float
    turn_rad: float | None = None
    water_speed: float = 0.0
    flipper_type: str = 'active'
    glide_and_recovery: bool = False   # the distance of one stroke's glide and recovery

    def observed(self) -> NDArray:
        turn = [] if self.turn_rad is None else [self.turn_rad * HEADING_LENGTH_M]
        return np.array([self.distance_m, *turn])

    def predicted(self, geometry: Geometry) -> NDArray:
        if self.glide_and_recovery:
            from flipper_control.model.experiments import swim_track  # it imports this
            track = swim_track(geometry, self.stroke, self.flipper_type, self.water_speed)
            return np.array([track.moved_in((Phase.GLIDE, Phase.RECOVER))])
        swim = predict_swim(geometry, self.stroke, self.strokes, self.flipper_type,
                            self.water_speed)
        turn = [] if self.turn_rad is None else [swim.heading * HEADING_LENGTH_M]
        return np.array([swim.distance, *turn])


@dataclass(frozen=True)
class TrackRun:
    """A recorded swim: shafts per sample and the pose seen, both from rest at time 0.

    time (n,) s; spread, swing (2, n) rad (servo angles; rows left, right); pose_time (m,)
    s; pose (3, m): x, y (m) and yaw (rad) in the frame the robot started in.
    """

    name: str
    time: NDArray
    spread: NDArray
    swing: NDArray
    pose_time: NDArray
    pose: NDArray
    water_speed: float = 0.0

    def observed(self) -> NDArray:
        x, y, yaw = self.pose
        return np.concatenate([x, y, yaw * HEADING_LENGTH_M])

    def predicted(self, geometry: Geometry) -> NDArray:
        x, y, yaw = track_poses(geometry, self)
        return np.concatenate([np.interp(self.pose_time, self.time, values)
                               for values in (x, y, yaw * HEADING_LENGTH_M)])


def track_poses(geometry: Geometry, run: TrackRun) -> NDArray:
    """Pose (3, n) at each shaft sample: the mock's body stepped as the mock steps it.

    Each step takes the swing rate over the step and the spread at its end (nodes/
    mock_hardware._move_body), clipped into the model's domain as ModelTable's
    clipped_net_force clips a measured shaft.
    """
    body, point = SwimmingBody(geometry), PointHydro(geometry)
    servo = np.clip(run.spread, geometry.servo_min, geometry.servo_max)
    area = total_area(geometry, servo).tolist()
    dt = np.diff(run.time)
    rate = np.clip(np.diff(run.swing, axis=1) / np.where(dt > 0, dt, np.inf),
                   -MAX_SWING_RATE_RAD_S, MAX_SWING_RATE_RAD_S).tolist()
    va = run.water_speed
    poses = [(0.0, 0.0, 0.0)]
    for i, step in enumerate(dt.tolist(), 1):
        left_flow, right_flow = body.flows(va)
        pose = body.step(step, point.net_force(area[0][i], rate[0][i - 1], left_flow),
                         point.net_force(area[1][i], rate[1][i - 1], right_flow), va)
        poses.append((pose.x, pose.y, pose.yaw))
    return np.array(poses).T


@dataclass(frozen=True)
class FitResult:
    names: tuple[str, ...]
    start: NDArray
    values: NDArray
    interval: NDArray                    # half-width of the INTERVAL interval
    correlation: NDArray
    residual_before: dict[str, NDArray]  # m, per run: observed - predicted
    residual_after: dict[str, NDArray]
    hints: dict[tuple[str, str], str]
    geometry: Geometry
    evaluations: int

    def rms(self, residuals: dict[str, NDArray]) -> dict[str, float]:
        """RMS residual (m) per run."""
        return {name: float(np.sqrt(np.mean(r**2))) for name, r in residuals.items()}

    def correlated_pairs(self) -> list[tuple[str, str, float]]:
        n = len(self.names)
        return [(self.names[i], self.names[j], float(self.correlation[i, j]))
                for i in range(n) for j in range(i + 1, n)
                if abs(self.correlation[i, j]) > CORRELATED]

    def overlay(self) -> dict[str, float]:
        """Return the fitted constants at their dotted paths (tied ones included)."""
        return {path: self.geometry.value(path) for name in self.names
                for path in (name, *CONSTANTS[name].ties)}


def fitted_values(base: Geometry, values: dict[str, float]) -> dict[str, float]:
    """Return values with each constant's tied paths scaled by the same factor."""
    result = dict(values)
    for name, value in values.items():
        for tied in CONSTANTS[name].ties:
            result[tied] = base.value(tied) * value / base.value(name)
    return result


def check_constants(names: tuple[str, ...]) -> None:
    if not names:
        raise ModelError('no constants to fit')
    for name in names:
        if name not in CONSTANTS:
            raise ModelError(f'{name!r} is not a constant the fit can move; known: '
                             f'{", ".join(CONSTANTS)}')
    if len(set(names)) != len(names):
        raise ModelError('a constant is named twice')


class _Problem:
    """The residual of every run as a function of the constants, scaled to their starts."""

    def __init__(self, geometry: Geometry, runs: list[Run], names: tuple[str, ...]) -> None:
        self.base, self.runs, self.names = geometry, runs, names
        self.start = np.array([geometry.value(name) for name in names])
        for name, value in zip(names, self.start):
            spec = CONSTANTS[name]
            if not spec.low <= value <= spec.high:
                raise ModelError(f'{name} starts at {value:g}, outside the fit bounds '
                                 f'[{spec.low:g}, {spec.high:g}] {spec.unit}')
        self.scale = np.where(self.start > 0, self.start,
                              [CONSTANTS[n].high * 1e-3 for n in names])
        self.observed = [run.observed() for run in runs]
        self.evaluations = 0

    def geometry(self, scaled: NDArray) -> Geometry:
        values = dict(zip(self.names, (scaled * self.scale).tolist()))
        return self.base.with_values(fitted_values(self.base, values))

    def per_run(self, scaled: NDArray) -> list[NDArray]:
        self.evaluations += 1
        geometry = self.geometry(scaled)
        return [seen - run.predicted(geometry) for run, seen in zip(self.runs, self.observed)]

    def residual(self, scaled: NDArray) -> NDArray:
        return np.concatenate(self.per_run(scaled))

    def bounds(self) -> tuple[NDArray, NDArray]:
        return (np.array([CONSTANTS[n].low for n in self.names]) / self.scale,
                np.array([CONSTANTS[n].high for n in self.names]) / self.scale)


def _covariance(jacobian: NDArray, residual: NDArray, noise: float) -> tuple[NDArray, int]:
    """Covariance of the scaled constants and its degrees of freedom.

    The residual scatter, floored at the measurement noise: synthetic runs fit to
    millimetres and would otherwise claim intervals no pool test can give.
    """
    rows, count = jacobian.shape
    dof = max(rows - count, 1)
    variance = max(float(residual @ residual) / dof, noise**2)
    return np.linalg.pinv(jacobian.T @ jacobian) * variance, dof


def _correlation(covariance: NDArray) -> NDArray:
    spread = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    with np.errstate(divide='ignore', invalid='ignore'):
        correlation = covariance / np.outer(spread, spread)
    return np.clip(np.nan_to_num(correlation, nan=0.0), -1.0, 1.0)


def fit(geometry: Geometry, runs: list[Run], names: tuple[str, ...] = DEFAULT_CONSTANTS,
        noise: float = POSE_NOISE_M, hint: bool = True) -> FitResult:
    """Fit the named constants of geometry to the runs; see the module docstring."""
    if not runs:
        raise ModelError('no runs to fit')
    check_constants(names)
    problem = _Problem(geometry, runs, names)
    ones = np.ones(len(names))
    before = problem.per_run(ones)
    solution = least_squares(problem.residual, ones, bounds=problem.bounds(), x_scale='jac',
                             diff_step=1e-4, max_nfev=MAX_EVALUATIONS)
    covariance, dof = _covariance(solution.jac, solution.fun, noise)
    quantile = float(student_t.ppf(0.5 + INTERVAL / 2, dof))
    interval = quantile * np.sqrt(np.clip(np.diag(covariance), 0.0, None)) * problem.scale
    correlation = _correlation(covariance)
    after = problem.per_run(solution.x)
    fitted = problem.geometry(solution.x)
    hints = (separating_hints(fitted, names, solution.jac, correlation, problem.scale)
             if hint else {})
    by_run = [run.name for run in runs]
    return FitResult(names, problem.start, solution.x * problem.scale, interval, correlation,
                     dict(zip(by_run, before)), dict(zip(by_run, after)), hints, fitted,
                     problem.evaluations)


# Runs a user could swim to separate two constants (hints): the steady speed fixes the
# drags' ratio, the start from rest and a long glide the mass against the drag, a turn the
# mass against the hull's yaw damping, which does not scale with it.
def candidate_runs() -> list[TableRun]:
    from flipper_control.model.experiments import stroke  # experiments imports this module
    return [
        TableRun('a turn: left 20 deg, right 155 deg at 20 rad/s, 5 strokes',
                 stroke(20.0, 155.0, 20.0), 5, 0.0, 0.0),
        TableRun('one 155 deg stroke at 20 rad/s from rest, glide 2 s',
                 StrokeParams(*(math.radians(a) for a in (155.0, 155.0, 0.0)),
                              push_velocity=20.0, glide_duration=2.0), 1, 0.0),
        TableRun('10 strokes of 85 deg at 16 rad/s (the steady speed)',
                 stroke(85.0, 85.0, 16.0), 10, 0.0),
        TableRun('5 strokes of 45 deg at 15 rad/s into a 0.6 m/s current',
                 stroke(45.0, 45.0, 15.0), 5, 0.0, water_speed=0.6),
    ]


def separating_hints(geometry: Geometry, names: tuple[str, ...], jacobian: NDArray,
                     correlation: NDArray, scale: NDArray) -> dict[tuple[str, str], str]:
    """For each correlated pair, the candidate run that brings its correlation down most.

    The candidate's rows join the runs' Jacobian as a run measured as well as they were (a
    correlation does not depend on the noise's size).
    """
    pairs = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))
             if abs(correlation[i, j]) > CORRELATED]
    if not pairs:
        return {}
    information = jacobian.T @ jacobian
    options = []
    for candidate in candidate_runs():
        rows = _candidate_jacobian(geometry, names, scale, candidate)
        options.append((candidate.name,
                        _correlation(np.linalg.pinv(information + rows.T @ rows))))
    hints = {}
    for i, j in pairs:
        name, best = min(options, key=lambda option: abs(option[1][i, j]))
        if abs(best[i, j]) < CORRELATED:
            hints[names[i], names[j]] = (f'add a run like {name} (correlation then '
                                         f'{best[i, j]:+.2f})')
        else:
            hints[names[i], names[j]] = ('no run of those listed separates them: these runs '
                                         'see only a combination of the two; fix one (measure it '
                                         'on its own) and fit the other')
    return hints


def _candidate_jacobian(geometry: Geometry, names: tuple[str, ...], scale: NDArray,
                        run: TableRun, step: float = 1e-4) -> NDArray:
    """d(prediction)/d(scaled constant) of a run at geometry, by forward differences."""
    base = run.predicted(geometry)
    columns = []
    for name, unit in zip(names, scale):
        value = geometry.value(name) + step * unit
        moved = geometry.with_values(fitted_values(geometry, {name: value}))
        columns.append((run.predicted(moved) - base) / step)
    return np.stack(columns, axis=1)


# The paper's table has distances only: with no time in it, only CD / M and the body drag
# over M move its distances, so the mass stays as configured (docs/model.md, "fit").
PAPER_CONSTANTS = ('body.drag_coefficient', 'water.drag_coefficient')
EXPLAINED_FLOOR_M = 0.02   # a row within this of the paper is explained, whatever its size


def explained(observed: float, residual: float) -> bool:
    """Within the claims table's tolerance of the measured value, or within 2 cm of it."""
    from flipper_control.model.claims import MAGNITUDE_TOLERANCE  # claims imports the model
    return abs(residual) <= max(MAGNITUDE_TOLERANCE * abs(observed), EXPLAINED_FLOOR_M)


def constants_markdown(result: FitResult) -> str:
    lines = ['| constant | start | fitted | 95 % interval | unit |', '|---|---:|---:|---:|---|']
    for name, start, value, half in zip(result.names, result.start, result.values,
                                        result.interval):
        lines.append(f'| {name} | {start:.4g} | {value:.4g} | +- {half:.2g} | '
                     f'{CONSTANTS[name].unit} |')
    pairs = result.correlated_pairs()
    for first, second, r in pairs:
        lines.append(f'\n{first} and {second}: correlation {r:+.3f}, not identifiable from '
                     f'these runs; {result.hints.get((first, second), "")}'.rstrip('; '))
    return '\n'.join(lines)


def runs_markdown(result: FitResult, runs: list[Run]) -> str:
    """Per run: measured, the model before and after the fit, and whether it explains it.

    A table run in cm; a track as its RMS pose residual (cm).
    """
    lines = ['| run | measured (cm) | model before (cm) | model after (cm) | explained |',
             '|---|---:|---:|---:|---|']
    before_rms, after_rms = result.rms(result.residual_before), result.rms(result.residual_after)
    for run in runs:
        seen = run.observed()
        before, after = result.residual_before[run.name], result.residual_after[run.name]
        if isinstance(run, TableRun):
            shown = ' | '.join(f'{value * 100:.1f}'
                               for value in (seen[0], seen[0] - before[0], seen[0] - after[0]))
            verdict = explained(seen[0], after[0])
        else:
            shown = (f'track of {seen.size // 3} poses | RMS {before_rms[run.name] * 100:.2f} | '
                     f'RMS {after_rms[run.name] * 100:.2f}')
            verdict = after_rms[run.name] <= EXPLAINED_FLOOR_M
        lines.append(f'| {run.name} | {shown} | {"yes" if verdict else "no"} |')
    return '\n'.join(lines)


def at_bounds(result: FitResult) -> list[str]:
    """Return the constants the fit left at a bound (the runs push them past it)."""
    return [name for name, value in zip(result.names, result.values)
            if min(abs(value - CONSTANTS[name].low), abs(value - CONSTANTS[name].high))
            <= 1e-6 * max(abs(value), 1e-9)]


def overlay_document(result: FitResult, sources: list[str]) -> dict:
    """Return the overlay file: the fitted constants in the geometry layout, and a record.

    The record (OVERLAY_RECORD) says where they came from; the loader skips it.
    """
    document = nested(result.overlay())
    before, after = result.rms(result.residual_before), result.rms(result.residual_after)
    document[OVERLAY_RECORD] = {
        'made_by': 'flipper_model fit',
        'runs': sources,
        'constants': {name: {'start': float(start), 'fitted': float(value),
                             'interval_95': float(half)}
                      for name, start, value, half in zip(result.names, result.start,
                                                          result.values, result.interval)},
        'rms_residual_m': {name: {'before': before[name], 'after': after[name]}
                           for name in before},
    }
    return document
