"""What the recorder keeps per topic, without ROS: offered QoS, hidden names, drop counts.

nodes/recorder.py subscribes and writes; these are the rules rosbag2 Jazzy follows.
"""

from flipper_control.bag.qos import qos_entry, QosDict


def offered_qos(publishers) -> list[QosDict]:
    """rosbag2's offered_qos_profiles: one v9 entry per publisher, as rclpy reports it."""
    return [qos_entry(q.history.name, q.depth, q.reliability.name, q.durability.name,
                      q.deadline.nanoseconds, q.lifespan.nanoseconds, q.liveliness.name,
                      q.liveliness_lease_duration.nanoseconds,
                      q.avoid_ros_namespace_conventions)
            for q in (p.qos_profile for p in publishers)]


def is_hidden(topic: str) -> bool:
    """Tell whether rosbag2 Jazzy treats a topic as hidden: a name token starting with '_'.

    /rosout and /parameter_events are not hidden: `ros2 bag record -a` records them.
    """
    return any(token.startswith('_') for token in topic.split('/'))


class TopicCounter:
    """Received and written counts, and drops seen as gaps in publication sequence numbers.

    rclpy gives no publisher id per message, so gaps mean drops only while one publisher
    has ever been seen on the topic: a second publisher (by endpoint GID, at discovery) or a
    sequence number going backwards ends the count for good, and the report says so.
    """

    def __init__(self) -> None:
        self.received = 0
        self.written = 0
        self.dropped = 0
        self.publishers: set[bytes] = set()
        self.countable = True
        self.last_sequence: int | None = None

    def saw_publishers(self, gids) -> None:
        self.publishers.update(bytes(gid) for gid in gids)
        self.countable = self.countable and len(self.publishers) <= 1

    def saw(self, sequence: int | None) -> None:
        self.received += 1
        if not sequence:
            return
        if self.last_sequence is not None and sequence <= self.last_sequence:
            self.countable = False
        elif self.countable and self.last_sequence is not None:
            self.dropped += sequence - self.last_sequence - 1
        self.last_sequence = sequence

    def report(self) -> str:
        drops = (f'dropped {self.dropped}' if self.countable else
                 f'drops not counted ({len(self.publishers)} publishers; rclpy gives no '
                 'publisher id per message)')
        return f'received {self.received}, written {self.written}, {drops}'
