"""A pool rehearsal on the mock: the simulated body swims what the stroke model predicts.

The mock integrates the body from its simulated servo shafts with the model the prediction
uses (model/body.py). The prediction assumes the commanded swing; the shafts lag it (first
order, 50 ms) and the first push of a swim snaps the swing from neutral back to -A/2 at full
servo speed, so the comparison starts at the end of the first stroke, from the mock body's
own speed there, with a gait slow enough for the servo to follow (docs/visualization.md). The
set runs in this process (test/inprocess.py).
"""

import math

from nav_msgs.msg import Odometry
import pytest
from rclpy.action import ActionClient
from ros_helpers import spin_until, spin_until_future, wait_for_server, wait_for_service
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from flipper_control.hardware.calibration import JOINTS
from flipper_control.model.body import SwimmingBody
from flipper_control.model.evaluate import ModelTable
from flipper_control.model.geometry import load_geometry
from flipper_control.model.kinematics import SIDES
from flipper_control.model.stroke import predict_swim, STROKE_FIELDS, StrokeParams
from flipper_control.phases import Phase
from flipper_interfaces_msgs.action import Swim
from flipper_interfaces_msgs.msg import GaitParams, GaitState

pytestmark = [pytest.mark.system, pytest.mark.timeout(150)]

STROKES = 3   # the first is the snap from neutral: two compared (the module docstring)


@pytest.fixture(scope='module')
def rehearsal(graph, tmp_path_factory):
    """Bringup's set in this process, for the module."""
    folder = tmp_path_factory.mktemp('rehearsal')
    return graph.start_set(folder, '--link', str(folder / 'maestro'), '--no-record',
                           '--no-foxglove')


def _swim(node, params: GaitParams, odometry: list, states: list) -> Swim.Result:
    reset = node.create_client(Trigger, 'mock_hardware/reset_pose')
    wait_for_service(reset, 60.0)
    swim = ActionClient(node, Swim, 'flipper/swim')
    wait_for_server(swim, node, 'flipper/swim', 60.0)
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


def _integrated(geometry, shafts: list[JointState]) -> float:
    """Drive the model's body by the mock's reported shafts; return x (m) after the last."""
    table, body = ModelTable(geometry, samples=257), SwimmingBody(geometry)   # the mock's
    spread = [JOINTS.index(f'{side}_spread_servo') for side in SIDES]
    swing = [JOINTS.index(f'{side}_swing') for side in SIDES]
    for before, after in zip(shafts, shafts[1:]):
        dt = _seconds(after.header.stamp) - _seconds(before.header.stamp)
        if dt <= 0.0:   # the mock steps only forward
            continue
        body.step(dt, *(table.clipped_net_force(after.position[s], (
            after.position[w] - before.position[w]) / dt, flow)
            for s, w, flow in zip(spread, swing, body.flows())))
    return body.pose.x


def test_the_mock_body_is_the_models_body_and_the_prediction_the_model(rehearsal, probe):
    odometry: list[Odometry] = []
    states: list[GaitState] = []
    shafts: list[JointState] = []
    probe.create_subscription(Odometry, 'mock/odometry', odometry.append, 500)
    probe.create_subscription(GaitState, 'flipper/gait_state', states.append, 100)
    probe.create_subscription(JointState, 'mock/joint_states', shafts.append, 500)
    spread = math.radians(85)
    # Kept-open recovery (the spread servo never moves); a swing the servo can follow.
    stroke = StrokeParams(spread, spread, spread, swing_amplitude=0.8, push_velocity=2.0,
                          recover_velocity=0.5, glide_duration=0.3)
    result = _swim(probe, GaitParams(mode=GaitParams.MODE_SWIM, **{
        name: getattr(stroke, name) for name in STROKE_FIELDS}), odometry, states)
    assert result.strokes_completed == STROKES
    geometry = load_geometry()
    # The action's prediction is the stroke model's, for the goal's own stroke count.
    assert result.predicted_distance == pytest.approx(
        predict_swim(geometry, stroke, STROKES).distance, rel=1e-9)
    # The mock's body is the same model driven by its true shafts: integrated here from
    # mock/joint_states (same stamps as mock/odometry), from the reset to the end.
    at_rest = max(_seconds(m.header.stamp) for m in odometry
                  if m.pose.pose.position.x == 0.0 and m.twist.twist.linear.x == 0.0)
    end = _stroke_starts(states)[STROKES] + sum(stroke.durations)
    spin_until(probe, lambda: _seconds(odometry[-1].header.stamp) > end, 10.0, 'the end')
    window = [m for m in shafts if at_rest <= _seconds(m.header.stamp) <= end]
    # Before the first command frame the channels have no pulses (NaN) and the body is at
    # rest: the model's integration starts at the first state with every shaft powered.
    window = window[next(i for i, m in enumerate(window) if all(map(math.isfinite, m.position))):]
    assert all(math.isfinite(p) for m in window for p in m.position), 'pulses off mid-swim'
    # mock/odometry comes at every n-th shaft step (odometry_rate): end the window on one.
    swum = {_seconds(m.header.stamp): m.pose.pose.position.x for m in odometry}
    window = window[:max(i for i, m in enumerate(window) if _seconds(m.header.stamp) in swum) + 1]
    mock = swum[_seconds(window[-1].header.stamp)]
    integrated = _integrated(geometry, window)
    print(f'mock body {mock * 100:.3f} cm, the model on its shafts {integrated * 100:.3f} cm, '
          f'predicted for the commanded swing {result.predicted_distance * 100:.2f} cm')
    assert abs(integrated) > 1e-3
    assert mock == pytest.approx(integrated, rel=0.05, abs=2e-4)
    final = odometry[-1].pose.pose
    assert abs(final.position.y) < 1e-6 and abs(final.orientation.z) < 1e-6   # symmetric


def test_a_left_turn_turns_the_mock_body_left(rehearsal, probe):
    odometry: list[Odometry] = []
    probe.create_subscription(Odometry, 'mock/odometry', odometry.append, 100)
    _swim(probe, GaitParams(mode=GaitParams.MODE_SWIM, preset='turn_left_85'), odometry, [])
    end = odometry[-1]
    yaw = 2 * math.atan2(end.pose.pose.orientation.z, end.pose.pose.orientation.w)
    assert yaw > 0.0 and end.pose.pose.position.y > 0.0
