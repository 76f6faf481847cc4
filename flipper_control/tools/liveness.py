"""bringup's liveness watch: each node's heartbeat topics, a stall noticed within a second.

A process can be alive and stuck (a callback that never returns, a spin at 100 % CPU), so
bringup also listens to what every node publishes anyway and calls a node stalled when all
of its heartbeat topics fall silent for stall_timeout_s after it was first heard.
"""

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import JointState

from flipper_control.namespace import driver_status_name, estimator_status_name
from flipper_control.nodes.common import take_all
from flipper_interfaces_msgs.msg import GaitState

# Node name -> topics it publishes at >= 2 Hz in every state (docs/operating.md); relative
# names resolve in the robot's namespace; the driver's own status on /diagnostics, and its
# joint_states from the I/O thread in case its executor lags (2 Hz against a 1 s timeout).
# Not the gait's flipper/command: its gait_state (10 Hz) comes from the same lane, and a
# reader of that 50 Hz topic costs the gait (asynchronous publication, the control path)
# about 0.2 ms a message (bench/reader_cost.py). Nor the estimator's flipper/estimate (100 a
# second, a send each): its own status on /diagnostics (4 Hz).
HEARTBEATS = {
    'mock_hardware': (('mock/joint_states', JointState),),
    'servo_driver': (('/diagnostics', DiagnosticArray), ('joint_states', JointState)),
    'gait_phase': (('flipper/gait_state', GaitState),),
    'estimator': (('/diagnostics', DiagnosticArray),),
}
DEFAULT_STALL_TIMEOUT_S = 1.0
POLL_S = 0.05              # how often the watch takes what arrived (a stall is >= 1 s)
HEARTBEAT_QOS_DEPTH = 5    # only arrival matters: older messages may be dropped
FIRST_HEARTBEAT_S = 30.0   # start-up: four rclpy imports on two cores take ~5 s


class LivenessWatch:
    """Heartbeats of the watched nodes, heard on a thread of its own."""

    def __init__(self, names: list[str], namespace: str = '',
                 stall_timeout_s: float = DEFAULT_STALL_TIMEOUT_S,
                 first_heartbeat_s: float = FIRST_HEARTBEAT_S) -> None:
        self.stall_timeout_s = stall_timeout_s
        self.first_heartbeat_s = first_heartbeat_s
        self.watched = [name for name in names if name in HEARTBEATS]
        self.started = time.monotonic()
        self.last_heard: dict[str, float] = {}
        self.driver_problem = ''   # the driver's diagnostics message while it is ERROR
        # Status name on /diagnostics -> the node it is the heartbeat of (this robot's only).
        self.statuses = {driver_status_name(namespace): 'servo_driver',
                         estimator_status_name(namespace): 'estimator'}
        self.driver_status = driver_status_name(namespace)
        # Never spun: a thread takes what arrived every POLL_S (raw, undecoded; only
        # /diagnostics is decoded), which costs far less than an executor per message.
        self.node = Node('bringup', namespace=namespace or '/')
        self.heartbeats = [(name, self.node.create_subscription(
            kind, topic, lambda _: None, HEARTBEAT_QOS_DEPTH, raw=True))
            for name in self.watched for topic, kind in HEARTBEATS[name]
            if kind is not DiagnosticArray]
        self.diagnostics = self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                                         lambda _: None, HEARTBEAT_QOS_DEPTH)
        self._thread = threading.Thread(target=self._spin, name='liveness', daemon=True)
        self._running = True
        self._thread.start()

    def _poll(self) -> None:
        now = time.monotonic()
        for name, subscription in self.heartbeats:
            if take_all(subscription, raw=True):
                self.last_heard[name] = now
        for message, _ in take_all(self.diagnostics):
            self._on_diagnostics(message)

    def _on_diagnostics(self, message: DiagnosticArray) -> None:
        """Hear this robot's driver and estimator only: other robots share /diagnostics."""
        for status in message.status:
            node = self.statuses.get(status.name)
            if node is not None:
                self.last_heard[node] = time.monotonic()
            if status.name == self.driver_status:
                error = status.level[0] >= DiagnosticStatus.ERROR[0]
                self.driver_problem = status.message if error else ''

    def _spin(self) -> None:
        while self._running:
            self._poll()
            time.sleep(POLL_S)

    def stalled(self) -> list[tuple[str, float]]:
        """Return the silent nodes now (see silent_nodes)."""
        return silent_nodes(self.watched, dict(self.last_heard), self.started, time.monotonic(),
                            self.stall_timeout_s, self.first_heartbeat_s)

    def forget(self, names: tuple[str, ...]) -> None:
        """Stop watching these nodes (their process ended, and the set runs on without it)."""
        self.watched = [name for name in self.watched if name not in names]

    def all_heard(self) -> bool:
        """Tell whether every watched node has been heard at least once (the set is up)."""
        return set(self.watched) <= set(self.last_heard)

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
        self.node.destroy_node()


def silent_nodes(watched: list[str], last_heard: dict[str, float], started: float, now: float,
                 stall_timeout_s: float, first_heartbeat_s: float) -> list[tuple[str, float]]:
    """Return (name, silent s) of the silent nodes, longest first.

    Silent: heard once and quiet beyond stall_timeout_s, or never heard within
    first_heartbeat_s of the start (a node that hangs before its first message).
    """
    silent = [(name, now - last_heard.get(name, started)) for name in watched]
    return sorted([(name, seconds) for name, seconds in silent if seconds > (
        stall_timeout_s if name in last_heard else first_heartbeat_s)], key=lambda i: -i[1])
