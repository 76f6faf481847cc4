"""Our bags against an independent rosbag2 implementation (rosbags), in both directions."""

from pathlib import Path

from bag_helpers import typestore
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader, ReaderError, StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys.stores.ros2_jazzy import (
    builtin_interfaces__msg__Duration as RosbagsDuration,
)
from std_msgs.msg import String
import yaml

from flipper_control.bag.definitions import type_hash
from flipper_control.bag.qos import INFINITE_NS, parse_offered_qos, playback_policies, qos_entry
from flipper_control.bag.reader import BagReader
from flipper_control.bag.writer import BagWriter
from flipper_interfaces_msgs.msg import FlipperCommand

pytestmark = pytest.mark.unit

RELIABLE = qos_entry('keep_last', 10, 'reliable', 'volatile')
LATCHED = qos_entry('keep_last', 1, 'reliable', 'transient_local', deadline_ns=1_500_000_000)


def _our_bag(folder: Path, split_size: int = 0) -> Path:
    writer = BagWriter(folder, chunk_size=1024, split_size_bytes=split_size)
    writer.add_topic('/flipper/command', 'flipper_interfaces_msgs/msg/FlipperCommand',
                     [RELIABLE, RELIABLE])
    writer.add_topic('/chatter', 'std_msgs/msg/String', [LATCHED])
    writer.add_topic('/chatter2', 'std_msgs/String', [])   # same type: one schema
    for index in range(200):
        command = FlipperCommand(stroke=index)
        command.left.spread_angle = index * 0.01
        writer.write('/flipper/command', serialize_message(command), 10**9 + index * 10**7)
        if index % 10 == 0:
            writer.write('/chatter', serialize_message(String(data=f'n{index}')),
                         10**9 + index * 10**7 + 1)
    return writer.close()


@pytest.mark.parametrize('split_size', [0, 2000], ids=['one_file', 'split'])
def test_rosbags_reads_our_bag_metadata_qos_hashes_and_every_message(tmp_path, split_size):
    folder = _our_bag(tmp_path / 'ours', split_size)
    store = typestore()
    with Reader(folder) as reader:
        assert reader.message_count == 220
        by_topic = {c.topic: c for c in reader.connections}
        assert set(by_topic) == {'/flipper/command', '/chatter', '/chatter2'}
        command = by_topic['/flipper/command']
        assert command.msgtype == 'flipper_interfaces_msgs/msg/FlipperCommand'
        assert command.digest == type_hash('flipper_interfaces_msgs/msg/FlipperCommand')
        assert command.digest.startswith('RIHS01_')
        assert len(command.ext.offered_qos_profiles) == 2
        latched = by_topic['/chatter'].ext.offered_qos_profiles[0]
        assert latched.durability.name == 'TRANSIENT_LOCAL' and latched.depth == 1
        assert (latched.deadline.sec, latched.deadline.nsec) == (1, 500_000_000)
        assert latched.lifespan.sec == INFINITE_NS // 10**9
        strokes = [store.deserialize_cdr(raw, 'flipper_interfaces_msgs/msg/FlipperCommand')
                   .stroke for conn, _, raw in reader.messages([command])]
        assert strokes == list(range(200))
    if split_size:
        assert len(list(folder.glob('*.mcap'))) > 1


def test_metadata_round_trip_through_the_independent_reader(tmp_path):
    folder = _our_bag(tmp_path / 'ours')
    ours = yaml.safe_load((folder / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    with Reader(folder) as reader:
        assert ours['version'] == 9 and reader.ros_distro == ours['ros_distro'] == 'jazzy'
        assert reader.duration == ours['duration']['nanoseconds'] + 1   # rosbags: end inclusive
        assert reader.start_time == ours['starting_time']['nanoseconds_since_epoch']
        theirs = {c.topic: c for c in reader.connections}
        for entry in ours['topics_with_message_count']:
            topic = entry['topic_metadata']
            connection = theirs[topic['name']]
            assert connection.msgtype == topic['type']
            assert connection.msgcount == entry['message_count']
            assert connection.digest == topic['type_description_hash']
            assert len(connection.ext.offered_qos_profiles) == len(topic['offered_qos_profiles'])
            for mine, other in zip(topic['offered_qos_profiles'],
                                   connection.ext.offered_qos_profiles):
                assert mine['reliability'] == other.reliability.name.lower()
                assert mine['durability'] == other.durability.name.lower()
                assert mine['depth'] == other.depth


def test_the_mcap_file_has_the_rosbag2_record_and_one_schema_per_type(tmp_path):
    from mcap.reader import make_reader

    folder = _our_bag(tmp_path / 'ours')
    with (folder / 'ours_0.mcap').open('rb') as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        records = list(reader.iter_metadata())
    assert sorted(s.name for s in summary.schemas.values()) == [
        'flipper_interfaces_msgs/msg/FlipperCommand', 'std_msgs/msg/String']
    for channel in summary.channels.values():
        assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
    [record] = [r for r in records if r.name == 'rosbag2']
    serialized = yaml.safe_load(record.metadata['serialized_metadata'])
    assert serialized['version'] == 9 and serialized['storage_identifier'] == 'mcap'
    channel = next(c for c in summary.channels.values() if c.topic == '/chatter')
    assert parse_offered_qos(channel.metadata['offered_qos_profiles']) == [LATCHED]


def _their_bag(folder: Path, version: int, compression: bool) -> list[tuple[str, int, bytes]]:
    """Write a bag with rosbags (MCAP storage), with our types and a standard one."""
    store = typestore()
    written = []
    writer = Writer(folder, version=version, storage_plugin=StoragePlugin.MCAP)
    if compression:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with writer:
        command = writer.add_connection('/flipper/command',
                                        'flipper_interfaces_msgs/msg/FlipperCommand',
                                        typestore=store)
        duration = writer.add_connection('/duration', 'builtin_interfaces/msg/Duration',
                                         typestore=store)
        for index in range(50):
            message = FlipperCommand(stroke=index)
            message.left.spread_angle = 0.02 * index
            raw = serialize_message(message)
            writer.write(command, 2 * 10**9 + index * 20_000_000, raw)
            written.append(('/flipper/command', 2 * 10**9 + index * 20_000_000, raw))
        raw = bytes(store.serialize_cdr(RosbagsDuration(sec=3, nanosec=4),
                                        'builtin_interfaces/msg/Duration'))
        writer.write(duration, 3 * 10**9, raw)
        written.append(('/duration', 3 * 10**9, raw))
    return written


@pytest.mark.parametrize('version, compression', [(9, False), (9, True), (8, False)],
                         ids=['v9', 'v9_zstd', 'v8'])
def test_our_reader_reads_a_bag_written_by_rosbags(tmp_path, version, compression):
    written = _their_bag(tmp_path / 'theirs', version, compression)
    reader = BagReader(tmp_path / 'theirs')
    assert reader.topics() == {'/flipper/command': 'flipper_interfaces_msgs/msg/FlipperCommand',
                               '/duration': 'builtin_interfaces/msg/Duration'}
    got = [(m.topic, m.log_time_ns, m.data) for m in reader.messages()]
    assert sorted(got) == sorted(written)
    strokes = [deserialize_message(m.data, FlipperCommand).stroke
               for m in reader.messages({'/flipper/command'})]
    assert strokes == list(range(50))
    assert playback_policies(reader.offered_qos()['/flipper/command']) == ('reliable',
                                                                          'volatile')


def test_a_single_mcap_file_without_metadata_yaml_is_read(tmp_path):
    _their_bag(tmp_path / 'theirs', 9, False)
    [mcap_file] = (tmp_path / 'theirs').glob('*.mcap')
    alone = tmp_path / 'alone.mcap'
    mcap_file.rename(alone)
    assert len(list(BagReader(alone).messages())) == 51


def test_v8_qos_text_with_integers_reads_as_names():
    text = ('- history: 3\n  depth: 0\n  reliability: 2\n  durability: 1\n  deadline:\n'
            '    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n'
            '    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n'
            '    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false')
    [entry] = parse_offered_qos(text)
    assert (entry['history'], entry['reliability'], entry['durability']) == (
        'unknown', 'best_effort', 'transient_local')
    assert playback_policies([entry]) == ('best_effort', 'transient_local')
    assert playback_policies([entry, RELIABLE]) == ('best_effort', 'volatile')


def test_a_cut_bag_is_reindexed_into_one_rosbags_reads_and_the_original_is_kept(tmp_path):
    folder = _our_bag(tmp_path / 'cut')
    (folder / 'metadata.yaml').unlink()   # the recorder was killed: no metadata, no footer
    [file] = folder.glob('*.mcap')
    whole = file.read_bytes()
    file.write_bytes(whole[:int(len(whole) * 0.4)])
    survived = [(m.topic, m.data) for m in BagReader(folder).messages()]
    assert 0 < len(survived) < 220
    with pytest.raises((ReaderError, FileNotFoundError)):   # rosbags cannot open it
        with Reader(folder):
            pass
    from ros_helpers import run_main

    from flipper_control.tools.flipper_bag import main

    result = run_main(main, 'reindex', str(folder))   # as a user runs it
    assert result.returncode == 0, result.stderr
    assert f'reindexed {folder}: {len(survived)} messages' in result.stdout
    assert 'lost the rest of the file' in result.stderr   # the damage it read around
    assert (tmp_path / 'cut.damaged' / file.name).read_bytes() == whole[:int(len(whole) * 0.4)]
    with Reader(folder) as reader:   # the independent reader, metadata.yaml and all
        assert reader.message_count == len(survived)
        read = [(c.topic, bytes(raw)) for c, _, raw in reader.messages()]
    assert sorted(read) == sorted(survived)


def _fill(writer: BagWriter, count: int) -> list[str]:
    import os

    texts = [os.urandom(3000).hex() for _ in range(count)]   # 6 kB each, incompressible
    writer.add_topic('/noise', 'std_msgs/msg/String')
    for index, text in enumerate(texts):
        writer.write('/noise', serialize_message(String(data=text)), 10**9 + index)
    return texts


def test_a_disk_that_fills_mid_chunk_leaves_the_bag_readable_to_its_last_chunk(small_disk):
    writer = BagWriter(small_disk / 'bag', compression='none', chunk_size=64 * 1024)
    written = _fill(writer, 500)   # 3 MB into 2 MiB: the disk fills inside a chunk
    assert writer.stopped.startswith('write error on ') and 'No space left' in writer.stopped
    accepted = 500 - writer.dropped
    read = [deserialize_message(m.data, String).data for m in BagReader(small_disk / 'bag')
            .messages()]
    assert read == written[:len(read)]   # every finished chunk, nothing torn or invented
    assert accepted - 2 * (64 * 1024 // 6000 + 1) <= len(read) <= accepted
    folder = writer.close()   # what was cut is counted as it is on disk
    meta = yaml.safe_load((folder / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['message_count'] == len(read)


def test_under_the_free_space_kept_the_file_is_finished_and_resumes_when_space_returns(
        small_disk):
    filler = small_disk / 'filler'
    filler.write_bytes(b'\0' * 1_000_000)
    writer = BagWriter(small_disk / 'bag', compression='none', chunk_size=16 * 1024,
                       flush_interval_s=0.0, min_free_bytes=400_000)
    _fill(writer, 200)
    assert 'MB free on the disk of' in writer.stopped and writer.dropped > 0
    filler.unlink()
    assert writer.resume()
    writer.write('/noise', serialize_message(String(data='after')), 2 * 10**9)
    folder = writer.close()
    assert len(list(folder.glob('*.mcap'))) == 2
    with Reader(folder) as reader:   # both files whole: summaries, footers, metadata.yaml
        assert reader.message_count == 200 - writer.dropped + 1
