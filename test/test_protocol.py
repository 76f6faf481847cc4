"""Maestro protocol and mock device core, checked against Pololu's documented bytes."""

from hypothesis import given
from hypothesis import strategies as st
import pytest

from flipper_control.hardware.calibration import load_calibration
from flipper_control.hardware.errors import CalibrationError
from flipper_control.hardware.mock_device import MockMaestro
from flipper_control.hardware.protocol import (
    Command,
    crc7,
    encode,
    error_names,
    Frame,
    FrameParser,
    MaestroErrorBits,
    set_multiple_targets,
)

pytestmark = pytest.mark.unit

# Byte sequences written out in the Pololu Maestro user's guide (0J40, section 5).
DOCUMENTED = [
    (bytes([0x84, 0x00, 0x70, 0x2E]), Frame(Command.SET_TARGET, 0, (6000,))),
    (bytes([0x84, 0x02, 0x70, 0x2E]), Frame(Command.SET_TARGET, 2, (6000,))),
    (bytes([0xAA, 0x0C, 0x04, 0x00, 0x70, 0x2E]), Frame(Command.SET_TARGET, 0, (6000,), 12)),
    (bytes([0x9F, 0x02, 0x03, 0x00, 0x00, 0x70, 0x2E]),
     Frame(Command.SET_MULTIPLE_TARGETS, 3, (0, 6000))),
    (bytes([0x87, 0x05, 0x0C, 0x01]), Frame(Command.SET_SPEED, 5, (140,))),
]


@pytest.mark.parametrize(('data', 'frame'), DOCUMENTED)
def test_documented_sequences_round_trip(data, frame):
    assert encode(frame) == data
    assert FrameParser().feed(data) == [frame]


def test_crc7_matches_the_documented_example():
    assert crc7(bytes([0x83, 0x01])) == 0x17


def test_crc_mode_appends_and_checks_the_crc():
    frame = Frame(Command.SET_TARGET, 0, (6000,))
    data = encode(frame, crc=True)
    assert data == bytes([0x84, 0x00, 0x70, 0x2E, crc7(bytes([0x84, 0x00, 0x70, 0x2E]))])
    parser = FrameParser(crc=True)
    assert parser.feed(data) == [frame]
    assert parser.feed(data[:-1] + bytes([(data[-1] + 1) & 0x7F])) == []
    assert parser.crc_errors == 1


def test_other_device_numbers_are_ignored():
    assert FrameParser(device_number=12).feed(bytes([0xAA, 0x0D, 0x04, 0x00, 0x70, 0x2E])) == []


@given(st.binary(max_size=400), st.integers(1, 7))
def test_random_bytes_never_crash_the_parser(data, chunk):
    device = MockMaestro()
    for start in range(0, len(data), chunk):
        device.feed(data[start:start + chunk], now=start * 1e-4)


@given(st.lists(st.integers(0, 0x3FFF), min_size=1, max_size=8), st.integers(1, 5))
def test_any_chunking_gives_the_same_frames(targets, chunk):
    data = encode(set_multiple_targets(0, targets))
    parser = FrameParser()
    frames = [f for i in range(0, len(data), chunk) for f in parser.feed(data[i:i + chunk])]
    assert frames == [Frame(Command.SET_MULTIPLE_TARGETS, 0, tuple(targets))]


def test_garbage_sets_the_protocol_error_bit_and_get_errors_clears_it():
    device = MockMaestro()
    device.feed(bytes([0x05, 0x84, 0x00]), now=0.0)     # stray data byte, then a cut frame
    device.feed(bytes([0x84, 0x01, 0x70, 0x2E]), now=0.0)
    replies = device.feed(encode(Frame(Command.GET_ERRORS)), now=0.0)
    bits = int.from_bytes(replies[0][1], 'little')
    assert error_names(bits) == ['SERIAL_PROTOCOL']
    assert device.channels[1].target == 6000
    assert device.feed(encode(Frame(Command.GET_ERRORS)), now=0.0)[0][1] == b'\x00\x00'


def test_speed_limit_ramps_the_reported_position():
    device = MockMaestro()
    device.feed(encode(Frame(Command.SET_TARGET, 0, (4000,))), now=0.0)
    device.feed(encode(Frame(Command.SET_SPEED, 0, (140,))), now=0.0)
    device.feed(encode(Frame(Command.SET_TARGET, 0, (5400,))), now=0.0)  # 1000 -> 1350 us
    device.step(0.05)
    assert device.positions()[0] == 4000 + 140 * 5
    device.step(0.10)   # the guide: this adjustment takes 100 ms
    assert device.positions()[0] == 5400
    reply = device.feed(encode(Frame(Command.GET_POSITION, 0)), now=0.10)[0][1]
    assert int.from_bytes(reply, 'little') == 5400


def test_serial_timeout_sends_channels_home_and_sets_bit_5():
    device = MockMaestro(serial_timeout_s=0.5)
    device.channels[0].home = 4000
    device.feed(encode(Frame(Command.SET_TARGET, 0, (7000,))), now=0.0)
    device.step(0.6)
    assert device.channels[0].target == 4000
    assert device.errors & MaestroErrorBits.SERIAL_TIMEOUT


def test_frames_are_timestamped_on_receipt():
    device = MockMaestro()
    device.feed(encode(set_multiple_targets(0, [6000] * 4)), now=1.25)
    assert device.received[-1].stamp == 1.25
    assert device.received[-1].frame.values == (6000,) * 4


def test_calibration_maps_angles_to_pulses_both_directions():
    calibration = load_calibration('config/calibration.yaml')
    left, right = calibration.joints['left_spread_servo'], calibration.joints['right_spread_servo']
    assert left.to_target(0.0) == 4000 and left.to_target(1.5707963267948966) == 8000
    assert right.to_target(0.0) == 8000
    assert right.to_angle(right.to_target(0.7)) == pytest.approx(0.7, abs=1e-3)
    assert left.clamp(2.0) == (left.angle_max_rad, True)
    assert calibration.contiguous()


@pytest.mark.parametrize(('edit', 'message'), [
    (('channel: 1\n', 'channel: 0\n'),
     'left_swing: channel 0 is already used by left_spread_servo'),
    (('pulse_min_us: 1000.0', 'pulse_min_us: 2100.0'), 'pulse_min_us must be < pulse_max_us'),
    (('pulse_max_us: 2000.0', 'pulse_max_us: 2600.0'),
     'joints.left_spread_servo.pulse_max_us: 2600.0 is greater than the maximum of 2500'),
    (('angle_min_rad: -0.8', 'angle_min_rad: 0.9'), 'angle_min_rad must be < angle_max_rad'),
    (('angle_max_rad: 1.5707963267948966', 'angle_max_rad: 2.0'), 'within the servo travel'),
    (('direction: 1\n', 'direction: 2\n'), r'joints.left_spread_servo.direction: 2 is not one of'),
    (('speed: 0\n', 'speed: .nan\n'), 'joints.left_spread_servo.speed: must be a finite number'),
    (('speed: 0\n', 'speed: 99999\n'),
     'joints.left_spread_servo.speed: 99999 is greater than the maximum of 16383'),
    (('acceleration: 0\n', 'acceleration: 300\n'),
     'joints.left_spread_servo.acceleration: 300 is greater than the maximum of 255'),
    (('max_velocity_rad_s: 5.5', 'max_velocity_rad_s: 1.0e-12'),
     'joints.left_spread_servo.max_velocity_rad_s: 1e-12 is less than the minimum of 0.1'),
    (('channel: 0\n', 'channel: zero\n'),
     "joints.left_spread_servo.channel: 'zero' is not of type"),
    (('    speed: 0\n', '    sped: 0\n'), 'joints.left_spread'),
])
def test_bad_calibration_names_file_joint_and_field(tmp_path, edit, message):
    path = tmp_path / 'calibration.yaml'
    path.write_text(open('config/calibration.yaml').read().replace(*edit, 1))
    with pytest.raises(CalibrationError, match=message) as error:
        load_calibration(path)
    assert str(path) in str(error.value)


def test_a_calibration_from_before_the_joint_rename_says_what_to_rename(tmp_path):
    path = tmp_path / 'calibration.yaml'
    path.write_text(open('config/calibration.yaml').read().replace(
        'left_spread_servo:', 'left_spread:').replace('right_spread_servo:', 'right_spread:'))
    with pytest.raises(CalibrationError) as error:
        load_calibration(path)
    assert str(error.value).endswith(
        'rename left_spread to left_spread_servo, right_spread to right_spread_servo (joints '
        'were renamed in 0.2.0)')
