"""Bag helpers for tests: rosbags' view of our bags, and bags written or damaged on purpose."""

from pathlib import Path

from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

from flipper_control.bag.definitions import full_definition
from flipper_control.bag.writer import BagWriter


def typestore(definitions: dict[str, str] | None = None):
    """Rosbags' Jazzy types plus ours, parsed by rosbags from the full definition texts."""
    store = get_typestore(Stores.ROS2_JAZZY)
    definitions = definitions or {'flipper_interfaces_msgs/msg/FlipperCommand': full_definition(
        'flipper_interfaces_msgs/msg/FlipperCommand')}
    for type_name, text in definitions.items():
        sections = text.split('=' * 80 + '\n')
        found = {type_name: sections[0]}
        for section in sections[1:]:
            header, _, body = section.partition('\n')
            found[header.removeprefix('MSG: ')] = body
        for name, body in found.items():
            if '/msg/' not in name:
                name = name.replace('/', '/msg/', 1)
            if name not in store.fielddefs:
                store.register(get_types_from_msg(body, name))
    return store


def assert_rosbag2_reads(folder: Path) -> int:
    """Open a bag of ours with rosbags: metadata, every QoS list, every message; counts."""
    ours = yaml.safe_load((folder / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    expected = {e['topic_metadata']['name']: e['message_count']
                for e in ours['topics_with_message_count']}
    with Reader(folder) as reader:
        # action sub-messages carry an empty definition, as rosbag2 Jazzy writes them
        store = typestore({c.msgtype: c.msgdef.data for c in reader.connections
                            if c.msgdef.data})
        counts = dict.fromkeys(expected, 0)
        for connection in reader.connections:
            assert all(q.depth >= 0 for q in connection.ext.offered_qos_profiles)
        for connection, _, raw in reader.messages():
            if connection.msgdef.data:
                store.deserialize_cdr(raw, connection.msgtype)
            counts[connection.topic] += 1
        assert counts == expected and reader.message_count == ours['message_count']
    return sum(counts.values())


def estimate_bag(folder: Path, count: int) -> Path:
    """Write a bag like a run's: estimates at 500 Hz in small zstd chunks."""
    from flipper_interfaces_msgs.msg import FlipperEstimate
    writer = BagWriter(folder, 'zstd', chunk_size=4096)
    writer.add_topic('/flipper/estimate', 'flipper_interfaces_msgs/msg/FlipperEstimate')
    for i in range(count):
        writer.write('/flipper/estimate', serialize_message(FlipperEstimate(
            total_thrust=0.001 * i)), 1_000_000_000 + i * 2_000_000)
    return next(writer.close().glob('*.mcap'))


def damage_middle_chunk(whole: Path):
    """Flip a byte inside the middle chunk's data; return the bytes and that chunk."""
    with whole.open('rb') as handle:
        chunks = make_reader(handle).get_summary().chunk_indexes
    middle = chunks[len(chunks) // 2]
    data = bytearray(whole.read_bytes())
    data[middle.chunk_start_offset + middle.chunk_length - 20] ^= 0xFF
    return data, middle
