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


def _started_as_node() -> bool:
    """Tell a node process from an import by tests or tools (their Ctrl-C stays theirs).

    `python -m flipper_control.nodes.X` imports this while argv[0] is still '-m'; the
    installed scripts live in lib/flipper_control/.
    """
    return sys.argv[0] == '-m' or Path(sys.argv[0]).parent.name == 'flipper_control'


if _started_as_node() and threading.current_thread() is threading.main_thread():
    for _number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_number, lambda *_: STOP_REQUESTED.set())
