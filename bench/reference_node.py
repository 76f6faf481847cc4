"""The CPU unit of bench/cpu_budget.py: one bare rclpy node, a 50 Hz timer publishing a Float64.

Run by cpu_budget.py beside the node set, in the same window, so that every process's
CPU can be given in units of it (machines differ in speed; the ratio travels).
"""

import rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import Float64

RATE_HZ = 50.0


def spin_until_stopped(node) -> None:
    """Spin a bench's node until Ctrl-C, SIGTERM's shutdown or an external one; shut down."""
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()


def main() -> None:
    rclpy.init()
    node = rclpy.create_node('cpu_reference')
    publisher = node.create_publisher(Float64, 'cpu_reference', 10)
    node.create_timer(1.0 / RATE_HZ, lambda: publisher.publish(Float64(data=1.0)))
    spin_until_stopped(node)


if __name__ == '__main__':
    main()
