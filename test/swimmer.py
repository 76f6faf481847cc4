"""What a user of the node set sees: gait states, mock positions, estimates, diagnostics."""

import time

from rclpy.action import ActionClient
from ros_helpers import (
    DriverDiagnostics,
    spin_until,
    spin_until_future,
    wait_for_action,
    wait_for_service,
)
from sensor_msgs.msg import JointState

from flipper_interfaces_msgs.action import Swim
from flipper_interfaces_msgs.msg import FlipperEstimate, GaitParams, GaitState
from flipper_interfaces_msgs.srv import SetGait


class Swimmer:
    """What a user sees: gait states, mock positions, estimates, diagnostics."""

    def __init__(self, node, namespace: str = '') -> None:
        self.node, self.namespace = node, namespace
        self.states: list[GaitState] = []
        self.mock: list[tuple[float, dict]] = []       # true shaft angles (the mock's)
        self.reported: list[tuple[float, dict]] = []   # the driver's Get Position feedback
        self.sources: set[int] = set()
        self.diagnostics = DriverDiagnostics(node, namespace)
        name = self.name
        node.create_subscription(GaitState, name('flipper/gait_state'), self.states.append, 100)
        node.create_subscription(JointState, name('mock/joint_states'), lambda m: self.mock.append(
            (time.monotonic(), dict(zip(m.name, m.position)))), 100)
        node.create_subscription(JointState, name('joint_states'), lambda m: self.reported.append(
            (time.monotonic(), dict(zip(m.name, m.position)))), 100)
        node.create_subscription(FlipperEstimate, name('flipper/estimate'),
                                 lambda m: self.sources.add(m.source), 100)
        self.swim = ActionClient(node, Swim, name('flipper/swim'))
        self.set_gait = node.create_client(SetGait, name('flipper/set_gait'))

    def name(self, relative: str) -> str:
        """Return the robot's name for a relative topic or service (the test node is at /)."""
        return f'{self.namespace}/{relative}' if self.namespace else relative

    def ready(self, patience: float = 1.0) -> 'Swimmer':
        """Wait for the set, idle and parked; patience scales the waits (SCHED_IDLE sets)."""
        spin_until(self.node, lambda: self.diagnostics.get('active') == 'True', 60.0 * patience,
                   'servo_driver active under bringup')
        wait_for_action(self.swim, self.node, Swim, self.name('flipper/swim'), 30.0 * patience)
        wait_for_service(self.set_gait, 30.0 * patience)
        self.call(GaitParams(mode=GaitParams.MODE_STOP))
        spin_until(self.node, lambda: self.states and self.states[-1].phase == 0, 10.0, 'idle')
        spin_until(self.node, lambda: len(self.mock) > 5, 10.0, 'mock/joint_states flowing')
        return self

    def call(self, params: GaitParams) -> SetGait.Response:
        return spin_until_future(self.node, self.set_gait.call_async(
            SetGait.Request(params=params)), 10.0, 'SetGait')

    def send(self, preset: str, strokes: int, feedback: list | None = None):
        goal = Swim.Goal(params=GaitParams(mode=GaitParams.MODE_SWIM, preset=preset),
                         strokes=strokes)
        handle = spin_until_future(self.node, self.swim.send_goal_async(
            goal, feedback_callback=(lambda f: feedback.append(f.feedback)) if feedback is not None
            else None), 10.0, 'goal acceptance')
        assert handle.accepted
        return handle

    def observe(self, seconds: float) -> None:
        """Keep taking messages for a fixed window: for checks that nothing changes in it."""
        end = time.monotonic() + seconds
        spin_until(self.node, lambda: time.monotonic() > end, seconds + 1.0)
