"""nodes/fixed_cdr: every byte against rclpy's serialize_message (Fast CDR), the counterpart."""

import math
import random

from geometry_msgs.msg import Vector3Stamped
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from flipper_control.nodes.fixed_cdr import FixedLayout, FlatReader
from flipper_interfaces_msgs.msg import FlipperCommand, FlipperEstimate, FlipperSideEstimate

FRAMES = {'header.frame_id': 'robot1/base_link', 'left.frame_id': 'robot1/left_flipper',
          'right.frame_id': 'r'}


def _side(rng: random.Random) -> dict:
    values = {}
    for name, kind in FlipperSideEstimate.get_fields_and_field_types().items():
        if kind == 'double':
            values[name] = rng.uniform(-1e3, 1e3)
        elif kind == 'double[4]':
            values[name] = [rng.uniform(-1.0, 1.0) for _ in range(4)]
    return values


def _message(values: dict) -> FlipperEstimate:
    message = FlipperEstimate(source=values['source'])
    message.header.frame_id = FRAMES['header.frame_id']
    message.header.stamp.sec, message.header.stamp.nanosec = (
        values['header']['stamp']['sec'], values['header']['stamp']['nanosec'])
    for side in ('left', 'right'):
        side_message = getattr(message, side)
        side_message.frame_id = FRAMES[f'{side}.frame_id']
        for name, value in values[side].items():
            setattr(side_message, name, value)
    for name in ('total_thrust', 'total_drag', 'net_force', 'yaw_moment'):
        setattr(message, name, values[name])
    return message


@pytest.mark.parametrize('seed', range(5))
def test_a_packed_estimate_is_byte_for_byte_what_rclpy_serializes(seed):
    rng = random.Random(seed)
    values = {'header': {'stamp': {'sec': rng.randrange(2**31),
                                   'nanosec': rng.randrange(10**9)}},
              'source': rng.choice([FlipperEstimate.SOURCE_COMMANDED,
                                    FlipperEstimate.SOURCE_MEASURED]),
              'left': _side(rng), 'right': _side(rng),
              **{name: rng.uniform(-10, 10) for name in ('total_thrust', 'total_drag',
                                                          'net_force', 'yaw_moment')}}
    values['right']['reynolds'] = math.inf   # special values pass as they are
    layout = FixedLayout(FlipperEstimate, FRAMES)
    packed, expected = layout.pack(values), serialize_message(_message(values))
    assert len(packed) == len(expected)
    # Fast CDR leaves its padding bytes as the buffer had them; ours are zeros.
    assert [packed[i] for i in layout.padding] == [0] * len(layout.padding)
    padding = set(layout.padding)
    assert [b for i, b in enumerate(packed) if i not in padding] == \
        [b for i, b in enumerate(expected) if i not in padding]
    back = deserialize_message(packed, FlipperEstimate)
    assert back.left.frame_id == 'robot1/left_flipper' and back.right.reynolds == math.inf
    assert list(back.right.toe_angles) == values['right']['toe_angles']


def test_a_type_it_cannot_lay_out_or_a_missing_string_is_refused_at_construction():
    with pytest.raises(TypeError, match='JointState.name: .* has no flat CDR layout'):
        FixedLayout(JointState, {'header.frame_id': 'base_link'})   # sequences
    with pytest.raises(TypeError, match='string field left.frame_id has no fixed value'):
        FixedLayout(FlipperEstimate, {'header.frame_id': 'base_link'})
    with pytest.raises(TypeError, match=r"no string field \['header.frame'\]"):
        FixedLayout(Vector3Stamped, {'header.frame_id': 'a', 'header.frame': 'b'})


def test_a_wrong_array_length_or_a_missing_field_is_an_error_not_a_shifted_message():
    layout = FixedLayout(FlipperEstimate, FRAMES)
    rng = random.Random(0)
    values = {'header': {'stamp': {'sec': 1, 'nanosec': 2}}, 'source': 0,
              'left': _side(rng), 'right': _side(rng), 'total_thrust': 0.0,
              'total_drag': 0.0, 'net_force': 0.0, 'yaw_moment': 0.0}
    values['left']['toe_angles'] = [0.0] * 3
    with pytest.raises(ValueError, match='left.toe_angles has 3 values, not 4'):
        layout.pack(values)
    del values['left']['toe_angles']
    with pytest.raises(KeyError):
        layout.pack(values)


@pytest.mark.parametrize('frame', ['', 'b', 'robot1/base_link', 'ü' * 7])
def test_a_command_serialized_by_rclpy_reads_back_field_for_field(frame):
    rng = random.Random(len(frame))
    message = FlipperCommand(phase=3, stroke=rng.randrange(2**32))
    message.header.frame_id = frame
    message.header.stamp.sec, message.header.stamp.nanosec = -5, 999_999_999
    for side in (message.left, message.right):
        side.spread_angle, side.swing_angle, side.swing_velocity = (
            rng.uniform(-4, 4) for _ in range(3))
    read = FlatReader(FlipperCommand).read(serialize_message(message))
    assert read.header.frame_id == frame and read.header.stamp.sec == -5
    assert read.header.stamp.nanosec == 999_999_999
    assert (read.phase, read.stroke) == (3, message.stroke)
    for side in ('left', 'right'):
        for name in ('spread_angle', 'swing_angle', 'swing_velocity'):
            assert getattr(getattr(read, side), name) == getattr(getattr(message, side), name)


def test_an_estimate_reads_back_arrays_and_all():
    rng = random.Random(7)
    values = {'header': {'stamp': {'sec': 1, 'nanosec': 2}}, 'source': 1,
              'left': _side(rng), 'right': _side(rng), 'total_thrust': 0.5,
              'total_drag': 0.25, 'net_force': 0.25, 'yaw_moment': -1.0}
    read = FlatReader(FlipperEstimate).read(serialize_message(_message(values)))
    assert read.left.toe_angles == tuple(values['left']['toe_angles'])
    assert read.right.frame_id == FRAMES['right.frame_id'] and read.yaw_moment == -1.0


@pytest.mark.parametrize('data, why', [
    (b'', 'not little-endian CDR'), (b'\x00\x00\x00\x00' + bytes(80), 'not little-endian CDR'),
    (b'\x00\x01\x00\x00\x05\x00', 'malformed CDR'),
    (b'\x00\x01\x00\x00' + bytes(8) + b'\x03\x00\x00\x00abc' + bytes(60), 'without its NUL'),
    (b'\x00\x01\x00\x00' + bytes(8) + b'\xff\xff\xff\x00', 'malformed CDR')])
def test_bytes_that_are_no_command_raise_value_error_not_something_else(data, why):
    with pytest.raises(ValueError, match=why):
        FlatReader(FlipperCommand).read(data)


def test_a_type_with_a_sequence_cannot_be_read_flat():
    with pytest.raises(TypeError, match='JointState.name: .* has no flat CDR layout'):
        FlatReader(JointState)
