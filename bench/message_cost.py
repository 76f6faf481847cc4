"""What a message costs in Python on its way out or in: the estimator's estimate, a command read.

Run: source scripts/env.sh && python bench/message_cost.py [--calls 3000]
In this process, no reader (so no send): the estimator node's handlers for a command and a
joint_states (the model on its table, the estimate packed and published), and a
FlipperCommand read from its bytes by nodes/fixed_cdr.FlatReader against rclpy's
deserialize_message. Medians of 5 repeats, us a call.
"""

import argparse
import os
import statistics
import time


def _per_call_us(call, calls: int) -> float:
    for _ in range(calls // 10):   # warm
        call()
    times = []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(calls):
            call()
        times.append((time.perf_counter() - start) / calls * 1e6)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--calls', type=int, default=3000)
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', '97')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from flipper_control.hardware.calibration import JOINTS
    from flipper_control.nodes.estimator import Estimator
    from flipper_control.nodes.fixed_cdr import FlatReader
    from flipper_interfaces_msgs.msg import FlipperCommand

    rclpy.init()
    estimator = Estimator()
    command = FlipperCommand()
    command.header.frame_id = 'base_link'
    command.left.spread_angle, command.right.spread_angle = 1.0, 1.2
    command.left.swing_velocity = 0.5
    joints = JointState(name=list(JOINTS), position=[0.5, 0.6, 0.1, 0.2][:len(JOINTS)])

    def on_joints() -> None:   # a reading 20 ms after the last
        stamp = joints.header.stamp
        stamp.sec, stamp.nanosec = divmod(stamp.sec * 10**9 + stamp.nanosec + 20_000_000,
                                          10**9)
        estimator._on_joints(joints)

    data, reader = serialize_message(command), FlatReader(FlipperCommand)
    rows = [('estimate of a command (estimator._on_command)',
             lambda: estimator._on_command(command)),
            ('estimate of a joint_states (estimator._on_joints)', on_joints),
            ('FlipperCommand read by FlatReader', lambda: reader.read(data)),
            ('FlipperCommand by rclpy deserialize_message',
             lambda: deserialize_message(data, FlipperCommand))]
    print(f'us a call, median of 5 repeats of {args.calls}')
    for label, call in rows:
        print(f'  {label:>52} {_per_call_us(call, args.calls):8.1f}')
    estimator.destroy_node()
    rclpy.shutdown()


if __name__ == '__main__':
    main()
