"""Driver-core fixtures shared by the core and I/O tests: the calibration and a config."""

from pathlib import Path

from flipper_control.hardware.calibration import JOINTS, load_calibration
from flipper_control.hardware.driver_core import DriverConfig

CALIBRATION = load_calibration(Path(__file__).resolve().parents[1] / 'config' /
                               'calibration.yaml')
CONFIG = DriverConfig(command_timeout_s=0.25, estop_lock_timeout_s=0.5, park_s=0.5,
                      command_max_age_s=1.0, device_silent_s=0.5)


def safe_targets() -> tuple[int, ...]:
    return tuple(CALIBRATION.joints[n].to_target(CALIBRATION.joints[n].neutral_rad)
                 for n in JOINTS)
