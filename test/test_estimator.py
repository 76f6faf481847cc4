"""The estimator node's numbers (in this process): commanded and measured against the model."""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
import pytest
from ros_helpers import spin_until, wait_for_publisher
from sensor_msgs.msg import JointState

from flipper_control.hardware.calibration import JOINTS
from flipper_control.model.estimate import table_estimate_pair
from flipper_control.model.evaluate import ModelTable
from flipper_control.model.geometry import load_geometry
from flipper_control.model.kinematics import servo_of_spread
from flipper_control.namespace import estimator_status_name
from flipper_interfaces_msgs.msg import FlipperCommand, FlipperEstimate

pytestmark = [pytest.mark.system, pytest.mark.timeout(90)]

# The estimator's default path: the model's table (test_model bounds it against the exact).
TABLE = ModelTable(load_geometry())
SIDE_FIELDS = ('servo_angle', 'spread_angle', 'area', 'thrust', 'drag', 'swing_speed',
               'servo_torque_required')


def _assert_side_matches(side, expected: dict) -> None:
    for name in SIDE_FIELDS:
        assert getattr(side, name) == pytest.approx(expected[name], rel=1e-9, abs=1e-12), name
    assert list(side.sub_areas) == pytest.approx(expected['sub_areas'], rel=1e-9)
    assert list(side.toe_angles) == pytest.approx(expected['toe_angles'], rel=1e-9)


@pytest.fixture
def estimator(graph, probe):
    """Start the estimator in this process; return the probe, its estimates and the graph."""
    graph.start('estimator')
    received: list[FlipperEstimate] = []
    probe.create_subscription(FlipperEstimate, 'flipper/estimate', received.append, 50)
    wait_for_publisher(probe, 'flipper/estimate', 30.0)
    return probe, received, graph


def test_commanded_spreads_and_swing_rates_give_the_models_estimate(estimator):
    node, received, _ = estimator
    publisher = node.create_publisher(FlipperCommand, 'flipper/command', 10)
    command = FlipperCommand(phase=FlipperCommand.PHASE_PUSH)
    command.left.spread_angle, command.left.swing_velocity = math.radians(155), 5.0
    command.right.spread_angle, command.right.swing_velocity = math.radians(85), 5.0

    def commanded() -> list[FlipperEstimate]:
        publisher.publish(command)
        return [e for e in received if e.source == FlipperEstimate.SOURCE_COMMANDED]
    spin_until(node, commanded, 30.0, 'a commanded estimate')
    estimate = commanded()[-1]
    expected = table_estimate_pair(TABLE, tuple(servo_of_spread(
        [command.left.spread_angle, command.right.spread_angle])), (5.0, 5.0), (0.0, 0.0))
    _assert_side_matches(estimate.left, expected.left)
    _assert_side_matches(estimate.right, expected.right)
    assert estimate.total_thrust == pytest.approx(expected.total_thrust, rel=1e-9)
    assert estimate.yaw_moment == pytest.approx(expected.yaw_moment, rel=1e-9)
    # The frames of urdf/flipper_robot.urdf: the body for the pair, each toe pivot per side.
    assert (estimate.header.frame_id, estimate.left.frame_id, estimate.right.frame_id) == (
        'base_link', 'left_flipper', 'right_flipper')


def test_measured_servo_angles_and_swing_rate_from_two_readings(estimator):
    node, received, _ = estimator
    publisher = node.create_publisher(JointState, 'joint_states', 10)
    readings = [(0.0, {'left_spread_servo': 0.5, 'right_spread_servo': 1.0, 'left_swing': 0.1,
                       'right_swing': -0.1}),
                (0.1, {'left_spread_servo': 0.5, 'right_spread_servo': 1.0, 'left_swing': 0.4,
                       'right_swing': -0.2})]

    def measured() -> list[FlipperEstimate]:
        return [e for e in received if e.source == FlipperEstimate.SOURCE_MEASURED
                and abs(e.left.swing_speed) > 0]
    # Once each, after the estimator has matched: a flood of repeats moves its body (each
    # pair steps it) before the first estimate this test checks at rest.
    spin_until(node, lambda: publisher.get_subscription_count() >= 1, 30.0, 'the estimator')
    for stamp, positions in readings:
        message = JointState(name=list(JOINTS), position=[positions[n] for n in JOINTS])
        message.header.stamp.sec, message.header.stamp.nanosec = 100, int(stamp * 1e9)
        publisher.publish(message)
    spin_until(node, measured, 30.0, 'a measured estimate with a swing rate')
    estimate = measured()[0]   # the body still at rest (later ones meet its flow)
    # rates: (0.4 - 0.1) / 0.1 = 3 rad/s left, (-0.2 + 0.1) / 0.1 = -1 rad/s right
    expected = table_estimate_pair(TABLE, (0.5, 1.0), (3.0, -1.0), (0.0, 0.0))
    _assert_side_matches(estimate.left, expected.left)
    _assert_side_matches(estimate.right, expected.right)


def test_after_a_push_an_open_flipper_held_still_drags_in_the_moving_bodys_flow(estimator):
    # The estimator dead-reckons the body from its measured estimates (model/body.py), so
    # in the glide after a push the open flippers meet the water the body moves through.
    node, received, _ = estimator
    publisher = node.create_publisher(JointState, 'joint_states', 10)
    swings = [0.1 * i for i in range(15)] + [1.4] * 5   # 5 rad/s for 0.3 s, then held
    stamps = [int(i * 0.02e9) for i in range(len(swings))]

    def glide() -> list[FlipperEstimate]:
        for nanosec, swing in zip(stamps, swings):
            message = JointState(name=list(JOINTS), position=[
                {'left_spread_servo': 1.0, 'right_spread_servo': 1.0}.get(name, swing)
                for name in JOINTS])
            message.header.stamp.sec, message.header.stamp.nanosec = 200, nanosec
            publisher.publish(message)
        return [e for e in received if e.source == FlipperEstimate.SOURCE_MEASURED
                and e.header.stamp.sec == 200 and e.header.stamp.nanosec == stamps[-1]]
    spin_until(node, glide, 30.0, 'the estimate of the last glide reading')
    last = glide()[-1]
    assert last.left.swing_speed == 0.0 and last.left.thrust == 0.0
    assert last.left.drag > 0.0 and last.net_force < 0.0   # still water: the body's own flow


def test_a_command_outside_the_spread_range_is_rejected_and_counted(estimator):
    node, received, graph = estimator
    statuses = []   # the estimator's own status on /diagnostics (bringup's heartbeat of it)
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda array: statuses.extend(
        s for s in array.status if s.name == estimator_status_name('')), 10)
    spin_until(node, lambda: statuses, 30.0, "the estimator's status")
    assert statuses[-1].level == DiagnosticStatus.OK
    publisher = node.create_publisher(FlipperCommand, 'flipper/command', 10)
    command = FlipperCommand()
    command.left.spread_angle = 4.0   # > pi
    spin_until(node, lambda: publisher.publish(command) or 'so far)' in graph.log_text(),
               30.0, 'the rejection logged')
    assert not [e for e in received if e.source == FlipperEstimate.SOURCE_COMMANDED]
    assert 'flipper/command ignored: missing, NaN, inf or out-of-range values (1 so far)' \
        in graph.log_text()
    # The status after a rejection is WARN (the one after it OK again, if none follow).
    def warned() -> list:
        return [s for s in statuses if s.level == DiagnosticStatus.WARN]
    spin_until(node, warned, 5.0, 'a WARN status')
    values = {kv.key: kv.value for kv in warned()[0].values}
    assert int(values['rejected_inputs']) >= 1 and values['model'] == 'table'
    assert 'inputs rejected since the last status' in warned()[0].message


def test_a_water_current_in_another_frame_is_refused_not_used_untransformed(estimator):
    node, received, graph = estimator
    water = node.create_publisher(Vector3Stamped, 'water_current', 10)
    message = Vector3Stamped()
    message.header.frame_id, message.vector.x = 'world', -0.3
    spin_until(node, lambda: water.publish(message) or 'so far)' in graph.log_text(), 30.0,
               'the refusal logged')
    assert "water_current ignored: frame 'world' is not 'base_link'" in graph.log_text()
