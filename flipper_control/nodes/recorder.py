"""recorder: record topics (a list, or all it discovers) into an MCAP bag rosbag2 can read."""

from dataclasses import dataclass
import sys
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from flipper_control.bag.errors import BagError
from flipper_control.bag.reader import message_class
from flipper_control.bag.recording import is_hidden, offered_qos, TopicCounter
from flipper_control.bag.writer import BagWriter
from flipper_control.nodes.common import (
    arrival_ns,
    ConfigurationError,
    describe,
    Done,
    polled_node,
    qos_for,
    read_parameters,
    refuse_sim_time_change,
    run_node,
    take_all,
)

QUEUE_DEPTH = 1000
EXIT_RECORDING_STOPPED = 3   # the disk filled or a write failed; the bag is readable


@dataclass(frozen=True)
class RecorderParameters:
    """The node's parameters as declared (names and meanings in the descriptors)."""

    topics: list[str]
    output: str
    compression: str
    split_size_mb: float
    split_duration_s: float
    flush_interval_s: float
    include_hidden_topics: bool
    discovery_period_s: float
    take_period_s: float
    min_free_mb: float
    resume_when_space: bool


class Recorder(Node):
    EVENTS_EXECUTOR = True   # consumes on a take timer; log time is the DDS arrival time
    SYNCHRONOUS_PUBLICATION = True   # off the control path (dds.configure_dds)

    def __init__(self, node_name: str = 'recorder', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.add_on_set_parameters_callback(refuse_sim_time_change)
        self.declare_parameter('topics', [''], describe(
            'topics to record; [""] (the default) records every topic discovered', True))
        self.declare_parameter('output', '', describe(
            'bag folder; empty = rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory', True))
        self.declare_parameter('compression', 'zstd', describe('zstd, lz4 or none', True))
        self.declare_parameter('split_size_mb', 0.0, describe(
            'start a new file beyond this size; 0 = never', True, float_range=(0.0, 1e6)))
        self.declare_parameter('split_duration_s', 0.0, describe(
            'start a new file after this long; 0 = never', True, float_range=(0.0, 1e6)))
        self.declare_parameter('flush_interval_s', 1.0, describe(
            'finish the chunk at least this often (bounds the loss on a crash)', True,
            float_range=(0.05, 60.0)))
        self.declare_parameter('include_hidden_topics', False, describe(
            'also record hidden topics (a token starting with _, e.g. action topics), as '
            '`ros2 bag record --include-hidden-topics`', True))
        self.declare_parameter('discovery_period_s', 1.0, describe(
            'how often to look for new topics', True, float_range=(0.1, 60.0)))
        self.declare_parameter('take_period_s', 0.2, describe(
            'how often to take what arrived (one wake-up for all topics; messages keep '
            'their arrival time)', True, float_range=(0.001, 0.5)))
        self.declare_parameter('min_free_mb', 100.0, describe(
            'stop recording (the file finished and readable) when the disk has less free; '
            '0 = write until a write fails', True, float_range=(0.0, 1e6)))
        self.declare_parameter('resume_when_space', False, describe(
            'after such a stop, start a new file once twice min_free_mb are free; false: '
            'exit (bringup says so; the robot runs on)', True))
        self.params = read_parameters(self, RecorderParameters)
        wanted = [t for t in self.params.topics if t]
        self.wanted = {t if t.startswith('/') else '/' + t for t in wanted} or None
        self.include_hidden = self.params.include_hidden_topics
        output = self.params.output or time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
        try:
            self.writer = BagWriter(output, self.params.compression,
                                    flush_interval_s=self.params.flush_interval_s,
                                    split_size_bytes=int(self.params.split_size_mb * 1e6),
                                    split_duration_s=self.params.split_duration_s,
                                    min_free_bytes=int(self.params.min_free_mb * 1e6))
        except BagError as error:
            raise ConfigurationError(str(error)) from error
        self.counters: dict[str, TopicCounter] = {}
        self.skipped: set[str] = set()
        self.subscriptions_by_topic = {}
        self._publisher_counts: dict[str, int] = {}   # per recorded topic, at the last query
        self.get_logger().info(f'recording to {self.writer.folder.resolve()}')
        self.side = polled_node(self)
        steady = Clock(clock_type=ClockType.STEADY_TIME)   # runs without /clock too
        self.create_timer(self.params.take_period_s, self._take, clock=steady)
        self.create_timer(self.params.discovery_period_s, self._discover)
        self.create_timer(self.params.flush_interval_s, self._flush)
        self.done = Done()   # run_node ends the process when it is set
        self.exit_code = 0
        self._said_stop = False
        self._discover()

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subscriptions_by_topic:
                self._recount_publishers(topic)
                continue
            if topic in self.skipped:
                continue
            if self.wanted is not None and topic not in self.wanted:
                continue
            if is_hidden(topic) and not self.include_hidden:   # as rosbag2's topic_filter.cpp
                self.skipped.add(topic)
                self.get_logger().info(f'not recording hidden topic {topic} '
                                       f'(include_hidden_topics:=true records it)')
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            self._subscribe(topic, types[0], publishers)

    def _recount_publishers(self, topic: str) -> None:
        """Note a topic's publishers, asking for their ids only when their count changed.

        The ids (rclpy builds a QoS profile per endpoint) took a quarter of the recorder's
        py-spy samples at one query a topic a second. A publisher that replaces another
        between two counts restarts its sequence numbers, which TopicCounter.saw notices.
        """
        count = self.count_publishers(topic)
        if self._publisher_counts.get(topic) != count:
            self._publisher_counts[topic] = count
            self.counters[topic].saw_publishers(
                info.endpoint_gid for info in self.get_publishers_info_by_topic(topic))

    def _subscribe(self, topic: str, type_name: str, publishers) -> None:
        kind = message_class(type_name)
        if kind is None:
            self.skipped.add(topic)
            self.get_logger().warn(f'skipping {topic}: type {type_name} is not installed')
            return
        try:
            self.writer.add_topic(topic, type_name, offered_qos(publishers))
        except BagError as error:
            self.skipped.add(topic)
            self.get_logger().warn(f'skipping {topic}: {error}')
            return
        counter = self.counters.setdefault(topic, TopicCounter())
        counter.saw_publishers(info.endpoint_gid for info in publishers)
        self._publisher_counts[topic] = len(publishers)

        subscription = self.side.create_subscription(kind, topic, lambda _: None,
                                                     qos_for(publishers, QUEUE_DEPTH),
                                                     raw=True)
        self.subscriptions_by_topic[topic] = subscription
        self.get_logger().info(f'recording {topic} ({type_name})')

    def _take(self) -> None:
        """Write what arrived on every topic since the last take, stamped on arrival."""
        sim_time = self.get_parameter('use_sim_time').value
        for topic, subscription in self.subscriptions_by_topic.items():
            counter = self.counters[topic]
            for data, info in take_all(subscription, raw=True):
                counter.saw(info.get('publication_sequence_number'))
                if self.writer.write(topic, data, arrival_ns(self, info, sim_time),
                                     info.get('source_timestamp') or None):
                    counter.written += 1

    def _flush(self) -> None:
        """Finish the chunk (and watch the disk); say a stop once, then resume or end."""
        self.writer.flush()
        if not self.writer.stopped:
            self._said_stop = False
            return
        if not self._said_stop:
            self._said_stop = True
            self.get_logger().error(f'recording stopped: {self.writer.stopped}; what was '
                                    f'written is readable in {self.writer.folder}')
        if self.params.resume_when_space:
            if self.writer.resume():
                self.get_logger().info(f'recording again, in {self.writer.files[-1].path}')
        elif not self.done.is_set():
            self.exit_code = EXIT_RECORDING_STOPPED
            self.done.set()

    def finish(self) -> None:
        """Write the summary and metadata, then report per topic (also on SIGINT/SIGTERM)."""
        self._take()   # what arrived since the last take
        try:
            folder = self.writer.close()
        except BagError as error:
            self.get_logger().error(str(error))
            folder = self.writer.folder
        lines = [f'{topic}: {counter.report()}'
                 for topic, counter in sorted(self.counters.items())]
        self.get_logger().info(f'bag closed: {folder.resolve()}\n  ' + '\n  '.join(lines))
        if self.writer.stopped:   # the last line: what bringup shows of a recorder that ended
            self.get_logger().error(f'recording stopped: {self.writer.stopped} '
                                    f'({self.writer.dropped} messages not written)')
        self.side.destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(Recorder, args)


if __name__ == '__main__':
    sys.exit(main())
