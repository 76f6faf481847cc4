"""Throwaway peer: bringup's ROS teardown (close_ros) with a node destroy that never returns.

It stands for Fast DDS hanging in a publisher's destructor after every child stopped (seen
once: `ResourceEvent::unregister_timer` waiting forever), which left a bringup no signal
could stop.
"""

import sys

import rclpy
from rclpy.node import Node

from flipper_control.tools.bringup import close_ros
from flipper_control.tools.liveness import LivenessWatch


def never_returns(self) -> None:
    while True:
        pass


if __name__ == '__main__':
    rclpy.init()
    watch = LivenessWatch(['estimator'])
    Node.destroy_node = never_returns   # rclpy's, as the hang was under it
    print('closing', flush=True)
    close_ros(watch, 0)
    sys.exit(3)   # not reached: the bound exits with the given code
