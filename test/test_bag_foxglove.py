"""flipper_bag foxglove: a recorded bag's copy for Foxglove carries the robot's transforms.

Read back with the mcap library and decoded independently: CDR with mcap-ros2-support's
decoder, Foxglove's protobuf FrameTransforms with a wire-format reader written here from
the published schema (foxglove/schemas FrameTransforms.proto), not with the SDK that wrote it.
"""

import math
import struct

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from flipper_control.bag.writer import BagWriter
from flipper_control.robot.description import urdf_file
from flipper_control.robot.kinematic_tree import KinematicTree
from flipper_control.tools.flipper_bag import main as flipper_bag

pytestmark = pytest.mark.install

SERVO_ANGLES = np.linspace(0.0, 1.4, 8)


def _fields(data: bytes) -> list[tuple[int, object]]:
    """Protobuf wire format: (field number, bytes | int | float64) in order."""
    fields, at = [], 0
    while at < len(data):
        key, at = _varint(data, at)
        number, wire = key >> 3, key & 7
        if wire == 2:
            length, at = _varint(data, at)
            fields.append((number, data[at:at + length]))
            at += length
        elif wire == 1:
            fields.append((number, struct.unpack_from('<d', data, at)[0]))
            at += 8
        elif wire == 0:
            value, at = _varint(data, at)
            fields.append((number, value))
        else:
            raise AssertionError(f'unexpected wire type {wire}')
    return fields


def _varint(data: bytes, at: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[at]
        at += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            return value, at


def _frame_transforms(data: bytes) -> dict[tuple[str, str], tuple[list, list]]:
    """FrameTransforms { repeated FrameTransform transforms = 1 }: (parent, child) -> pose."""
    found = {}
    for _, item in [f for f in _fields(data) if f[0] == 1]:
        fields = dict(_fields(item))   # 2 parent, 3 child, 4 translation, 5 rotation
        vector = dict(_fields(fields.get(4, b'')))
        quaternion = dict(_fields(fields.get(5, b'')))
        found[(fields[2].decode(), fields[3].decode())] = (
            [vector.get(i, 0.0) for i in (1, 2, 3)],
            [quaternion.get(i, 0.0) for i in (1, 2, 3, 4)])
    return found


def _bag(folder) -> None:
    writer = BagWriter(folder)
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    writer.add_topic('/mock/odometry', 'nav_msgs/msg/Odometry')
    for index, servo in enumerate(SERVO_ANGLES):
        joints = JointState(name=['left_spread_servo', 'left_swing', 'right_spread_servo',
                                  'right_swing'], position=[servo, 0.1, servo, math.nan])
        joints.header.frame_id = 'base_link'
        odometry = Odometry(child_frame_id='base_link')
        odometry.header.frame_id = 'odom'
        odometry.pose.pose.position.x = 0.01 * index
        odometry.pose.pose.orientation.w = 1.0
        stamp = 1_000_000_000 + index * 20_000_000
        writer.write('/joint_states', serialize_message(joints), stamp)
        writer.write('/mock/odometry', serialize_message(odometry), stamp + 1)
    writer.close()


def test_the_copy_adds_transforms_from_the_kinematics_and_the_description(tmp_path, capsys):
    _bag(tmp_path / 'bag')
    out = tmp_path / 'copy.mcap'
    assert flipper_bag(['foxglove', str(tmp_path / 'bag'), '--out', str(out)]) == 0
    assert f'{2 * len(SERVO_ANGLES)} transforms added on /flipper/transforms' in \
        capsys.readouterr().out
    tree = KinematicTree(urdf_file().read_text())
    transforms, description, copied = [], None, 0
    with out.open('rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for schema, channel, message in reader.iter_messages():
            if channel.topic == '/flipper/transforms':
                assert (schema.name, channel.message_encoding) == (
                    'foxglove.FrameTransforms', 'protobuf')
                transforms.append(_frame_transforms(message.data))
            elif channel.topic == '/robot_description':
                description = DecoderFactory().decoder_for('cdr', schema)(message.data).data
            else:
                copied += 1
    assert copied == 2 * len(SERVO_ANGLES)
    assert description == urdf_file().read_text()
    toe_frames = [t for t in transforms if ('left_flipper', 'left_toe_a') in t]
    assert len(toe_frames) == len(SERVO_ANGLES)
    for servo, found in zip(SERVO_ANGLES, toe_frames):
        expected = {(t.parent, t.child): t.rotation for t in tree.transforms(
            {'left_spread_servo': servo, 'left_swing': 0.1, 'right_spread_servo': servo})}
        assert found[('left_flipper', 'left_toe_a')][1] == pytest.approx(
            list(expected[('left_flipper', 'left_toe_a')]), abs=1e-12)
    bodies = [t[('odom', 'base_link')][0][0] for t in transforms if ('odom', 'base_link') in t]
    assert bodies == pytest.approx([0.01 * i for i in range(len(SERVO_ANGLES))])


def test_an_existing_output_is_not_overwritten(tmp_path, capsys):
    _bag(tmp_path / 'bag')
    (tmp_path / 'copy.mcap').write_text('keep me')
    assert flipper_bag(['foxglove', str(tmp_path / 'bag'), '--out',
                        str(tmp_path / 'copy.mcap')]) == 2
    assert 'exists' in capsys.readouterr().err
    assert (tmp_path / 'copy.mcap').read_text() == 'keep me'


def test_an_output_in_a_missing_folder_is_one_line(tmp_path, capsys):
    _bag(tmp_path / 'bag')
    assert flipper_bag(['foxglove', str(tmp_path / 'bag'), '--out',
                        str(tmp_path / 'no' / 'copy.mcap')]) == 2
    assert 'does not exist' in capsys.readouterr().err
