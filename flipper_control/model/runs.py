"""Runs to fit the model to (model/fit.py): a YAML table, a recorded bag, the paper's table.

A table (schemas/fit_runs.schema.json) is the paper's format: a gait, strokes from rest, the
distance measured by hand and optionally the turn. A bag gives a track: the shafts (the
mock's true ones, else the driver's joint_states, else the commands) and a pose source
(nav_msgs/Odometry or geometry_msgs/PoseStamped, for instance a pool-side tracker or
mock/odometry), from a start at rest. Degrees only in the table, labelled.
"""

import math
from pathlib import Path

import numpy as np

from flipper_control.bag.errors import BagError
from flipper_control.bag.reader import BagReader, ros_messages
from flipper_control.hardware.calibration import JOINTS
from flipper_control.model import experiments as ex
from flipper_control.model.claims import (
    PAPER_FLOW_CM,
    PAPER_RECOVERY_CM,
    PAPER_STATIC_CM,
    PAPER_STROKES_TO_STATIC,
)
from flipper_control.model.errors import ModelError
from flipper_control.model.fit import TableRun, TrackRun
from flipper_control.model.geometry import Geometry
from flipper_control.model.hydro import incident_water_speed
from flipper_control.model.kinematics import servo_from_spread, SIDES
from flipper_control.model.stroke import StrokeParams
from flipper_control.yaml_file import read_yaml

POSE_TYPES = ('nav_msgs/msg/Odometry', 'geometry_msgs/msg/PoseStamped')
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
COMMAND_TYPE = 'flipper_interfaces_msgs/msg/FlipperCommand'
CURRENT_TYPE = 'geometry_msgs/msg/Vector3Stamped'
# Shaft sources, best first: the mock's true shafts, the driver's measured ones, the commands.
SHAFT_TOPICS = (('mock/joint_states', JOINT_STATE_TYPE), ('joint_states', JOINT_STATE_TYPE),
                ('flipper/command', COMMAND_TYPE))
AT_REST_M_S = 0.02    # the fit swims from rest: a start faster than this is refused
START_WINDOW_S = 0.2


class RunError(ModelError):
    """A run that cannot be fitted: a bad table, a damaged bag, a missing source."""


def read_table(path: str | Path) -> list[TableRun]:
    """Return the runs of a YAML table; RunError naming the file and the run."""
    path = Path(path)
    document = read_yaml(path, RunError, 'run table', schema='fit_runs')
    return [_table_run(path, row) for row in document['runs']]


def _table_run(path: Path, row: dict) -> TableRun:
    both = row.get('spread_deg')
    left, right = row.get('left_spread_deg', both), row.get('right_spread_deg', both)
    if left is None or right is None:
        raise RunError(f"{path}: run {row['name']!r}: give spread_deg, or left_spread_deg "
                       'and right_spread_deg')
    stroke = StrokeParams(
        math.radians(left), math.radians(right), math.radians(row.get('closed_spread_deg', 0.0)),
        row.get('swing_amplitude_rad', 0.8), row['push_velocity_rad_s'],
        row.get('recover_velocity_rad_s', 2.0), row.get('glide_duration_s', 0.3))
    try:
        stroke.validated()
    except ModelError as error:
        raise RunError(f"{path}: run {row['name']!r}: {error}") from error
    turn = row.get('turn_deg')
    return TableRun(row['name'], stroke, row['strokes'], row['distance_m'],
                    None if turn is None else math.radians(turn),
                    row.get('water_speed_m_s', 0.0), row.get('flipper_type', 'active'),
                    row.get('measured', 'swim') == 'glide_and_recovery')


def paper_runs(geometry: Geometry) -> list[TableRun]:
    """Section 6's distances as runs: 6.1's 140 cm and the flowing-water cases of 6.3.

    The 140 cm run takes PAPER_STROKES_TO_STATIC strokes (the paper gives no count; what
    its 140 cm and 17 cm fit); the currents are those of experiments.flow_currents at this
    geometry's swing radius, kept fixed while the fit moves the constants.
    """
    slow, fast = ex.flow_currents(geometry)
    faster = ex.FAST_FLOW * fast / geometry.swing_radius
    narrow, wide, rate = ex.FLOW_SPREAD_DEG, ex.FLOW_WIDE_DEG, ex.FLOW_RATE
    flows = {'still': (narrow, rate, 0.0), 'slow': (narrow, rate, slow),
             'fast': (narrow, rate, fast), 'fast_wide': (wide, rate, fast),
             'fast_swing': (narrow, faster, fast)}
    runs = [TableRun(f'6.1: 155 deg at 20 rad/s, {PAPER_STROKES_TO_STATIC} strokes',
                     ex.stroke(155.0, 155.0, 20.0), PAPER_STROKES_TO_STATIC,
                     PAPER_STATIC_CM / 100)]
    runs += [TableRun(f'6.3 fig. 20 {key}: {spread:g} deg at {omega:.3g} rad/s, Va {va:.3g} m/s',
                      ex.stroke(spread, spread, omega), 1, PAPER_FLOW_CM[key] / 100,
                      water_speed=va) for key, (spread, omega, va) in flows.items()]
    for key, cm in PAPER_RECOVERY_CM.items():
        kept, water = key.split('_')
        va = slow if water == 'flowing' else 0.0
        closed = wide if kept == 'open' else 0.0
        runs.append(TableRun(f'6.3 fig. 21 {key}: glide and recovery after {wide:g} deg, '
                             f'Va {va:.3g} m/s', ex.stroke(wide, wide, rate, closed), 1,
                             cm / 100, water_speed=va, glide_and_recovery=True))
    return runs


def _stamp(message) -> float:
    return message.header.stamp.sec + message.header.stamp.nanosec * 1e-9


def _pick(topics: dict[str, str], suffix: str, kind: str) -> str | None:
    found = sorted(name for name, type_name in topics.items()
                   if type_name == kind and (name == f'/{suffix}' or name.endswith(f'/{suffix}')))
    return found[0] if found else None


def _pose_topic(path: Path, topics: dict[str, str], chosen: str | None) -> str:
    poses = sorted(name for name, kind in topics.items() if kind in POSE_TYPES)
    if chosen is not None:
        if chosen not in poses:
            raise RunError(f'{path}: {chosen} is not a pose topic of this bag '
                           f'(pose topics: {", ".join(poses) or "none"})')
        return chosen
    if not poses:
        raise RunError(f'{path}: no pose source (a {" or ".join(POSE_TYPES)} topic, such as a '
                       "pool tracker's or mock/odometry): a track needs the pose it swam")
    if len(poses) > 1:
        raise RunError(f'{path}: several pose sources ({", ".join(poses)}): choose one with '
                       '--pose-topic')
    return poses[0]


def _yaw(orientation) -> float:
    q = orientation
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def _pose_of(message) -> tuple[float, float, float]:
    pose = message.pose.pose if hasattr(message, 'twist') else message.pose
    return pose.position.x, pose.position.y, _yaw(pose.orientation)


def _shafts_of(message, geometry: Geometry) -> tuple[float, float, float, float] | None:
    """(left spread servo, left swing, right spread servo, right swing) (rad), or None."""
    if hasattr(message, 'left'):   # FlipperCommand: total spreads to servo angles
        sides = (message.left, message.right)
        return tuple(value for side in sides for value in (
            float(servo_from_spread(geometry, side.spread_angle)), side.swing_angle))
    index = {name: i for i, name in enumerate(message.name)}
    if not all(name in index for name in JOINTS) or len(message.position) < len(message.name):
        return None
    return tuple(message.position[index[name]] for name in JOINTS)


def read_track(path: str | Path, geometry: Geometry, pose_topic: str | None = None) -> TrackRun:
    """Return a bag's track: its shafts and its poses from the first shaft sample (at rest)."""
    path = Path(path)
    try:
        reader = BagReader(path)
        topics = reader.topics()
    except BagError as error:
        raise RunError(str(error)) from error
    pose = _pose_topic(path, topics, pose_topic)
    shaft = next((found for suffix, kind in SHAFT_TOPICS
                  if (found := _pick(topics, suffix, kind))), None)
    if shaft is None:
        raise RunError(f'{path}: no shafts: it needs joint_states, mock/joint_states or '
                       'flipper/command')
    current = _pick(topics, 'water_current', CURRENT_TYPE)
    shafts, poses, currents = [], [], []
    try:
        for record, message in ros_messages(reader, {pose, shaft} | ({current} - {None})):
            if record.topic == shaft and (values := _shafts_of(message, geometry)):
                shafts.append((_stamp(message), *values))
            elif record.topic == pose:
                poses.append((_stamp(message), *_pose_of(message)))
            elif (speed := incident_water_speed(message.vector.x)) is not None:
                currents.append(speed)
    except BagError as error:
        raise RunError(str(error)) from error
    return _track(path, shaft, shafts, poses, max(currents, default=0.0))


def _filled(values: np.ndarray) -> np.ndarray:
    """NaN (a channel not yet commanded) replaced by the last value before it, or the first."""
    out = values.copy()
    for row in out:
        finite = np.flatnonzero(np.isfinite(row))
        if not finite.size:
            row[:] = 0.0
            continue
        index = np.maximum.accumulate(np.where(np.isfinite(row), np.arange(row.size), 0))
        row[:] = row[np.maximum(index, finite[0])]
    return out


def _track(path: Path, shaft_topic: str, shafts: list, poses: list,
           water_speed: float) -> TrackRun:
    if len(shafts) < 2 or len(poses) < 2:
        raise RunError(f'{path}: too little to fit: {len(shafts)} shaft samples '
                       f'({shaft_topic}) and {len(poses)} poses')
    shafts, poses = np.array(sorted(shafts)), np.array(sorted(poses))
    start = shafts[0, 0]
    values = _filled(shafts[:, 1:].T)
    time = shafts[:, 0] - start
    keep = poses[:, 0] >= start
    pose_time, (x, y, yaw) = poses[keep, 0] - start, poses[keep, 1:].T
    if pose_time.size < 2:
        raise RunError(f'{path}: no pose after the first shaft sample')
    cos, sin = math.cos(yaw[0]), math.sin(yaw[0])
    dx, dy = x - x[0], y - y[0]
    local = np.array([cos * dx + sin * dy, -sin * dx + cos * dy, np.unwrap(yaw) - yaw[0]])
    early = pose_time <= pose_time[0] + START_WINDOW_S
    if early.sum() >= 2:
        speed = math.hypot(*local[:2, early][:, -1]) / max(pose_time[early][-1] - pose_time[0],
                                                           1e-9)
        if speed > AT_REST_M_S:
            raise RunError(f'{path}: the robot moves at {speed:.2f} m/s where the recording '
                           'starts; the fit swims from rest (start recording before the swim)')
    spread = values[[JOINTS.index(f'{side}_spread_servo') for side in SIDES]]
    swing = values[[JOINTS.index(f'{side}_swing') for side in SIDES]]
    return TrackRun(path.name, time, spread, swing, pose_time, local, water_speed)
