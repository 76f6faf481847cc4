"""A pool rehearsal on the mock: the simulated body swims what the stroke model predicts.

The mock integrates the body from its simulated servo shafts with the model the prediction
uses (model/body.py). The prediction assumes the commanded swing; the shafts lag it (first
order, 50 ms) and the first push of a swim snaps the swing from neutral back to -A/2 at full
servo speed, so the comparison starts at the end of the first stroke, from the mock body's
own speed there, with a gait slow enough for the servo to follow (docs/visualization.md). In
its own module so that no other bringup shares the ROS domain.
"""

import math
import shutil

from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.action import ActionClient
from ros_helpers import NodeProcess, spin_until, spin_until_future, wait_for_service
from std_srvs.srv import Trigger

from flipper_control.model.body import SwimmingBody
from flipper_control.model.geometry import load_geometry
from flipper_control.model.stroke import predict_swim, STROKE_FIELDS, stroke_series, StrokeParams
from flipper_control.phases import Phase
from flipper_interfaces_msgs.action import Swim
from flipper_interfaces_msgs.msg import GaitParams, GaitState

pytestmark = [pytest.mark.system, pytest.mark.timeout(150)]

STROKES = 4


@pytest.fixture(scope='module')
def rehearsal(tmp_path_factory):
    folder = tmp_path_factory.mktemp('rehearsal')
    process = NodeProcess([shutil.which('bringup'), '--link', str(folder / 'maestro'),
                           '--runs-dir', str(folder), '--no-record', '--no-foxglove'])
    yield process
    process.stop(timeout=10.0)


def _swim(node, params: GaitParams, odometry: list, states: list) -> Swim.Result:
    reset = node.create_client(Trigger, 'mock_hardware/reset_pose')
    wait_for_service(reset, 60.0)
    swim = ActionClient(node, Swim, 'flipper/swim')
    assert swim.wait_for_server(timeout_sec=60.0)
    spin_until(node, lambda: odometry, 30.0, 'mock/odometry')
    assert spin_until_future(node, reset.call_async(Trigger.Request()), 10.0, 'reset').success
    spin_until(node, lambda: abs(odometry[-1].pose.pose.position.x) < 1e-3, 10.0, 'the origin')
    handle = spin_until_future(node, swim.send_goal_async(
        Swim.Goal(params=params, strokes=STROKES)), 30.0, 'goal acceptance')
    assert handle.accepted
    return spin_until_future(node, handle.get_result_async(), 60.0, 'result').result


def _seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _stroke_starts(states: list[GaitState]) -> dict[int, float]:
    """Stroke number -> the time its PUSH began (node clock, s)."""
    return {s.stroke: _seconds(s.header.stamp) - s.phase_elapsed
            for s in reversed(states) if s.phase == Phase.PUSH}


def _at(odometry: list[Odometry], when: float) -> tuple[float, float]:
    """Position x (m) and speed (m/s) of the mock body at a time, interpolated."""
    times = [_seconds(m.header.stamp) for m in odometry]
    x = [m.pose.pose.position.x for m in odometry]
    v = [m.twist.twist.linear.x for m in odometry]
    return float(np.interp(when, times, x)), float(np.interp(when, times, v))


def test_the_mock_body_swims_the_distance_the_model_predicts(rehearsal, ros_node):
    odometry: list[Odometry] = []
    states: list[GaitState] = []
    ros_node.create_subscription(Odometry, 'mock/odometry', odometry.append, 100)
    ros_node.create_subscription(GaitState, 'flipper/gait_state', states.append, 100)
    spread = math.radians(85)
    # Kept-open recovery (the spread servo never moves); a swing the servo can follow.
    stroke = StrokeParams(spread, spread, spread, swing_amplitude=0.8, push_velocity=2.0,
                          recover_velocity=0.5, glide_duration=0.3)
    result = _swim(ros_node, GaitParams(mode=GaitParams.MODE_SWIM, **{
        name: getattr(stroke, name) for name in STROKE_FIELDS}), odometry, states)
    assert result.strokes_completed == STROKES
    geometry = load_geometry()
    assert result.predicted_distance == pytest.approx(
        predict_swim(geometry, stroke, STROKES).distance, rel=1e-9)
    starts = _stroke_starts(states)
    end = starts[STROKES] + sum(stroke.durations)
    spin_until(ros_node, lambda: _seconds(odometry[-1].header.stamp) > end, 10.0, 'the end')
    x1, v1 = _at(odometry, starts[2])
    x_end, _ = _at(odometry, end)
    # The model from the mock body's own state at the end of stroke 1.
    series = stroke_series(geometry, stroke)
    body = SwimmingBody(geometry)
    body.pose.speed = v1
    steps = np.diff(series.time, append=sum(stroke.durations))
    for _ in range(STROKES - 1):
        for force, dt in zip(series.net_force.sum(axis=0).tolist(), steps.tolist()):
            body.step(dt, force / 2, force / 2)
    print(f'strokes 2-{STROKES}: mock body {(x_end - x1) * 100:.2f} cm, model '
          f'{body.pose.x * 100:.2f} cm; whole swim: mock {x_end * 100:.2f} cm, predicted '
          f'{result.predicted_distance * 100:.2f} cm')
    assert body.pose.x > 0.005
    # The 50 ms shaft lag spreads each push over more time at a lower rate, and the force
    # goes with the rate squared: about a quarter of the model's distance is lost here.
    assert x_end - x1 == pytest.approx(body.pose.x, rel=0.35)
    final = odometry[-1].pose.pose
    assert abs(final.position.y) < 1e-6 and abs(final.orientation.z) < 1e-6   # symmetric


def test_a_left_turn_turns_the_mock_body_left(rehearsal, ros_node):
    odometry: list[Odometry] = []
    ros_node.create_subscription(Odometry, 'mock/odometry', odometry.append, 100)
    _swim(ros_node, GaitParams(mode=GaitParams.MODE_SWIM, preset='turn_left_85'), odometry, [])
    end = odometry[-1]
    yaw = 2 * math.atan2(end.pose.pose.orientation.z, end.pose.pose.orientation.w)
    assert yaw > 0.0 and end.pose.pose.position.y > 0.0
