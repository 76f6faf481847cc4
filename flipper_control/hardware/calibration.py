"""Per-joint servo calibration: joint angle (rad) <-> pulse (quarter-microseconds)."""

from dataclasses import dataclass, fields
from pathlib import Path

import yaml

from flipper_control.hardware.errors import CalibrationError
from flipper_control.model.kinematics import SERVO_TRAVEL_RAD
from flipper_control.yaml_file import read_yaml, safe_load

# Named after what they measure: the spread SERVO's shaft angle (0..pi/2, half the total
# spread of the fan) and the swing angle; the URDF and joint_states use the same names.
JOINTS = ('left_spread_servo', 'left_swing', 'right_spread_servo', 'right_swing')


@dataclass(frozen=True)
class JointCalibration:
    name: str
    channel: int
    pulse_min_us: float
    pulse_max_us: float
    angle_min_rad: float
    angle_max_rad: float
    neutral_rad: float
    direction: int
    speed: int
    acceleration: int
    max_velocity_rad_s: float

    def clamp(self, angle: float) -> tuple[float, bool]:
        """Limit an angle to the calibrated range; also say whether it was clamped."""
        limited = min(max(angle, self.angle_min_rad), self.angle_max_rad)
        return limited, limited != angle

    def to_target(self, angle: float) -> int:
        """Convert a joint angle inside the calibrated range to a quarter-us target."""
        fraction = (angle - self.angle_min_rad) / (self.angle_max_rad - self.angle_min_rad)
        if self.direction < 0:
            fraction = 1.0 - fraction
        pulse_us = self.pulse_min_us + fraction * (self.pulse_max_us - self.pulse_min_us)
        return round(pulse_us * 4)

    def to_angle(self, target: int) -> float:
        """Convert a quarter-us position to the joint angle (rad); inverse of to_target."""
        fraction = (target / 4 - self.pulse_min_us) / (self.pulse_max_us - self.pulse_min_us)
        if self.direction < 0:
            fraction = 1.0 - fraction
        return self.angle_min_rad + fraction * (self.angle_max_rad - self.angle_min_rad)


@dataclass(frozen=True)
class Calibration:
    joints: dict[str, JointCalibration]

    @property
    def channels(self) -> list[int]:
        return [self.joints[name].channel for name in JOINTS]

    def contiguous(self) -> bool:
        """Tell whether the channels are consecutive in JOINTS order (one 0x9F frame)."""
        channels = self.channels
        return channels == list(range(channels[0], channels[0] + len(channels)))


def _joint(path: Path, name: str, raw: dict) -> JointCalibration:
    """Build a joint from its schema-checked mapping and check the cross-field rules."""
    values = {field.name: field.type(raw[field.name]) for field in fields(JointCalibration)
              if field.name != 'name'}
    joint = JointCalibration(name=name, **values)
    _check_joint(f'{path}: joints.{name}', joint)
    return joint


def _check_joint(where: str, joint: JointCalibration) -> None:
    if joint.pulse_min_us >= joint.pulse_max_us:
        raise CalibrationError(f'{where}: pulse_min_us must be < pulse_max_us')
    if joint.angle_min_rad >= joint.angle_max_rad:
        raise CalibrationError(f'{where}: angle_min_rad must be < angle_max_rad')
    if not joint.angle_min_rad <= joint.neutral_rad <= joint.angle_max_rad:
        raise CalibrationError(f'{where}: neutral_rad must lie within the angle range')
    low, high = SERVO_TRAVEL_RAD
    if 'spread' in joint.name and not (low <= joint.angle_min_rad
                                       and joint.angle_max_rad <= high + 1e-9):
        raise CalibrationError(f'{where}: spread servo angles must lie within the servo travel '
                               f'[{low:g}, {high:.4g}] rad (0..90 deg)')


# Joint keys of calibration files before 0.2.0 -> their names now (CHANGELOG.rst).
RENAMED_JOINTS = {'left_spread': 'left_spread_servo', 'right_spread': 'right_spread_servo'}


def _rename_hint(path: Path) -> str:
    """Say which old joint keys a file has, so an upgrade error says what to rename."""
    try:
        joints = (safe_load(path.read_text()) or {}).get('joints') or {}
        old = [name for name in RENAMED_JOINTS if name in joints]
    except (OSError, ValueError, yaml.YAMLError, AttributeError):   # ValueError: not UTF-8
        return ''
    return ('; rename ' + ', '.join(f'{name} to {RENAMED_JOINTS[name]}' for name in old)
            + ' (joints were renamed in 0.2.0)') if old else ''


def load_calibration(path: str | Path) -> Calibration:
    """Load and validate a calibration file; errors name the file, the joint and the field."""
    path = Path(path)
    try:
        raw = read_yaml(path, CalibrationError, 'calibration', schema='calibration')
    except CalibrationError as error:
        raise CalibrationError(f'{error}{_rename_hint(path)}') from None
    joints_raw = raw['joints']
    joints = {name: _joint(path, name, joints_raw[name]) for name in JOINTS}
    seen: dict[int, str] = {}
    for joint in joints.values():
        if joint.channel in seen:
            raise CalibrationError(f'{path}: joint {joint.name}: channel {joint.channel} is '
                                   f'already used by {seen[joint.channel]}')
        seen[joint.channel] = joint.name
    return Calibration(joints)
