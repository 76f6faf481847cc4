"""Throwaway peer: publish one FlipperCommand (fields as JSON in argv[1]) at 20 Hz."""

import json
from pathlib import Path
import sys

import rclpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from ros_helpers import fill_message, spin_peer  # noqa: E402

from flipper_interfaces_msgs.msg import FlipperCommand  # noqa: E402


def main() -> None:
    rclpy.init()
    node = rclpy.create_node('test_command_publisher')
    message = fill_message(FlipperCommand(), json.loads(sys.argv[1]))
    publisher = node.create_publisher(FlipperCommand, 'flipper/command', 10)
    node.create_timer(0.05, lambda: publisher.publish(message))
    spin_peer(node)


if __name__ == '__main__':
    main()
