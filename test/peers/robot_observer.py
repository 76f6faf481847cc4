"""Throwaway peer on the robot's side: print one JSON line per event, with time.time().

Events: {"event": "pulses", "on": bool} when the mock's channels gain or lose pulses,
{"event": "lock"} for the first estop_lock message after silence (argv[1] s), and
{"event": "driver", "estop_lock": ..., "estop": ...} when the driver's view changes.
"""

import json
import math
from pathlib import Path
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ros_helpers import spin_peer  # noqa: E402

from flipper_control.namespace import driver_status  # noqa: E402


def main() -> None:
    silence_s = float(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node('test_robot_observer')
    state = {'pulses': None, 'lock_heard': -math.inf}

    def say(**event) -> None:
        print(json.dumps({'t': time.time(), **event}), flush=True)

    def on_mock(message: JointState) -> None:
        pulses = any(math.isfinite(p) for p in message.position)
        if pulses != state['pulses']:
            state['pulses'] = pulses
            say(event='pulses', on=pulses)

    def on_lock(_message: Bool) -> None:
        now = time.monotonic()
        if now - state['lock_heard'] > silence_s:
            say(event='lock')
        state['lock_heard'] = now

    def on_diagnostics(message: DiagnosticArray) -> None:
        status = driver_status(message, '')
        values = {kv.key: kv.value for kv in status.values} if status else {}
        view = (values.get('estop_lock'), values.get('estop'))
        if status is not None and view != state.get('driver'):
            state['driver'] = view
            say(event='driver', estop_lock=view[0], estop=view[1])

    node.create_subscription(JointState, 'mock/joint_states', on_mock, 10)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    node.create_subscription(Bool, 'estop_lock', on_lock, 10)
    spin_peer(node)


if __name__ == '__main__':
    main()
