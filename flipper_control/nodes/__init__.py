"""flipper_control.nodes: one thin ROS node per file (DESIGN.md).

A node process takes SIGINT/SIGTERM from its first line of Python: a signal that arrived
while rclpy, numpy and scipy were still importing was lost (the node then ran on, deaf to
it). The flag set here is the one run_node stops on.
"""

import importlib
from pathlib import Path
import signal
import sys
import threading

from flipper_control.stop_signals import STOP_SIGNALS

STOP_REQUESTED = threading.Event()
# The node executables (= their module names here); tools keep Python's own Ctrl-C.
NODE_CLASSES = {'mock_hardware': 'MockHardware', 'servo_driver': 'ServoDriver',
                'gait_phase': 'GaitPhase', 'estimator': 'Estimator', 'recorder': 'Recorder',
                'replay': 'Replay', 'foxglove_server': 'FoxgloveServer',
                'state_publisher': 'StatePublisher'}
NODES = tuple(NODE_CLASSES)


def node_class(name: str) -> type:
    """Return the node class of an executable (imported on demand: rclpy is heavy).

    Each is built as rclpy's Node is: `node_class(name)(namespace=..., context=...,
    cli_args=['--ros-args', ...], parameter_overrides=[...])`.
    """
    if name not in NODE_CLASSES:
        raise KeyError(f'no node {name!r}; the nodes are {", ".join(NODES)}')
    return getattr(importlib.import_module(f'flipper_control.nodes.{name}'), NODE_CLASSES[name])


def _started_as_node() -> bool:
    """Tell a node process from an import by tests or tools (their Ctrl-C stays theirs).

    The installed scripts are lib/flipper_control/<node> (and flipper_container, which
    runs several); `python -m flipper_control.nodes.<node>` shows in sys.orig_argv.
    """
    return Path(sys.argv[0]).name in (*NODES, 'flipper_container') or any(
        f'flipper_control.nodes.{name}' in sys.orig_argv for name in NODES) or (
        'flipper_control.tools.container' in sys.orig_argv)


if _started_as_node() and threading.current_thread() is threading.main_thread():
    for _number in STOP_SIGNALS:
        signal.signal(_number, lambda *_: STOP_REQUESTED.set())
