"""Bag core: files rosbag2 and Foxglove read, recovery of killed writes, clear errors."""

import importlib
from pathlib import Path
import shutil

from bag_helpers import damage_middle_chunk, estimate_bag
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
import yaml

from flipper_control.bag.definitions import full_definition, SEPARATOR
from flipper_control.bag.errors import BagError, BagReadError, DefinitionError
from flipper_control.bag.qos import qos_entry
from flipper_control.bag.reader import BagReader, message_class, ros_messages
from flipper_control.bag.writer import BagWriter

pytestmark = pytest.mark.install   # real message types: the built interfaces

ROOT = Path(__file__).resolve().parents[1]
MSG_TYPES = sorted(p.stem for p in (ROOT / 'flipper_interfaces_msgs' / 'msg').glob('*.msg'))


def _filled(message_type, seed: int):
    """Build a message with distinctive values in every field (nested ones too)."""
    message = message_type()
    for index, (name, kind) in enumerate(message.get_fields_and_field_types().items()):
        value = getattr(message, name)
        if kind in ('double', 'float'):
            setattr(message, name, seed + index + 0.25)
        elif kind.startswith(('uint', 'int', 'octet')):
            setattr(message, name, (seed + index) % 100 + 1)
        elif kind == 'string':
            setattr(message, name, f's{seed}-{index}')
        elif kind.startswith('double['):
            setattr(message, name, [seed + 0.5 * i for i in range(len(value))])
        elif kind.startswith('sequence<double'):
            setattr(message, name, [seed + 0.1, seed + 0.2])
        elif kind.startswith('sequence<string'):
            setattr(message, name, ['left_spread', 'right_spread'])
        elif hasattr(value, 'get_fields_and_field_types'):
            setattr(message, name, _filled(type(value), seed + index))
    return message


def _same(decoded, original, path='') -> None:
    """Compare the independent decoder's object with the ROS message, field by field."""
    for name in original.get_fields_and_field_types():
        expected, actual = getattr(original, name), getattr(decoded, name)
        if hasattr(expected, 'get_fields_and_field_types'):
            _same(actual, expected, f'{path}{name}.')
        elif isinstance(expected, (list, tuple)) or hasattr(expected, 'tolist'):
            assert list(actual) == list(expected), f'{path}{name}'
        else:
            assert actual == expected, f'{path}{name}: {actual!r} != {expected!r}'


def test_every_type_decodes_with_the_independent_decoder(tmp_path):
    module = importlib.import_module('flipper_interfaces_msgs.msg')
    types = {f'/t/{name}': (f'flipper_interfaces_msgs/msg/{name}', getattr(module, name))
             for name in MSG_TYPES}
    types['/joint_states'] = ('sensor_msgs/msg/JointState', JointState)
    written = {}
    writer = BagWriter(tmp_path / 'bag')
    for seed, (topic, (type_name, kind)) in enumerate(types.items()):
        writer.add_topic(topic, type_name, [qos_entry('keep_last', 10, 'reliable', 'volatile')])
        message = _filled(kind, seed)
        written[topic] = message
        writer.write(topic, serialize_message(message), 1_000_000_000 + seed)
    folder = writer.close()
    with (folder / 'bag_0.mcap').open('rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        seen = set()
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            assert schema.name == types[channel.topic][0]
            assert channel.metadata['offered_qos_profiles'].startswith('- history')
            _same(decoded, written[channel.topic])
            seen.add(channel.topic)
    assert seen == set(types)
    metadata = yaml.safe_load((folder / 'metadata.yaml').read_text())
    info = metadata['rosbag2_bagfile_information']
    assert info['storage_identifier'] == 'mcap' and info['message_count'] == len(types)


def test_definition_text_appends_nested_types_once():
    text = full_definition('flipper_interfaces_msgs/msg/FlipperEstimate')
    blocks = text.split(SEPARATOR + '\n')
    names = [b.splitlines()[0] for b in blocks[1:]]
    assert names == ['MSG: std_msgs/Header', 'MSG: builtin_interfaces/Time',
                     'MSG: flipper_interfaces_msgs/FlipperSideEstimate']
    assert 'float64[4] sub_areas' in text


def test_unknown_type_is_a_definition_error(tmp_path):
    writer = BagWriter(tmp_path / 'bag')
    with pytest.raises(DefinitionError, match='no_such_pkg is not in the ament index'):
        writer.add_topic('/x', 'no_such_pkg/msg/Nothing')
    with pytest.raises(BagError, match='was not added'):
        writer.write('/x', b'', 1)
    writer.add_topic('/y', 'std_msgs/msg/String')
    with pytest.raises(BagError, match='log_time_ns must be an int'):
        writer.write('/y', b'', 1.5)
    writer.close()


def _commands_bag(folder: Path, count: int, **options) -> BagWriter:
    from flipper_interfaces_msgs.msg import FlipperCommand

    writer = BagWriter(folder, **options)
    writer.add_topic('/flipper/command', 'flipper_interfaces_msgs/msg/FlipperCommand')
    for i in range(count):
        writer.write('/flipper/command', serialize_message(FlipperCommand(stroke=i)),
                     1_000_000_000 + i * 1_000_000)
    return writer


def test_reader_filters_by_topic_and_time(tmp_path):
    _commands_bag(tmp_path / 'bag', 100).close()
    reader = BagReader(tmp_path / 'bag')
    window = list(reader.messages(start_ns=1_010_000_000, end_ns=1_020_000_000))
    from flipper_interfaces_msgs.msg import FlipperCommand
    strokes = [deserialize_message(m.data, FlipperCommand).stroke for m in window]
    assert strokes == list(range(10, 20))
    assert list(reader.messages(topics={'/other'})) == []


def test_split_by_size_reads_back_in_order(tmp_path):
    folder = _commands_bag(tmp_path / 'bag', 3000, split_size_bytes=20_000,
                           chunk_size=4096).close()
    files = sorted(folder.glob('*.mcap'))
    assert len(files) > 1
    info = yaml.safe_load((folder / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert len(info['relative_file_paths']) == len(files)
    times = [m.log_time_ns for m in BagReader(folder).messages()]
    assert len(times) == 3000 and times == sorted(times)


def test_a_killed_writer_loses_at_most_the_unflushed_chunk(tmp_path):
    writer = _commands_bag(tmp_path / 'bag', 500, chunk_size=1 << 20)
    writer.flush()                     # what the recorder does every second
    _more = writer.files[-1]
    for i in range(500, 520):          # written after the last flush: may be lost
        writer.write('/flipper/command', b'\x00\x01\x00\x00' + bytes(60), 2_000_000_000 + i)
    _more.handle.flush()
    killed = tmp_path / 'killed.mcap'
    shutil.copy(writer.files[-1].path, killed)   # the file as a kill -9 leaves it
    reader = BagReader(killed)
    count = sum(1 for _ in reader.messages())
    assert 500 <= count <= 520
    assert reader.report.recovered and reader.report.recovered[0].messages == count
    writer.close()


@pytest.mark.parametrize(('content', 'message'), [
    (b'', 'empty file'),
    (b'not an mcap file at all', 'not an MCAP file'),
    (b'\x89PNG\r\n\x1a\n' + bytes(100), 'bad magic at offset 0'),
])
def test_bad_inputs_get_clear_errors(tmp_path, content, message):
    path = tmp_path / 'bad.mcap'
    path.write_bytes(content)
    with pytest.raises(BagReadError, match=message) as error:
        BagReader(path)
    assert str(path) in str(error.value)


def test_corrupt_file_names_the_offset(tmp_path):
    folder = _commands_bag(tmp_path / 'bag', 200, chunk_size=1024, compression='none').close()
    path = folder / 'bag_0.mcap'
    data = bytearray(path.read_bytes())
    data[40:len(data) - 40] = bytes(len(data) - 80)  # zero everything after the header
    path.write_bytes(bytes(data))
    with pytest.raises(BagReadError, match=r'bag_0.mcap: corrupt MCAP (near )?at offset \d+'):
        list(BagReader(path).messages())


def test_missing_path_and_existing_bag_are_refused(tmp_path):
    with pytest.raises(BagReadError, match='no such file or folder'):
        BagReader(tmp_path / 'none')
    _commands_bag(tmp_path / 'bag', 1).close()
    with pytest.raises(BagError, match='will not overwrite'):
        BagWriter(tmp_path / 'bag')


def test_ros_messages_deserialize_and_count_unknown_types(tmp_path):
    from mcap.writer import Writer

    from flipper_control.bag.reader import ros_messages

    path = tmp_path / 'mixed.mcap'
    with path.open('wb') as handle:
        writer = Writer(handle)
        writer.start(profile='ros2')
        ghost = writer.register_channel('/ghost', 'cdr', writer.register_schema(
            'ghost_msgs/msg/Ghost', 'ros2msg', b'int32 boo\n'))
        joints = writer.register_channel('/joint_states', 'cdr', writer.register_schema(
            'sensor_msgs/msg/JointState', 'ros2msg', full_definition(
                'sensor_msgs/msg/JointState').encode()))
        writer.add_message(ghost, 1, b'\x00\x01\x00\x00\x07\x00\x00\x00', 1)
        writer.add_message(joints, 2, serialize_message(JointState(name=['a'], position=[0.5])), 2)
        writer.finish()
    reader = BagReader(path)
    decoded = list(ros_messages(reader))
    assert [(m.topic, list(d.position)) for m, d in decoded] == [('/joint_states', [0.5])]
    assert reader.report.unknown_types == {'ghost_msgs/msg/Ghost': 1}


def test_unknown_message_classes_are_none():
    assert message_class('no_pkg/msg/Nope') is None
    assert message_class('garbage') is None
    assert message_class('sensor_msgs/msg/JointState') is JointState


def _flipper_bag(*args: str):
    """flipper_bag through its main(argv), in this process (its executable: test_bag_ros)."""
    from ros_helpers import run_main

    from flipper_control.tools.flipper_bag import main

    return run_main(main, *args)


@pytest.mark.unit
def test_info_rates_a_bursty_topic_by_its_mean_and_counts_only_real_gaps():
    from flipper_control.tools.flipper_bag import rate_and_gaps

    # Three estimates 0.2 ms apart every 50 ms (60 Hz), then one silence of 0.5 s.
    bursts = [b * 0.05 + k * 0.0002 for b in range(20) for k in range(3)]
    rate, gaps = rate_and_gaps(np.array([*bursts, bursts[-1] + 0.5]))
    assert 40 < rate < 60 and gaps == 1
    # The estimator's take since round 6: seven every 0.1 s (70 Hz), an interval between
    # bursts 7 mean periods long, and no gap but the silence.
    bursts = [b * 0.1 + k * 0.0001 for b in range(20) for k in range(7)]
    rate, gaps = rate_and_gaps(np.array([*bursts, bursts[-1] + 1.0]))   # ten burst periods
    assert 40 < rate < 75 and gaps == 1
    assert rate_and_gaps(np.arange(100) * 0.02) == (pytest.approx(50.0), 0)
    assert rate_and_gaps(np.r_[np.arange(100), np.arange(200, 300)] * 0.001)[1] == 1   # 1 kHz
    assert rate_and_gaps(np.array([1.0])) == (0.0, 0)


@pytest.mark.system
def test_flipper_bag_info_export_and_plot(tmp_path):
    from flipper_interfaces_msgs.msg import FlipperEstimate, GaitState

    writer = _commands_bag(tmp_path / 'bag', 100)   # 100 commands at 1 kHz
    writer.add_topic('/flipper/estimate', 'flipper_interfaces_msgs/msg/FlipperEstimate')
    writer.add_topic('/flipper/gait_state', 'flipper_interfaces_msgs/msg/GaitState')
    for i in range(50):
        estimate = FlipperEstimate(source=i % 2, total_thrust=0.01 * i)
        estimate.left.area = 1e-4 * i
        stamp = 1_000_000_000 + i * 2_000_000
        writer.write('/flipper/estimate', serialize_message(estimate), stamp)
    writer.write('/flipper/gait_state', serialize_message(GaitState(phase=1)), 1_000_000_000)
    folder = writer.close()
    info = _flipper_bag('info', str(folder))
    assert info.returncode == 0, info.stderr
    assert '/flipper/command' in info.stdout and '1000.0' in info.stdout   # rate (Hz)
    assert 'messages: 151' in info.stdout
    out = tmp_path / 'estimate.csv'
    export = _flipper_bag('export', str(folder), '--topic', '/flipper/estimate', '--csv', str(out))
    assert export.returncode == 0, export.stderr
    rows = out.read_text().splitlines()
    assert len(rows) == 51 and 'left.sub_areas[3]' in rows[0] and 'total_thrust' in rows[0]
    plot = _flipper_bag('plot', str(folder), '--out', str(tmp_path / 'plots'))
    assert plot.returncode == 0, plot.stderr
    assert (tmp_path / 'plots' / 'bag.png').read_bytes()[:4] == b'\x89PNG'


@pytest.mark.system
@pytest.mark.parametrize('args', [('info', '{bad}'), ('export', '{bag}', '--topic', '/none',
                                                       '--csv', '{tmp}/x.csv')])
def test_flipper_bag_errors_are_one_line(tmp_path, args):
    (tmp_path / 'bad.mcap').write_bytes(b'nope')
    _commands_bag(tmp_path / 'bag', 3).close()
    values = {'bad': tmp_path / 'bad.mcap', 'bag': tmp_path / 'bag', 'tmp': tmp_path}
    result = _flipper_bag(*(a.format(**values) for a in args))
    assert result.returncode == 2 and result.stderr.startswith('flipper_bag: error: ')
    assert result.stderr.count('\n') == 1


@pytest.mark.system
def test_the_flipper_bag_executable_exits_2_with_one_line(tmp_path):
    import subprocess

    (tmp_path / 'bad.mcap').write_bytes(b'nope')
    result = subprocess.run([shutil.which('flipper_bag'), 'info', str(tmp_path / 'bad.mcap')],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and result.stderr.startswith('flipper_bag: error: ')
    assert result.stderr.count('\n') == 1 and 'Traceback' not in result.stderr


def test_drop_count_from_one_publishers_sequence_gaps_and_only_then():
    from flipper_control.bag.recording import TopicCounter
    counter = TopicCounter()
    counter.saw_publishers([[1] * 16])
    for sequence in (1, 2, 5, 6):
        counter.saw(sequence)
    assert counter.countable and counter.dropped == 2
    counter.saw(3)   # backwards: another publisher (or a restart) is interleaved
    assert not counter.countable and 'drops not counted' in counter.report()
    other = TopicCounter()
    other.saw_publishers([[1] * 16, [2] * 16])
    assert not other.countable


@pytest.mark.parametrize('fraction', [0.1, 0.5, 0.999])
def test_a_cut_bag_is_read_to_its_last_complete_record_and_the_loss_said(tmp_path, fraction):
    whole = estimate_bag(tmp_path / 'bag', 2000)
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(whole.read_bytes()[:int(whole.stat().st_size * fraction)])
    reader = BagReader(cut)
    thrusts = [m.total_thrust for _, m in ros_messages(reader)]
    assert thrusts == pytest.approx([0.001 * i for i in range(len(thrusts))])   # a prefix
    assert len(thrusts) >= 2000 * fraction - 200
    [damage] = reader.report.recovered
    assert 'lost the rest of the file' in damage.describe()
    info = _flipper_bag('info', str(cut))
    assert info.returncode == 0 and f'messages: {len(thrusts)}' in info.stdout, info.stderr
    assert 'damaged: ' in info.stderr and 'Traceback' not in info.stderr


def test_a_damaged_chunk_is_skipped_its_span_said_and_the_rest_read(tmp_path):
    data, middle = damage_middle_chunk(estimate_bag(tmp_path / 'bag', 2000))
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(bytes(data))
    reader = BagReader(damaged)
    times = [m.log_time_ns for m in reader.messages()]
    [damage] = reader.report.recovered
    assert damage.offset == middle.chunk_start_offset and 'one chunk' in damage.lost
    lost = 2000 - len(times)
    assert 0 < lost < 200 and times == sorted(times)
    assert not any(middle.message_start_time <= t <= middle.message_end_time for t in times)
    export = _flipper_bag('export', str(damaged), '--topic', '/flipper/estimate', '--csv',
                          str(tmp_path / 'e.csv'))
    assert export.returncode == 0 and f'wrote {len(times)} rows' in export.stdout
    assert 'damaged: ' in export.stderr


def test_playback_keeps_the_recorded_spacing_scaled_by_rate_and_ticks_the_clock():
    import threading
    import time

    from flipper_control.bag.playback import play

    class Message:
        def __init__(self, log_time_ns: int) -> None:
            self.log_time_ns = log_time_ns

    published, ticks = [], []
    start = time.monotonic()
    finished = play([Message(t) for t in (1_000_000_000, 1_100_000_000, 1_300_000_000)],
                    1_000_000_000, 2.0, threading.Event(),
                    lambda m: published.append((time.monotonic() - start, m.log_time_ns)),
                    ticks.append)
    assert finished and [t for _, t in published] == [1_000_000_000, 1_100_000_000,
                                                      1_300_000_000]
    assert published[1][0] >= 0.05 and published[2][0] >= 0.15   # 0.1 s and 0.3 s at rate 2
    assert ticks == sorted(ticks) and len(ticks) >= 10   # /clock at 100 Hz while waiting
    assert ticks[-1] <= 1_300_000_000


def test_playback_stops_when_told():
    import threading

    from flipper_control.bag.playback import play

    class Message:
        log_time_ns = 10_000_000_000   # 10 s after the start

    stop = threading.Event()
    stop.set()
    assert play([Message()], 0, 1.0, stop, lambda m: None) is False
