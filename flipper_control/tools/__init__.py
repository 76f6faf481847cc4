"""Command-line front ends and the bring-up (ROS-facing, may import rclpy).

flipperctl takes SIGINT/SIGTERM from its first line of Python, as the nodes do
(flipper_control/nodes/__init__.py): a signal during the rclpy import is kept in
EARLY_SIGNALS and acted on (exit 130) instead of ending in a traceback.
"""

from pathlib import Path
import signal
import sys
import threading

from flipper_control.stop_signals import STOP_SIGNALS

EARLY_SIGNALS: list[int] = []
EXIT_INTERRUPTED = 130   # 128 + SIGINT, as shells report a Ctrl-C


def _started_as_flipperctl() -> bool:
    return Path(sys.argv[0]).name == 'flipperctl' or (
        'flipper_control.tools.flipperctl' in sys.orig_argv)


if _started_as_flipperctl() and threading.current_thread() is threading.main_thread():
    for _number in STOP_SIGNALS:
        signal.signal(_number, lambda number, _frame: EARLY_SIGNALS.append(number))
