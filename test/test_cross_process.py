"""Interfaces over DDS between OS processes (the foundation's contract)."""

import json
import math

import pytest
from rclpy.action import ActionClient
from ros_helpers import (
    assert_message_fields,
    NodeProcess,
    spin_until,
    spin_until_future,
    wait_for_action,
    wait_for_service,
)

from flipper_interfaces_msgs.action import Swim
from flipper_interfaces_msgs.msg import FlipperCommand, GaitParams
from flipper_interfaces_msgs.srv import SetGait

pytestmark = pytest.mark.ros

COMMAND_FIELDS = {
    'header': {'stamp': {'sec': 1234, 'nanosec': 567890}, 'frame_id': 'base_link'},
    'phase': FlipperCommand.PHASE_GLIDE,
    'stroke': 4242,
    'left': {'spread_angle': 2.5, 'swing_angle': -0.25, 'swing_velocity': 13.0},
    'right': {'spread_angle': 0.125, 'swing_angle': 0.5, 'swing_velocity': -2.0},
}


def test_flipper_command_crosses_processes_intact(ros_node):
    received = []
    ros_node.create_subscription(FlipperCommand, 'flipper/command', received.append, 10)
    with NodeProcess.peer('command_publisher.py', json.dumps(COMMAND_FIELDS)) as peer:
        try:
            spin_until(ros_node, lambda: received, 20.0, 'a FlipperCommand from the peer')
        except TimeoutError:
            pytest.fail(f'no message; peer output:\n{peer.output()}')
    assert_message_fields(received[0], COMMAND_FIELDS)


def _params(spread: float) -> GaitParams:
    return GaitParams(mode=GaitParams.MODE_SWIM, preset='', left_spread=spread,
                      right_spread=1.5, closed_spread=0.1, swing_amplitude=0.8,
                      push_velocity=13.0, recover_velocity=2.0, glide_duration=0.4)


def test_set_gait_round_trips_and_rejects_across_processes(ros_node):
    client = ros_node.create_client(SetGait, 'flipper/set_gait')
    with NodeProcess.peer('gait_servers.py'):
        wait_for_service(client, 20.0)
        good = spin_until_future(ros_node, client.call_async(SetGait.Request(params=_params(2.7))),
                                 10.0, 'SetGait response')
        bad = spin_until_future(ros_node, client.call_async(SetGait.Request(params=_params(4.0))),
                                10.0, 'SetGait response')
    assert good.success and good.applied.left_spread == 2.7
    assert good.applied.recover_velocity == 2.0
    assert not bad.success and 'pi' in bad.message


def test_swim_action_gives_feedback_and_result_across_processes(ros_node):
    client = ActionClient(ros_node, Swim, 'flipper/swim')
    feedback = []
    with NodeProcess.peer('gait_servers.py'):
        wait_for_action(client, ros_node, Swim, 'flipper/swim', 20.0)
        goal = Swim.Goal(params=_params(math.radians(155)), strokes=3)
        send = client.send_goal_async(
            goal, feedback_callback=lambda f: feedback.append(f.feedback))
        handle = spin_until_future(ros_node, send, 10.0, 'goal acceptance')
        assert handle.accepted
        result = spin_until_future(ros_node, handle.get_result_async(), 10.0, 'Swim result').result
    assert result.strokes_completed == 3
    assert result.predicted_distance == pytest.approx(0.15)
    assert [f.stroke for f in feedback][-1] == 3
    assert {f.phase for f in feedback} == {FlipperCommand.PHASE_PUSH, FlipperCommand.PHASE_GLIDE,
                                           FlipperCommand.PHASE_RECOVER}
    client.destroy()
