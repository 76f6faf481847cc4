"""Throwaway peer: a SetGait service and a Swim action server with simple, checkable rules."""

import math
from pathlib import Path
import sys
import time

import rclpy
from rclpy.action import ActionServer
from rclpy.executors import MultiThreadedExecutor

from flipper_interfaces_msgs.action import Swim
from flipper_interfaces_msgs.msg import FlipperCommand
from flipper_interfaces_msgs.srv import SetGait

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ros_helpers import spin_peer  # noqa: E402

STROKE_DISTANCE_M = 0.05


def set_gait(request: SetGait.Request, response: SetGait.Response) -> SetGait.Response:
    params = request.params
    spreads = (params.left_spread, params.right_spread, params.closed_spread)
    if not all(0.0 <= s <= math.pi for s in spreads):
        response.success = False
        response.message = 'spread outside [0, pi]'
        return response
    response.success = True
    response.message = 'applied'
    response.applied = params
    return response


def swim(goal_handle) -> Swim.Result:
    feedback = Swim.Feedback()
    for stroke in range(1, goal_handle.request.strokes + 1):
        for phase in (FlipperCommand.PHASE_PUSH, FlipperCommand.PHASE_GLIDE,
                      FlipperCommand.PHASE_RECOVER):
            feedback.stroke = stroke
            feedback.phase = phase
            feedback.predicted_distance = STROKE_DISTANCE_M * stroke
            goal_handle.publish_feedback(feedback)
            time.sleep(0.01)
    goal_handle.succeed()
    result = Swim.Result()
    result.strokes_completed = goal_handle.request.strokes
    result.predicted_distance = STROKE_DISTANCE_M * result.strokes_completed
    result.message = 'done'
    return result


def main() -> None:
    rclpy.init()
    node = rclpy.create_node('test_gait_servers')
    node.create_service(SetGait, 'flipper/set_gait', set_gait)
    ActionServer(node, Swim, 'flipper/swim', swim)
    spin_peer(node, MultiThreadedExecutor())


if __name__ == '__main__':
    main()
