"""flipper_control.nodes: one thin ROS node per file (DESIGN.md).

A node process takes SIGINT/SIGTERM from its first line of Python: a signal that arrived
while rclpy, numpy and scipy were still importing was lost (the node then ran on, deaf to
it). The flag set here is the one run_node stops on.
"""

from pathlib import Path
import signal
import sys
import threading

STOP_REQUESTED = threading.Event()
# The node executables (= their module names here); tools keep Python's own Ctrl-C.
NODES = ('mock_hardware', 'servo_driver', 'gait_phase', 'estimator', 'recorder', 'replay',
         'foxglove_server')


def _started_as_node() -> bool:
    """Tell a node process from an import by tests or tools (their Ctrl-C stays theirs).

    The installed scripts are lib/flipper_control/<node>; `python -m
    flipper_control.nodes.<node>` shows in sys.orig_argv.
    """
    return Path(sys.argv[0]).name in NODES or any(
        f'flipper_control.nodes.{name}' in sys.orig_argv for name in NODES)


if _started_as_node() and threading.current_thread() is threading.main_thread():
    for _number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_number, lambda *_: STOP_REQUESTED.set())
