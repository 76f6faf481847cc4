"""replay: publish a bag's messages on their topics at the recorded timing (+ /clock)."""

from dataclasses import dataclass
import sys
import threading

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from flipper_control.bag.errors import BagError
from flipper_control.bag.playback import play
from flipper_control.bag.qos import playback_policies
from flipper_control.bag.reader import BagReader, message_class
from flipper_control.nodes.common import (
    ConfigurationError,
    describe,
    Done,
    read_parameters,
    run_node,
)

QUEUE_DEPTH = 100


@dataclass(frozen=True)
class ReplayParameters:
    """The node's parameters as declared (names and meanings in the descriptors)."""

    bag: str
    rate: float
    start_offset_s: float
    duration_s: float
    loop: bool
    topics: list[str]
    remap: list[str]
    clock: bool
    delay_s: float


class Replay(Node):
    def __init__(self, node_name: str = 'replay', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter('bag', '', describe('bag folder or .mcap file', True))
        self.declare_parameter('rate', 1.0, describe('playback speed factor', True,
                                                     float_range=(0.01, 100.0)))
        self.declare_parameter('start_offset_s', 0.0, describe(
            'skip this much of the bag', True, float_range=(0.0, 1e7)))
        self.declare_parameter('duration_s', 0.0, describe('play this long; 0 = to the end',
                                                           True, float_range=(0.0, 1e7)))
        self.declare_parameter('loop', False, describe('start again at the end', True))
        self.declare_parameter('topics', [''], describe('topics to play; [""] = all', True))
        self.declare_parameter('remap', [''], describe(
            'topic remappings "from:=to", e.g. /flipper/command:=/replayed/command', True))
        self.declare_parameter('clock', True, describe('publish /clock from the bag time', True))
        self.declare_parameter('delay_s', 1.0, describe(
            'wait this long after creating the publishers, so subscribers can match',
            True, float_range=(0.0, 60.0)))
        self.params = read_parameters(self, ReplayParameters)
        try:
            self.reader = BagReader(self.params.bag)
            first = next(self.reader.messages(), None)
        except BagError as error:
            raise ConfigurationError(str(error)) from error
        if first is None:
            raise ConfigurationError(f'{self.params.bag}: the bag holds no messages')
        self.remap = self._remappings(self.params.remap)
        topics = {t if t.startswith('/') else '/' + t for t in self.params.topics if t}
        self.topics = topics or None
        self.start_ns = first.log_time_ns + int(self.params.start_offset_s * 1e9)
        duration = self.params.duration_s
        self.end_ns = self.start_ns + int(duration * 1e9) if duration > 0 else None
        self.publishers_by_topic = {}
        self.skipped: dict[str, int] = {}
        self.published = 0
        self.clock_pub = self.create_publisher(Clock, '/clock', 10) if self.params.clock else None
        if self.topics is not None and not self.topics & set(self.reader.topics()):
            raise ConfigurationError(
                f'no topic of {self.params.bag} matches topics {sorted(self.topics)}; it holds '
                + ', '.join(sorted(self.reader.topics())))
        qos = self.reader.offered_qos()
        for topic, type_name in self.reader.topics().items():
            if self.topics is None or topic in self.topics:
                self._publisher(topic, type_name, qos.get(topic, []))
        self._stop = threading.Event()
        self.done = Done()
        self.exit_code = 0
        self._thread = threading.Thread(target=self._play, daemon=True)
        self._thread.start()

    def _remappings(self, values: list[str]) -> dict[str, str]:
        result = {}
        for value in (v for v in values if v):
            source, sep, target = value.partition(':=')
            if not sep or not source or not target:
                raise ConfigurationError(f'remap {value!r} must be "from:=to"')
            result[source] = target
        return result

    def _publisher(self, topic: str, type_name: str, offered: list | None = None):
        """One publisher per topic with the recorded QoS (remapped by parameter or -r)."""
        if topic not in self.publishers_by_topic:
            kind = message_class(type_name)
            if kind is None:
                self.get_logger().warn(f'skipping {topic}: type {type_name!r} is not installed')
                self.publishers_by_topic[topic] = None
            else:
                reliability, durability = playback_policies(offered or [])
                self.publishers_by_topic[topic] = self.create_publisher(
                    kind, self.remap.get(topic, topic), QoSProfile(
                        depth=QUEUE_DEPTH, reliability=ReliabilityPolicy[reliability.upper()],
                        durability=DurabilityPolicy[durability.upper()]))
        return self.publishers_by_topic[topic]

    def _play(self) -> None:
        try:
            self._stop.wait(self.params.delay_s)   # discovery
            rate = self.params.rate
            loop = self.params.loop
            while not self._stop.is_set():
                before = self.published
                self._play_once(rate)
                if not loop:
                    break
                if self.published == before:   # an empty pass would loop at 100 % CPU
                    self.get_logger().warn('loop: a pass played nothing (start_offset_s or '
                                           'duration_s past the messages?): stopping')
                    break
        except BagError as error:   # damage beyond what the reader can skip: stop, say why
            self.exit_code = 1
            self.get_logger().error(f'replay stopped: {error}')
        finally:
            self._report()
            self.done.set()

    def _report(self) -> None:
        for recovery in self.reader.report.recovered:
            self.get_logger().warn(f'damaged bag: {recovery.describe()}')
        self.reader.report.recovered.clear()   # a loop reports each damage once
        self.get_logger().info(f'replay finished: {self.published} messages published'
                               + (f', skipped {self.skipped}' if self.skipped else ''))

    def _play_once(self, rate: float) -> None:
        play(self.reader.messages(self.topics, self.start_ns, self.end_ns), self.start_ns, rate,
             self._stop, self._publish_message,
             self._publish_clock if self.clock_pub is not None else None)

    def _publish_message(self, message) -> None:
        publisher = self._publisher(message.topic, message.type_name)
        if publisher is None:
            self.skipped[message.topic] = self.skipped.get(message.topic, 0) + 1
            return
        publisher.publish(message.data)   # serialized bytes: no deserialization
        self.published += 1

    def _publish_clock(self, stamp_ns: int) -> None:
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(max(stamp_ns, 0), 1_000_000_000)
        self.clock_pub.publish(clock)

    def finish(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def main(args: list[str] | None = None) -> int:
    """Replay; exits by itself at the end of the bag (unless loop is set)."""
    return run_node(Replay, args)


if __name__ == '__main__':
    sys.exit(main())
