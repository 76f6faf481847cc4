"""flipper_doctor: check a robot's set-up before its first run, a line per check.

Each failing line comes with its fix. Checks: the Maestro's command port found, a
character device we may open, the device answering Get Errors (serial mode, baud), its
error register, its channel count against the calibration, the Maestro's own serial
timeout, the calibration file, the ROS discovery settings, realtime scheduling for the
driver and the gait. Plain Python, no ROS graph: it
runs before bringup, and over SSH.
"""

import argparse
from collections.abc import Iterator
from dataclasses import dataclass
import glob
import os
from pathlib import Path
import stat
import sys

from flipper_control.hardware.calibration import Calibration, load_calibration
from flipper_control.hardware.errors import CalibrationError, MaestroError
from flipper_control.hardware.protocol import (
    Command,
    decode_u16,
    encode,
    error_names,
    Frame,
    MaestroErrorBits,
    REPLY_LENGTH,
)
from flipper_control.hardware.realtime import realtime_refusal
from flipper_control.hardware.serial_link import SerialLink
from flipper_control.tools.arguments import baud_rate, number_in
from flipper_control.yaml_file import config_dir, read_yaml

# The Maestro's two USB serial ports: interface 00 takes commands, 02 is the TTL port.
BY_ID_PATTERN = '/dev/serial/by-id/usb-Pololu_Corporation_Pololu_*Servo_Controller*-if00'
UDEV_RULE = '99-pololu-maestro.rules'
SERIAL_MODE_FIX = ('in the Maestro Control Center, Serial Settings: mode "USB Dual Port" (or '
                   '"USB Chained"), then Apply; check baud, device_number and crc')


@dataclass
class Check:
    name: str
    ok: bool | None      # None: a note, neither pass nor fail
    detail: str
    fix: str = ''

    def line(self) -> str:
        mark = {True: 'ok  ', False: 'FAIL', None: 'note'}[self.ok]
        fix = f'\n      fix: {self.fix}' if self.ok is False and self.fix else ''
        return f'{mark} {self.name}: {self.detail}{fix}'


def find_ports() -> list[str]:
    return sorted(glob.glob(BY_ID_PATTERN))


def check_port(port: str | None) -> Iterator[Check]:
    """Check the port: found, a character device, ours to open."""
    if port is None:
        found = find_ports()
        if not found:
            yield Check('maestro found', False, f'no device matches {BY_ID_PATTERN}',
                        'plug the Maestro in (lsusb shows 1ffb:0089..008c), or pass --port')
            return
        port = found[0]
        yield Check('maestro found', True, f'{port} (the command port, interface 00; '
                    f'{len(found)} Maestro(s))')
    try:
        mode = os.stat(port).st_mode
    except OSError as error:
        yield Check('port', False, f'{port}: {error.strerror}',
                    'check the path; /dev/serial/by-id/ names survive replugging')
        return
    if not stat.S_ISCHR(mode):
        kind = 'a directory' if stat.S_ISDIR(mode) else 'a regular file'
        yield Check('port', False, f'{port} is {kind}, not a serial device',
                    'pass the Maestro command port, e.g. /dev/ttyACM0')
        return
    yield Check('port', True, f'{port} is a character device')
    if not os.access(port, os.R_OK | os.W_OK):
        yield Check('permission', False, f'no read/write access to {port}',
                    f'sudo cp {config_dir() / UDEV_RULE} /etc/udev/rules.d/ && sudo udevadm '
                    'control --reload && replug; or add yourself to the dialout group')
        return
    yield Check('permission', True, 'read and write')


def _ask(link: SerialLink, frames: list[Frame], reply_bytes: int) -> bytes:
    link.discard_input()
    link.write(b''.join(encode(frame) for frame in frames))
    return link.read_exactly(reply_bytes)


def check_device(port: str, baud: int, calibration: Calibration | None,
                 timeout_s: float) -> Iterator[Check]:
    """Check the device: it answers, its error register, channels, serial timeout."""
    link = SerialLink(port, baud, timeout_s=timeout_s)
    try:
        link.open()
        errors = decode_u16(_ask(link, [Frame(Command.GET_ERRORS, 0, ())],
                                 REPLY_LENGTH[Command.GET_ERRORS]))
    except MaestroError as error:
        yield Check('answers', False, str(error), SERIAL_MODE_FIX)
        link.close()
        return
    yield Check('answers', True, 'Get Errors answered')
    yield Check('error register', errors == 0, ', '.join(error_names(errors)) or 'no errors',
                'read the Maestro user\'s guide, "Errors"; a serial error often means a '
                'wrong baud or protocol')
    if calibration is not None:
        yield from _check_channels(link, calibration)
    timed_out = bool(errors & MaestroErrorBits.SERIAL_TIMEOUT)
    yield Check('maestro serial timeout', None,
                ('it fired since the last read (the host went quiet)' if timed_out else
                 'not readable over the serial port') + '; set it in the Maestro Control '
                "Center (Serial Settings, Timeout, e.g. 0.50 s) and servo_driver's "
                'maestro_serial_timeout_s to the same value (docs/hardware.md)')
    link.close()


def _check_channels(link: SerialLink, calibration: Calibration) -> Iterator[Check]:
    """Pulses off on the highest calibrated channel: beyond the device, a protocol error."""
    highest = max(calibration.channels)
    try:
        errors = decode_u16(_ask(link, [Frame(Command.SET_TARGET, highest, (0,)),
                                        Frame(Command.GET_ERRORS, 0, ())],
                                 REPLY_LENGTH[Command.GET_ERRORS]))
    except MaestroError as error:
        yield Check('channels', False, str(error), SERIAL_MODE_FIX)
        return
    if errors & MaestroErrorBits.SERIAL_PROTOCOL:
        yield Check('channels', False, f'channel {highest} of the calibration is beyond the '
                    'device', 'a Micro Maestro has 6 channels, the Minis 12, 18 or 24: '
                    'rewire, or change the channels in the calibration')
    else:
        yield Check('channels', True, f'channels {sorted(calibration.channels)} exist')


def check_calibration(path: str) -> tuple[Check, Calibration | None]:
    try:
        calibration = load_calibration(path)
    except CalibrationError as error:
        return Check('calibration', False, str(error), 'fix the field named (flipper_calibrate '
                     'writes a validated file)'), None
    return Check('calibration', True, f'{path} valid'), calibration


def check_ros_environment() -> Check:
    domain = os.environ.get('ROS_DOMAIN_ID')
    settings = ', '.join(f'{name}={os.environ.get(name, "(unset)")}' for name in (
        'ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'RMW_IMPLEMENTATION',
        'FASTDDS_BUILTIN_TRANSPORTS'))
    if domain is None:
        return Check('ros discovery', False, settings, 'export ROS_DOMAIN_ID=<a number of this '
                     'robot>: every robot on domain 0 sees every other one')
    return Check('ros discovery', True, settings)


def check_realtime(params_file: Path) -> Check:
    """Say whether servo_driver will get the SCHED_FIFO priority the params file asks for."""
    try:
        document = read_yaml(params_file, ValueError, 'the params file')
        priority = int(document['/**/servo_driver']['ros__parameters'].get('realtime_priority', 0))
    except (KeyError, TypeError, ValueError) as error:
        return Check('realtime scheduling', None, f'{params_file}: no servo_driver '
                     f'realtime_priority read ({error})')
    if not priority:
        return Check('realtime scheduling', None, f'off (realtime_priority 0 in {params_file})')
    refusal = realtime_refusal(priority)
    if refusal:
        return Check('realtime scheduling', None, (
            f'realtime_priority {priority} will be refused ({refusal}): the driver and the '
            'gait run with normal scheduling, and a busy host delays their commands; to grant '
            'it: an rtprio limit in /etc/security/limits.conf or CAP_SYS_NICE '
            '(docs/hardware.md)'))
    return Check('realtime scheduling', True, f'SCHED_FIFO {priority} permitted')


def run_checks(port: str | None, baud: int, calibration_file: str,
               timeout_s: float) -> list[Check]:
    calibration_check, calibration = check_calibration(calibration_file)
    checks = list(check_port(port))
    port = port or (find_ports() or [None])[0]
    if all(check.ok is not False for check in checks):
        checks += check_device(port, baud, calibration, timeout_s)
    return [*checks, calibration_check, check_ros_environment(),
            check_realtime(config_dir() / 'flipper_params.yaml')]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='flipper_doctor', description=__doc__.split('\n')[0])
    parser.add_argument('--port', help='the Maestro command port (default: found by id)')
    parser.add_argument('--baud', type=baud_rate, default=115200)
    parser.add_argument('--calibration', default=str(config_dir() / 'calibration.yaml'))
    parser.add_argument('--timeout', type=number_in(0.001, 60.0, 's'), default=0.5,
                        help='reply timeout (s)')
    args = parser.parse_args(argv)
    checks = run_checks(args.port, args.baud, args.calibration, args.timeout)
    for check in checks:
        print(check.line())
    failed = [check.name for check in checks if check.ok is False]
    print(f'flipper_doctor: {len(failed)} check(s) failed: {", ".join(failed)}' if failed
          else 'flipper_doctor: all checks passed')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
