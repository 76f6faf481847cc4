"""recorder and replay: record the mock swim and replay it, survive kill -9 and SIGTERM.

In this process (test/inprocess.py); as processes for the signals and exit codes.
"""

import math
import signal
import time

from bag_helpers import assert_rosbag2_reads
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.action import ActionClient
from rclpy.duration import Duration
from rclpy.serialization import deserialize_message, serialize_message
from ros_helpers import (
    DriverDiagnostics,
    executable,
    NodeProcess,
    run_main,
    spin_until,
    spin_until_future,
    wait_for_output,
    wait_for_server,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from flipper_control.bag.reader import BagReader, message_class
from flipper_control.model.kinematics import servo_of_spread
from flipper_interfaces_msgs.action import Swim
from flipper_interfaces_msgs.msg import FlipperCommand, GaitParams

pytestmark = [pytest.mark.system, pytest.mark.timeout(150)]


def _rising_edges(times, values, threshold: float) -> list[float]:
    return [t for (t0, v0), (t, v) in zip(zip(times, values), zip(times[1:], values[1:]))
            if v0 < threshold <= v]


def _replay(graph, *ros_args: str):
    """Play a bag in this process to its end; return the replay node (exit_code, its log)."""
    replay = graph.start('replay', *ros_args)
    graph.wait_until(replay.done.is_set, 60.0, 'the replay to end')
    graph.wait_until(lambda: 'replay finished' in graph.log_text(), 5.0, 'its summary')
    return replay


def test_record_the_mock_swim_and_replay_it_onto_a_fresh_driver(graph, probe, tmp_path):
    bag = tmp_path / 'swim_bag'
    topics = '[/flipper/command,/joint_states,/flipper/gait_state,/flipper/estimate]'
    run_dir = tmp_path / 'run-set'
    node_set = graph.start_set(run_dir, '--link', str(tmp_path / 'm1'), '--no-foxglove')
    recorder = graph.start('recorder', '-p', f'output:={bag}', '-p', f'topics:={topics}',
                           '-r', '__node:=swim_recorder')
    actions = graph.start('recorder', '-p', f'output:={tmp_path / "action_bag"}', '-p',
                          'include_hidden_topics:=true', '-p', 'topics:=[/flipper/swim/'
                          '_action/feedback,/flipper/swim/_action/status]',
                          '-r', '__node:=action_recorder')
    client = ActionClient(probe, Swim, 'flipper/swim')
    wait_for_server(client, probe, 'flipper/swim', 30.0)
    graph.wait_until(lambda: 'recording /flipper/command' in graph.log_text(), 30.0,
                     'the recorder to subscribe')
    goal = Swim.Goal(params=GaitParams(mode=GaitParams.MODE_SWIM, preset='forward_85'),
                     strokes=3)
    handle = spin_until_future(probe, client.send_goal_async(goal), 10.0, 'accept')
    spin_until_future(probe, handle.get_result_async(), 30.0, 'swim result')
    for node in (recorder, actions, *reversed(node_set)):
        graph.stop(node)
    assert 'bag closed' in graph.log_text() and 'dropped 0' in graph.log_text(), graph.log_text()
    feedback = [deserialize_message(m.data, message_class(m.type_name)) for m in BagReader(
        tmp_path / 'action_bag').messages({'/flipper/swim/_action/feedback'})]
    assert {f.feedback.stroke for f in feedback} >= {1, 2, 3}, graph.log_text()
    assert assert_rosbag2_reads(tmp_path / 'action_bag') >= len(feedback)
    assert assert_rosbag2_reads(bag) > 100            # an independent rosbag2 reader agrees
    assert assert_rosbag2_reads(run_dir / 'bag') > 100   # and on what the set recorded
    recorded = [m for m in BagReader(bag).messages({'/flipper/command'})]
    commands = [deserialize_message(m.data, FlipperCommand) for m in recorded]
    times = [m.log_time_ns / 1e9 for m in recorded]
    spreads = [float(servo_of_spread(c.left.spread_angle)) for c in commands]
    recorded_edges = _rising_edges(times, spreads, 0.3)
    assert len(recorded_edges) == 3
    with (sorted(bag.glob('*.mcap'))[0]).open('rb') as handle:   # Foxglove's decoder agrees
        decoded = [d for _, c, _, d in make_reader(
            handle, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=['/flipper/command'])]
    assert [d.left.spread_angle for d in decoded] == [c.left.spread_angle for c in commands]

    link = tmp_path / 'm2'
    seen: list[tuple[float, float]] = []   # (the mock's stamp: when it sampled the shaft, s)
    driver = DriverDiagnostics(probe)
    probe.create_subscription(JointState, 'mock/joint_states', lambda m: seen.append(
        (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
         dict(zip(m.name, m.position)).get('left_spread_servo', math.nan))), 100)
    graph.start('mock_hardware', '-p', f'link_path:={link}')
    graph.start('servo_driver', '-p', f'port:={link}', '-p', 'autostart:=true',
                '-p', 'require_estop_lock:=false', '-p',
                'command_timeout_s:=1.0', '-p', 'use_sim_time:=true')   # the bag's /clock
    spin_until(probe, lambda: seen and driver.get('active') == 'True', 30.0,
               'the fresh mock and the driver active')
    graph.log.clear()
    replay = _replay(graph, '-p', f'bag:={bag}', '-p', 'topics:=[/flipper/command]')
    assert replay.exit_code == 0, graph.log_text()
    assert f'{len(recorded)} messages published' in graph.log_text()
    replayed_times = [t for t, _ in seen]
    replayed_edges = _rising_edges(replayed_times, [0.0 if math.isnan(v) else v
                                                    for _, v in seen], 0.3)
    assert len(replayed_edges) == 3, 'the replayed gait did not move the mock three times'
    recorded_gaps = [b - a for a, b in zip(recorded_edges, recorded_edges[1:])]
    replayed_gaps = [b - a for a, b in zip(replayed_edges, replayed_edges[1:])]
    # Each edge is sampled at the mock's 50 Hz (20 ms) on both sides: a gap within 50 ms.
    for recorded_gap, replayed_gap in zip(recorded_gaps, replayed_gaps):
        assert replayed_gap == pytest.approx(recorded_gap, abs=0.05)


def test_a_recorder_on_a_filling_disk_stops_with_one_line_and_a_readable_bag(graph, probe,
                                                                           small_disk):
    import os

    from flipper_control.nodes.recorder import EXIT_RECORDING_STOPPED

    publisher = probe.create_publisher(String, 'noise', 100)
    recorder = graph.start('recorder', '-p', f'output:={small_disk / "bag"}', '-p',
                           'topics:=[/noise]', '-p', 'min_free_mb:=1.0', '-p',
                           'flush_interval_s:=0.1')
    graph.wait_until(lambda: publisher.publish(String(data=os.urandom(20000).hex())) or
                     recorder.done.is_set(), 30.0, 'the recorder to stop for space')
    assert recorder.exit_code == EXIT_RECORDING_STOPPED
    said = graph.wait_until(lambda: 'recording stopped: ' in graph.log_text() and
                            graph.log_text(), 5.0, 'the stop said')
    assert 'MB free on the disk of' in said
    graph.stop(recorder)   # as run_node would now: finish() closes the bag
    written = recorder.counters['/noise'].written
    assert written > 0 and assert_rosbag2_reads(small_disk / 'bag') == written


def test_kill_9_loses_at_most_the_last_flush(ros_node, tmp_path):
    bag = tmp_path / 'killed'
    publisher = ros_node.create_publisher(String, 'chatter', 100)
    recorder = NodeProcess([executable('recorder'), '--ros-args', '-p', f'output:={bag}',
                            '-p', 'topics:=[/chatter]'])
    sent = 0
    wait_for_output(recorder, 'recording /chatter',
                    action=lambda: publisher.publish(String(data='warm-up')))
    start = time.monotonic()
    while time.monotonic() - start < 2.0:      # 100 Hz for 2 s: two flushes
        publisher.publish(String(data=f'message {sent}'))
        sent += 1
        time.sleep(0.01)   # paces the publisher at 100 Hz
    recorder.process.send_signal(signal.SIGKILL)
    recorder.process.wait(5)
    reader = BagReader(bag)
    recovered = [deserialize_message(m.data, String).data for m in reader.messages()]
    counted = [r for r in recovered if r.startswith('message ')]
    assert reader.report.recovered, 'a killed recorder leaves an unfinished file'
    # flush_interval_s = 1.0: at most the last second (100 messages) plus a little is lost
    assert len(counted) >= sent - 130, (len(counted), sent)
    assert counted == [f'message {i}' for i in range(len(counted))]


def test_recorder_picks_up_new_topics_and_exits_cleanly_on_sigterm(ros_node, tmp_path):
    bag = tmp_path / 'all'
    recorder = NodeProcess([executable('recorder'), '--ros-args', '-p', f'output:={bag}',
                            '-p', 'discovery_period_s:=0.2'])
    late = ros_node.create_publisher(String, 'late_topic', 10)
    wait_for_output(recorder, 'recording /late_topic',
                    action=lambda: late.publish(String(data='hello')))
    heard: list = []
    ros_node.create_subscription(String, 'late_topic', heard.append, 10)
    # The recorder said it subscribed; under load its reader may match after ours has
    # heard five (a fresh clone's run recorded none): count from its match on.
    spin_until(ros_node, lambda: late.get_subscription_count() >= 2, 10.0,
               "the recorder's subscription matched")
    spin_until(ros_node, lambda: late.publish(String(data='hello')) or len(heard) >= 5, 10.0,
               'five more messages on the topic')
    # Ours heard them inside this process; the recorder's reader has them once it acked
    # (a fresh clone's run under load closed the bag before they had arrived).
    assert late.wait_for_all_acked(Duration(seconds=10)), 'the recorder never acked'
    recorder.process.send_signal(signal.SIGTERM)
    assert recorder.process.wait(10) == 0
    assert 'bag closed' in recorder.output()
    assert any(m.topic == '/late_topic' for m in BagReader(bag).messages())
    assert not BagReader(bag).report.recovered


def test_drops_are_not_guessed_on_a_topic_a_second_publisher_joins(ros_node, tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    first = ros_node.create_publisher(String, 'shared', reliable)
    recorder = NodeProcess([executable('recorder'), '--ros-args', '-p',
                            f'output:={tmp_path / "b"}', '-p', 'topics:=[/shared]', '-p',
                            'discovery_period_s:=0.2'])
    spin_until(ros_node, lambda: first.get_subscription_count() > 0, 30.0, 'the recorder')
    second = ros_node.create_publisher(String, 'shared', reliable)   # joins later, as on /rosout
    spin_until(ros_node, lambda: second.get_subscription_count() > 0, 10.0, 'second matched')
    for index in range(200):   # interleaved: the sequence numbers jump forward and back
        (first if index % 2 else second).publish(String(data=str(index)))
    end = time.monotonic() + 1.0
    spin_until(ros_node, lambda: time.monotonic() > end, 2.0)
    assert recorder.stop() == 0
    summary = next(line for line in recorder.output().splitlines() if '/shared:' in line)
    assert 'drops not counted (2 publishers' in summary, recorder.output()


def test_replay_of_a_missing_or_corrupt_bag_is_one_line(tmp_path):
    import subprocess
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(b'garbage')
    for path, message in ((tmp_path / 'none', 'no such file or folder'),
                          (bad, 'not an MCAP file')):
        result = subprocess.run([executable('replay'), '--ros-args', '-p', f'bag:={path}'],
                                capture_output=True, text=True, timeout=60)
        assert result.returncode == 2
        assert message in result.stderr and result.stderr.count('\n') == 1


@pytest.mark.parametrize('params, code, said', [
    (["topics:=['/nope']"], 2, "matches topics ['/nope']; it holds /flipper/estimate"),
    (['loop:=true', 'start_offset_s:=1000.0'], 0, 'loop: a pass played nothing'),
], ids=['no_matching_topic', 'loop_past_the_end'])
def test_a_replay_with_nothing_to_play_says_so_and_ends(tmp_path, params, code, said):
    import subprocess

    from bag_helpers import estimate_bag
    bag = estimate_bag(tmp_path / 'bag', 10)
    result = subprocess.run([executable('replay'), '--ros-args', '-p', f'bag:={bag}', '-p',
                             'delay_s:=0.0', *(arg for p in params for arg in ('-p', p))],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == code and said in result.stderr, result.stderr
    assert 'Traceback' not in result.stderr


def test_replay_of_a_damaged_bag_plays_the_rest_says_what_was_lost_and_ends(tmp_path):
    import subprocess

    from bag_helpers import damage_middle_chunk, estimate_bag
    data, _ = damage_middle_chunk(estimate_bag(tmp_path / 'bag', 2000))
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(bytes(data[:int(len(data) * 0.9)]))   # and cut, as a killed writer
    result = subprocess.run([executable('replay'), '--ros-args', '-p', f'bag:={damaged}', '-p',
                             'rate:=100.0', '-p', 'delay_s:=0.0'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert 'lost one chunk' in result.stderr and 'lost the rest of the file' in result.stderr
    assert 'Traceback' not in result.stderr
    published = int(result.stderr.split('replay finished: ')[1].split()[0])
    assert 1500 < published < 2000   # all but one chunk and the cut tail


def test_unknown_schema_is_skipped_with_a_warning(graph, probe, tmp_path):
    from mcap.writer import Writer
    from std_msgs.msg import String as StdString

    path = tmp_path / 'mixed.mcap'
    with path.open('wb') as handle:
        writer = Writer(handle)
        writer.start(profile='ros2')
        ghost = writer.register_schema('ghost_msgs/msg/Ghost', 'ros2msg', b'int32 boo\n')
        known = writer.register_schema('std_msgs/msg/String', 'ros2msg', b'string data\n')
        ghost_channel = writer.register_channel('/ghost', 'cdr', ghost)
        chatter = writer.register_channel('/mixed_chatter', 'cdr', known)
        from rclpy.serialization import serialize_message
        for i in range(5):
            writer.add_message(ghost_channel, 1_000_000_000 + i * 10_000_000,
                               b'\x00\x01\x00\x00\x07\x00\x00\x00', 0)
            writer.add_message(chatter, 1_000_000_000 + i * 10_000_000,
                               serialize_message(StdString(data=f'hi {i}')), 0)
        writer.finish()
    got = []
    probe.create_subscription(StdString, 'mixed_chatter', got.append, 10)
    replay = _replay(graph, '-p', f'bag:={path}')
    assert replay.exit_code == 0
    assert "skipping /ghost: type 'ghost_msgs/msg/Ghost' is not installed" in graph.log_text()
    assert "skipped {'/ghost': 5}" in graph.log_text()
    spin_until(probe, lambda: len(got) >= 5, 5.0, 'the known topic')


def test_replay_rate_remap_and_clock(graph, probe, tmp_path):
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from flipper_control.bag.writer import BagWriter

    writer = BagWriter(tmp_path / 'bag')
    writer.add_topic('/chatter', 'std_msgs/msg/String')
    for i in range(20):   # 2 s at 10 Hz, starting at t = 100 s
        writer.write('/chatter', serialize_message(String(data=str(i))),
                     100_000_000_000 + i * 100_000_000)
    writer.close()
    arrivals, clocks = [], []
    probe.create_subscription(String, 'replayed', lambda m: arrivals.append(
        (time.monotonic(), m.data)), 100)
    probe.create_subscription(Clock, '/clock', lambda m: clocks.append(
        m.clock.sec + m.clock.nanosec * 1e-9), 100)
    _replay(graph, '-p', f'bag:={tmp_path / "bag"}', '-p', 'rate:=2.0',
            '-p', "remap:=['/chatter:=/replayed']", '-p', 'start_offset_s:=0.5')
    spin_until(probe, lambda: len(arrivals) >= 15, 5.0, 'the replayed messages')
    assert [data for _, data in arrivals] == [str(i) for i in range(5, 20)]
    span = arrivals[-1][0] - arrivals[0][0]
    assert span == pytest.approx(1.4 / 2.0, abs=0.1)        # 1.4 s of bag at rate 2
    assert clocks and 100.4 < min(clocks) and max(clocks) <= 102.0


def test_replay_uses_the_recorded_qos_and_standard_remapping(graph, probe, tmp_path):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    from rclpy.serialization import serialize_message

    from flipper_control.bag.qos import qos_entry
    from flipper_control.bag.writer import BagWriter

    writer = BagWriter(tmp_path / 'bag')
    writer.add_topic('/latched', 'std_msgs/msg/String',
                     [qos_entry('keep_last', 1, 'reliable', 'transient_local')])
    writer.add_topic('/lossy', 'std_msgs/msg/String',
                     [qos_entry('keep_last', 5, 'best_effort', 'volatile')])
    for i in range(5):
        for topic in ('/latched', '/lossy'):
            writer.write(topic, serialize_message(String(data=str(i))), 10**9 + i * 10**8)
    writer.close()
    graph.start('replay', '-p', f'bag:={tmp_path / "bag"}', '-p', 'delay_s:=30.0',
                '-r', '/latched:=/robot1/latched')
    spin_until(probe, lambda: probe.get_publishers_info_by_topic('/robot1/latched')
               and probe.get_publishers_info_by_topic('/lossy'), 20.0, 'the replay publishers')
    latched = probe.get_publishers_info_by_topic('/robot1/latched')[0].qos_profile
    lossy = probe.get_publishers_info_by_topic('/lossy')[0].qos_profile
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert latched.reliability == ReliabilityPolicy.RELIABLE
    assert lossy.reliability == ReliabilityPolicy.BEST_EFFORT
    assert not probe.get_publishers_info_by_topic('/latched'), '-r was not applied'
    graph.assert_healthy()


def test_a_bag_written_by_rosbags_is_shown_and_replayed_onto_the_mock(graph, probe, tmp_path):
    from bag_helpers import typestore
    from rosbags.rosbag2 import StoragePlugin, Writer

    from flipper_control.tools.flipper_bag import main as flipper_bag

    bag, start_ns = tmp_path / 'foreign', time.time_ns()   # stamps on the driver's clock
    spreads = [0.4, 1.6, 0.4, 1.6]   # total spread: the servo gets 0.2, 0.8, 0.2, 0.8 rad
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/flipper/command',
                                           'flipper_interfaces_msgs/msg/FlipperCommand',
                                           typestore=typestore())
        for index in range(200):   # 4 s at 50 Hz, one second per spread
            stamp = start_ns + index * 20_000_000
            command = FlipperCommand()
            command.header.stamp.sec, command.header.stamp.nanosec = divmod(stamp, 10**9)
            command.left.spread_angle = command.right.spread_angle = spreads[index // 50]
            writer.write(connection, stamp, serialize_message(command))
    info = run_main(flipper_bag, 'info', str(bag))
    assert info.returncode == 0 and '/flipper/command' in info.stdout and '200' in info.stdout
    link = tmp_path / 'm'
    seen: list[tuple[float, float]] = []
    probe.create_subscription(JointState, 'joint_states', lambda m: seen.append(
        (time.monotonic(), dict(zip(m.name, m.position))['left_spread_servo'])), 100)
    graph.start('mock_hardware', '-p', f'link_path:={link}')
    graph.start('servo_driver', '-p', f'port:={link}', '-p', 'autostart:=true',
                '-p', 'require_estop_lock:=false', '-p',
                'use_sim_time:=true')
    spin_until(probe, lambda: seen, 30.0, 'the driver feedback')
    replay = _replay(graph, '-p', f'bag:={bag}')
    assert replay.exit_code == 0, graph.log_text()
    assert '200 messages published' in graph.log_text()
    levels = [round(v, 1) for _, v in seen if not math.isnan(v)]
    plateaus = [v for i, v in enumerate(levels) if i == 0 or v != levels[i - 1]]
    held = [v for v in plateaus if v in (0.2, 0.8)]
    assert [v for i, v in enumerate(held) if i == 0 or v != held[i - 1]] == [0.2, 0.8, 0.2, 0.8]
