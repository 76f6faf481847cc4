"""Stop the robot side's node processes with a signal while messages flow; say what failed.

Shared by test_supervision (one round per signal) and bench/stop_rounds.py (many rounds).
"""

from collections.abc import Sequence
from pathlib import Path
import signal
import time

from ros_helpers import executable, NodeProcess, spin_until

PARAMS = Path(__file__).resolve().parents[1] / 'config' / 'flipper_params.yaml'


class TrafficWatch:
    """The newest header stamp heard on the estimate and joint_states topics."""

    def __init__(self, node) -> None:
        from sensor_msgs.msg import JointState

        from flipper_interfaces_msgs.msg import FlipperEstimate
        self.node = node
        self.heard: dict[str, float] = {}
        node.create_subscription(FlipperEstimate, 'flipper/estimate', self._hear('estimate'), 10)
        node.create_subscription(JointState, 'joint_states', self._hear('joints'), 10)

    def _hear(self, topic: str):
        def on_message(message) -> None:
            self.heard[topic] = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        return on_message

    def wait_for_traffic_after(self, started: float, timeout: float = 30.0) -> None:
        spin_until(self.node, lambda: min(self.heard.get('estimate', 0), self.heard.get(
            'joints', 0)) > started, timeout, 'traffic from this round')


def start_robot_side(folder: Path, round_number: int) -> dict[str, NodeProcess]:
    link = folder / 'maestro'
    return {
        'mock_hardware': NodeProcess([executable('mock_hardware'), '--ros-args', '-p',
                                      f'link_path:={link}']),
        'servo_driver': NodeProcess([executable('servo_driver'), '--ros-args', '--params-file',
                                     str(PARAMS), '-p', f'port:={link}', '-p', 'autostart:=true',
                                     '-p', 'require_estop_lock:=false']),
        'gait_phase': NodeProcess([executable('gait_phase')]),
        'estimator': NodeProcess([executable('estimator')]),
        'recorder': NodeProcess([executable('recorder'), '--ros-args', '-p',
                                 f'output:={folder / f"bag{round_number}"}']),
    }


def stop_round(watch: TrafficWatch, folder: Path, round_number: int,
               signals: Sequence[signal.Signals]) -> tuple[list[str], list[float]]:
    """One round: start, wait for traffic, signal every node; return failures, stop times.

    The nodes, in start order, get the signals in turn (one signal: all get it).
    """
    started = time.time()
    nodes = start_robot_side(folder, round_number)
    failures, stop_times = [], []
    try:   # stop while messages flow: the estimator and recorder are taking them
        watch.wait_for_traffic_after(started)
    finally:
        signalled = time.monotonic()
        sent = {name: signals[i % len(signals)] for i, name in enumerate(nodes)}
        for name, node in nodes.items():
            node.process.send_signal(sent[name])
        for name, node in nodes.items():
            code = node.stop(timeout=10.0, signal_first=False)
            stop_times.append(time.monotonic() - signalled)
            output = node.output()
            if code != 0 or 'Traceback' in output or 'exiting anyway' in output:
                failures.append(f'round {round_number} {sent[name].name} {name} exit {code}: '
                                f'{output[-4000:]}')   # a teardown dump: every thread
    return failures, stop_times
