"""flipper_model fit: constants identified from runs, the overlay the nodes load (issue 29).

The synthetic identification swims the mock with known perturbed constants (its geometry
overlay), records a bag with the recorder, and fits from the default geometry with
mock/odometry as the pose source; the unit tests do the same on table runs of the model.
"""

import math
from pathlib import Path
import re

from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_helpers import run_main, spin_until, spin_until_future, wait_for_service
from std_srvs.srv import Trigger
from swimmer import Swimmer
import yaml

from flipper_control.model.errors import GeometryError
from flipper_control.model.experiments import stroke
from flipper_control.model.fit import (
    constants_markdown,
    DEFAULT_CONSTANTS,
    fit,
    PAPER_CONSTANTS,
    runs_markdown,
    TableRun,
    track_poses,
)
from flipper_control.model.geometry import load_geometry, nested
from flipper_control.model.runs import paper_runs, read_track
from flipper_control.model.stroke import predict_swim, STROKE_FIELDS, StrokeParams
from flipper_control.phases import Phase
from flipper_control.tools.model_cli import main as flipper_model

# The perturbation: body drag x1.4, added mass x0.7, CD x1.2 (both of its values).
TRUTH = {'body.drag_coefficient': 0.9 * 1.4, 'body.added_mass_kg': 0.5 * 0.7,
         'water.drag_coefficient': 1.2, 'water.drag_coefficient_above_limit': 1.2}
RECOVERED = 0.10
# What the fit's bag swims: the turn separates the mass from the drags (the hull's yaw
# damping does not scale with it); its yaw rate builds over the strokes.
SWIMS = (('forward_85', 2), ('turn_left_155', 5))
DOCS = Path(__file__).resolve().parents[1] / 'docs' / 'model.md'


def _truth_runs(names: tuple[str, ...]) -> list[TableRun]:
    """Return runs measured on the perturbed model: distance and turn, exactly."""
    truth = load_geometry().with_values(TRUTH)
    gaits = {'forward 85': (stroke(85, 85, 16), 5), 'forward 155': (stroke(155, 155, 20), 3),
             'slow 35': (stroke(35, 35, 13), 8), 'turn': (stroke(20, 155, 20), 5)}
    runs = []
    for name in names:
        gait, strokes = gaits[name]
        swim = predict_swim(truth, gait, strokes)
        runs.append(TableRun(name, gait, strokes, swim.distance, swim.heading))
    return runs


def _assert_recovered(result) -> None:
    for name, value, half in zip(result.names, result.values, result.interval):
        assert value == pytest.approx(TRUTH[name], rel=RECOVERED), name
        assert abs(value - TRUTH[name]) <= half, f'{name}: {TRUTH[name]} outside {value} +- {half}'


@pytest.mark.unit
def test_table_runs_with_a_turn_recover_each_perturbed_constant_inside_its_interval():
    result = fit(load_geometry(), _truth_runs(('forward 85', 'forward 155', 'slow 35', 'turn')))
    _assert_recovered(result)
    assert max(result.rms(result.residual_after).values()) < 1e-4
    assert min(result.rms(result.residual_before).values()) > 0.01


@pytest.mark.unit
def test_straight_runs_cannot_tell_the_mass_from_the_drags_and_say_which_run_would():
    result = fit(load_geometry(), _truth_runs(('forward 85', 'forward 155', 'slow 35')))
    pairs = {(a, b): r for a, b, r in result.correlated_pairs()}
    assert abs(pairs['body.added_mass_kg', 'body.drag_coefficient']) > 0.99
    assert 'a turn' in result.hints['body.added_mass_kg', 'body.drag_coefficient']
    assert 'correlation' in constants_markdown(result)


@pytest.mark.unit
def test_an_overlay_replaces_only_its_constants_and_is_checked_by_the_schema(tmp_path):
    overlay = tmp_path / 'overlay.yaml'
    overlay.write_text(yaml.safe_dump({**nested({'body.drag_coefficient': 1.26}),
                                       'fit': {'runs': ['a']}}))
    base, loaded = load_geometry(), load_geometry(None, overlay)
    assert loaded.body.drag_coefficient == 1.26
    assert loaded.body.mass_kg == base.body.mass_kg and loaded.water == base.water
    for text, message in (('body: {mass: 2.0}', 'body.mass is not a constant'),
                          ('body: 2.0', 'body is a section of the geometry file'),
                          ('body: {mass_kg: -1.0}', 'body.mass_kg: -1.0 is less than'),
                          ('[1, 2]', 'a geometry overlay is a mapping')):
        overlay.write_text(text)
        with pytest.raises(GeometryError, match=re.escape(message)):
            load_geometry(None, overlay)


@pytest.mark.unit
def test_the_paper_fit_is_reproducible_and_its_docs_tables_match():
    geometry = load_geometry()
    runs = paper_runs(geometry)
    first, second = (fit(geometry, runs, PAPER_CONSTANTS) for _ in range(2))
    tables = constants_markdown(first) + '\n\n' + runs_markdown(first, runs)
    assert tables == constants_markdown(second) + '\n\n' + runs_markdown(second, runs)
    assert tables in DOCS.read_text(), 'docs/model.md: regenerate the fit tables'
    assert 'no' in runs_markdown(first, runs)   # one set cannot explain every row


@pytest.mark.unit
@pytest.mark.parametrize(('arguments', 'message'), [
    ([], 'fit needs runs'),
    (['--paper', '--constants', 'body.mass'], "'body.mass' is not a constant the fit can move"),
    (['--paper', '--noise-m', 'nan'], '--noise-m must be in (0, 1] m'),
    (['TABLE'], 'runs.0: Additional properties are not allowed'),
    (['DAMAGED'], 'not an MCAP file'),
    (['NOPOSE'], 'no pose source'),
])
def test_bad_fit_input_is_one_line_and_exit_2(tmp_path, arguments, message):
    table = tmp_path / 'runs.yaml'
    table.write_text(yaml.safe_dump({'runs': [{'name': 'a', 'push_velocity_rad_s': 16.0,
                                               'strokes': 3, 'distance_m': 0.5,
                                               'spread': 85}]}))   # spread_deg, misspelt
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(b'not a bag at all')
    nopose = _bag_without_pose(tmp_path / 'nopose')
    paths = {'TABLE': str(table), 'DAMAGED': str(damaged), 'NOPOSE': str(nopose)}
    result = run_main(flipper_model, 'fit', *(paths.get(a, a) for a in arguments))
    assert result.returncode == 2, result.stdout
    assert message in result.stderr and 'Traceback' not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def _bag_without_pose(path: Path) -> Path:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from flipper_control.bag.writer import BagWriter

    writer = BagWriter(path)
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    writer.write('/joint_states', serialize_message(JointState(name=['left_swing'])), 1)
    return writer.close()


@pytest.mark.unit
def test_a_bag_of_commands_and_a_tracker_pose_is_a_track_in_the_frame_it_started_in(tmp_path):
    """No joint_states: the commands' spreads become servo angles; PoseStamped is a pose.

    The bag is written by rosbags (an independent rosbag2 writer), as a pool-side recorder
    of another stack would write it.
    """
    from bag_helpers import typestore
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer

    from flipper_control.model.kinematics import servo_from_spread
    from flipper_interfaces_msgs.msg import FlipperCommand

    geometry, start_yaw, bag = load_geometry(), 0.5, tmp_path / 'pool'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        commands = writer.add_connection('/flipper/command',
                                         'flipper_interfaces_msgs/msg/FlipperCommand',
                                         typestore=typestore())
        poses = writer.add_connection('/tracker/pose', 'geometry_msgs/msg/PoseStamped',
                                      typestore=typestore())
        for i in range(20):
            stamp_ns = 1_000_000_000 + i * 20_000_000
            command = FlipperCommand()
            command.header.stamp.sec, command.header.stamp.nanosec = divmod(stamp_ns, 10**9)
            command.left.spread_angle, command.right.spread_angle = 0.05 * i, 0.1 * i
            command.left.swing_angle = command.right.swing_angle = 0.01 * i
            writer.write(commands, stamp_ns, serialize_message(command))
            pose = PoseStamped()
            pose.header.stamp = command.header.stamp
            forward = 0.0 if i < 12 else 0.01 * (i - 11)   # at rest, then 1 cm a step forward
            pose.pose.position.x = 2.0 + forward * math.cos(start_yaw)
            pose.pose.position.y = -1.0 + forward * math.sin(start_yaw)
            pose.pose.orientation.z, pose.pose.orientation.w = (math.sin(start_yaw / 2),
                                                                math.cos(start_yaw / 2))
            writer.write(poses, stamp_ns, serialize_message(pose))
    track = read_track(bag, geometry)
    assert track.spread[1] == pytest.approx(servo_from_spread(geometry, 0.1 * np.arange(20)))
    assert track.swing[0] == pytest.approx(0.01 * np.arange(20))
    assert track.time[-1] == pytest.approx(0.38)
    x, y, yaw = track.pose
    assert x[-1] == pytest.approx(0.08) and abs(y).max() < 1e-9 and abs(yaw).max() < 1e-9


@pytest.mark.system
@pytest.mark.beside   # no bound on time: the fit replays the shafts as they were recorded
@pytest.mark.timeout(150)
def test_a_bag_of_the_perturbed_mock_fits_its_constants_and_the_overlay_predicts_a_new_swim(
        graph, probe, tmp_path):
    from flipper_control.tools.bringup import node_set

    truth = tmp_path / 'truth.yaml'
    truth.write_text(yaml.safe_dump(nested(TRUTH)))
    nodes = {}
    for child in node_set(['--link', str(tmp_path / 'maestro'), '--no-record',
                           '--no-foxglove', '--no-state-publisher'], tmp_path):
        extra = ['-p', f'geometry_overlay:={truth}'] if child.name == 'mock_hardware' else []
        [nodes[child.name]] = graph.start_command([*child.argv, *extra])
    swimmer = Swimmer(probe).ready()
    odometry: list[Odometry] = []
    probe.create_subscription(Odometry, 'mock/odometry', odometry.append, 1000)
    reset = probe.create_client(Trigger, 'mock_hardware/reset_pose')
    wait_for_service(reset, 30.0)

    bag = _record(graph, probe, reset, odometry, tmp_path / 'pool_run', lambda: [
        _swim(swimmer, preset, strokes) for preset, strokes in SWIMS])
    geometry = load_geometry()
    track = read_track(bag, geometry)
    result = fit(geometry, [track], DEFAULT_CONSTANTS)
    print(constants_markdown(result))
    _assert_recovered(result)

    overlay = tmp_path / 'fitted.yaml'
    assert run_main(flipper_model, 'fit', str(bag), '--out', str(overlay)).returncode == 0
    fitted = load_geometry(None, overlay)
    graph.stop(nodes['gait_phase'])
    gait_argv = next(c.argv for c in node_set(['--link', str(tmp_path / 'maestro')], tmp_path)
                     if c.name == 'gait_phase')
    graph.start_command([*gait_argv, '-p', f'geometry_overlay:={overlay}'])
    swimmer.ready()
    results = []
    held_out = read_track(_record(graph, probe, reset, odometry, tmp_path / 'held_out',
                                  lambda: results.append(_swim(swimmer, 'forward_155', 3))),
                          geometry)   # not in the fit
    in_force = next(s.params for s in reversed(swimmer.states) if s.phase == Phase.PUSH)
    gait = StrokeParams(**{name: getattr(in_force, name) for name in STROKE_FIELDS})
    # gait_phase predicts with the overlay (for the commanded swing; the servo limits clip it)
    assert results[0].predicted_distance == pytest.approx(predict_swim(fitted, gait, 3).distance,
                                                          rel=1e-9)
    # The model on the held-out run's shafts: the fitted constants swim it as the mock did.
    # At the last pose: the shafts may run on past it (odometry at 25 Hz, the bag's last take)
    # while the body still glides, which alone is about 1 % of the distance.
    measured, at = held_out.pose[0, -1], held_out.pose_time[-1]
    default_x, fitted_x = (np.interp(at, held_out.time, track_poses(g, held_out)[0])
                           for g in (geometry, fitted))
    print(f'held-out forward_155 x 3: mock {measured * 100:.2f} cm; the model on its shafts '
          f'{default_x * 100:.2f} cm with the default geometry, {fitted_x * 100:.2f} cm fitted')
    assert abs(fitted_x - measured) < 0.01 * abs(measured)
    # And five times closer than the default wherever the default misses by more than that:
    # a straight swim can hide the perturbation (more body drag, more thrust), and in fresh
    # clone 87 the default came within 0.3 mm of 82 mm (the constants were recovered above).
    if abs(default_x - measured) > 0.01 * abs(measured):
        assert abs(fitted_x - measured) < 0.2 * abs(default_x - measured)


def _record(graph, probe, reset, odometry: list, bag: Path, swim) -> Path:
    """Record the mock's shafts and odometry over swim(), from rest at the origin."""
    _from_rest(probe, reset, odometry)   # before: the reset's jump is no swim
    recorder = graph.start('recorder', '-p', f'output:={bag}', '-p',
                           'topics:=["/mock/joint_states", "/mock/odometry"]')
    # Written, not only subscribed: a reader in the graph may not be matched yet, and a bag
    # whose first pose comes after the swim began does not start from rest.
    spin_until(probe, lambda: all(
        topic in recorder.counters and recorder.counters[topic].written
        for topic in ('/mock/joint_states', '/mock/odometry')), 20.0,
        'the recorder writing the mock topics')
    swim()
    graph.stop(recorder)
    return bag


def _from_rest(probe, reset, odometry: list) -> None:
    assert spin_until_future(probe, reset.call_async(Trigger.Request()), 10.0, 'reset').success
    spin_until(probe, lambda: odometry and math.hypot(
        odometry[-1].pose.pose.position.x, odometry[-1].twist.twist.linear.x) < 1e-6,
        10.0, 'the body at rest at the origin')


def _swim(swimmer: Swimmer, preset: str, strokes: int):
    handle = swimmer.send(preset, strokes)
    result = spin_until_future(swimmer.node, handle.get_result_async(), 60.0, preset).result
    assert result.strokes_completed == strokes
    return result
