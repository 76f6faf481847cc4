"""flipper_calibrate driven through a pseudo-terminal (keys in, screen out) against the mock."""

import os
from pathlib import Path
import select
import shutil
import signal
import subprocess
import time

import pytest
from ros_helpers import mock_on_pty, wait_for

from flipper_control.hardware.calibration import load_calibration
from flipper_control.hardware.mock_device import MockMaestro
from flipper_control.hardware.protocol import Command

pytestmark = [pytest.mark.pty, pytest.mark.timeout(120)]

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def device(tmp_path):
    maestro = MockMaestro()
    with mock_on_pty(tmp_path, maestro) as link:
        yield maestro, link


class Terminal:
    """flipper_calibrate on the slave side of a pty; this test types and reads the screen."""

    def __init__(self, *args: str) -> None:
        self.master, slave = os.openpty()
        self.process = subprocess.Popen([shutil.which('flipper_calibrate'), *args], stdin=slave,
                                        stdout=slave, stderr=slave, close_fds=True)
        os.close(slave)
        self.screen = ''

    def expect(self, text: str, timeout: float = 10.0) -> str:
        deadline = time.monotonic() + timeout
        while text not in self.screen:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f'{text!r} not on screen; last: {self.screen[-800:]!r}')
            ready, _, _ = select.select([self.master], [], [], remaining)
            if ready:
                try:
                    self.screen += os.read(self.master, 65536).decode(errors='replace')
                except OSError:   # the tool exited and closed the pty
                    continue
        return self.screen

    def send(self, text: str, expect: str) -> None:
        """Type text at once (a prompt's answer) and wait for expect on the screen."""
        self.screen = ''
        os.write(self.master, text.encode())
        self.expect(expect)

    def type(self, keys: str, expect: str | None = None) -> None:
        for key in keys:
            self.screen = ''
            os.write(self.master, key.encode())
            self.expect('status: ')   # one redraw per key
        if expect:
            self.expect(expect)

    def close(self) -> int:
        if self.process.poll() is None:
            os.write(self.master, b'q')
        code = self.process.wait(10)
        os.close(self.master)
        return code


def _targets(device: MockMaestro, channel: int) -> list[int]:
    """Every target the mock received for a channel, in order (quarter-us)."""
    found = []
    for received in list(device.received):
        frame = received.frame
        if frame.command == Command.SET_MULTIPLE_TARGETS:
            if frame.channel <= channel < frame.channel + len(frame.values):
                found.append(frame.values[channel - frame.channel])
        elif frame.command == Command.SET_TARGET and frame.channel == channel:
            found.append(frame.values[0])
    return found


def _calibrate_left_spread(terminal: Terminal, spreads_deg: tuple[str, str, str]) -> None:
    """Mark closed at 1000 us and open at 2000 us, measuring the spread at 1000/1500/2000."""
    terminal.expect('status: ')
    terminal.type('c', 'marked 1000.0 us')
    terminal.send('m', 'Enter: ')
    terminal.send(spreads_deg[0] + '\r', 'status: measured')
    terminal.type('wwwwwwwwww')                      # the window: 900-1100 -> 500-2100 us
    terminal.type('KKKKK', 'pulse 1500.0 us')
    terminal.send('m', 'Enter: ')
    terminal.send(spreads_deg[1] + '\r', 'status: measured')
    terminal.type('KKKKK', 'pulse 2000.0 us')
    terminal.type('o', 'marked 2000.0 us')
    terminal.send('m', 'Enter: ')
    terminal.send(spreads_deg[2] + '\r', 'status: measured')


def test_a_calibration_is_marked_fitted_saved_and_checked_on_the_mock(device, tmp_path):
    output = tmp_path / 'calibration.yaml'
    shutil.copy(ROOT / 'config' / 'calibration.yaml', output)
    terminal = Terminal('--port', str(device[1]), '--calibration', str(output))
    try:
        _calibrate_left_spread(terminal, ('0', '90', '180'))
        terminal.type('f', 'fit: residual max')
        assert 'check the gear train' not in terminal.screen
        terminal.type('s', f'saved {output}')
    finally:
        assert terminal.close() == 0
    assert output.with_name('calibration.yaml.bak').exists()
    left = load_calibration(output).joints['left_spread_servo']      # loads and validates
    assert left.pulse_min_us == pytest.approx(1000, abs=25)
    assert left.pulse_max_us == pytest.approx(2000, abs=25) and left.direction == 1
    assert 4000 in _targets(device[0], 0) and 8000 in _targets(device[0], 0)   # the marks
    device[0].received.clear()
    check = subprocess.run([shutil.which('flipper_calibrate'), '--port', str(device[1]),
                            '--calibration', str(output), '--check', '--check-steps', '2',
                            '--check-hold-s', '0.2'], capture_output=True, text=True,
                           timeout=60)
    assert check.returncode == 0, check.stderr
    assert 'left_spread_servo: 4 points over 0.0..90.0 deg' in check.stdout
    swept = _targets(device[0], 0)   # the check drove the mock to both calibrated ends
    assert left.to_target(0.0) in swept and left.to_target(left.angle_max_rad) in swept


def test_a_bad_measured_angle_shows_in_the_fit_residual(device, tmp_path):
    output = tmp_path / 'calibration.yaml'
    terminal = Terminal('--port', str(device[1]), '--output', str(output))
    try:
        _calibrate_left_spread(terminal, ('0', '90', '120'))   # the open flipper "measured" 120
        terminal.type('f', 'check the gear train')
    finally:
        assert terminal.close() == 0


def test_the_estop_key_stops_pulses_at_once(device, tmp_path):
    terminal = Terminal('--port', str(device[1]), '--output', str(tmp_path / 'c.yaml'))
    try:
        terminal.expect('status: ')
        terminal.type('K', 'pulse 1100.0 us')
        wait_for(lambda: device[0].channels[0].target == 4400, 5.0, 'the jog at the mock')
        terminal.type(' ', 'E-STOP')
        wait_for(lambda: not any(channel.target for channel in device[0].channels[:4]), 0.5,
                 'pulses off after the e-stop key')
        terminal.type('j', 'E-STOP latched: r resets it')   # no jog while latched
        assert device[0].channels[0].target == 0
        terminal.type('r', 'e-stop reset: holding 1100.0 us again')
        terminal.type('j')   # -10 us
        wait_for(lambda: device[0].channels[0].target == 4360, 5.0, 'a jog after the reset')
    finally:
        assert terminal.close() == 0


def test_a_failed_save_keeps_the_marks_and_saves_to_another_path(device, tmp_path):
    folder, other = tmp_path / 'usb-stick', tmp_path / 'other.yaml'
    folder.mkdir()
    terminal = Terminal('--port', str(device[1]), '--output', str(folder / 'c.yaml'))
    try:
        terminal.expect('status: ')
        terminal.type('c', 'marked 1000.0 us')
        terminal.type('wwwwwwwwwwKKKKKKKKKK', 'pulse 2000.0 us')
        terminal.type('o', 'marked 2000.0 us')
        folder.rmdir()   # the stick was pulled
        terminal.type('s', 'the marks are kept: s retries, a saves to another path')
        assert 'not saved: cannot write' in terminal.screen
        terminal.send('a', 'Enter: ')
        terminal.send(f'{other}\r', f'saved {other}')
    finally:
        assert terminal.close() == 0
    left = load_calibration(other).joints['left_spread_servo']
    assert (left.pulse_min_us, left.pulse_max_us) == (1000.0, 2000.0)


@pytest.mark.parametrize('args, error', [
    (['--output', '{tmp}'], '{tmp} is a directory: name a file'),
    (['--output', '{tmp}/no/such.yaml'], 'folder {tmp}/no does not exist'),
    (['--baud', '-1'], 'argument --baud: -1 is outside 9600..200000 baud'),
    (['--check', '--check-steps', '0'], 'argument --check-steps: 0 is outside 2..1000'),
], ids=['output_a_folder', 'output_folder_missing', 'baud', 'check_steps'])
def test_bad_arguments_are_one_line_and_exit_2_before_any_pulse(tmp_path, args, error):
    from ros_helpers import run_main

    from flipper_control.tools.calibrate import main

    result = run_main(main, '--port', str(tmp_path / 'none'),
                      *(arg.format(tmp=tmp_path) for arg in args))
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1] == 'flipper_calibrate: error: ' + error.format(
        tmp=tmp_path)


def test_a_closed_stdin_is_one_line_and_exit_2(tmp_path):
    result = subprocess.run([shutil.which('flipper_calibrate'), '--port', str(tmp_path / 'x')],
                            stdin=subprocess.DEVNULL, capture_output=True, text=True,
                            timeout=30, preexec_fn=lambda: os.close(0))
    assert result.returncode == 2
    assert result.stderr.strip() == ('flipper_calibrate: error: stdin is closed: the session '
                                     'reads keys from a terminal (--check needs none)')


def test_an_invalid_calibration_is_not_written_over_the_old_file(tmp_path):
    from dataclasses import replace

    from flipper_control.hardware.calibration import Calibration
    from flipper_control.hardware.errors import CalibrationError
    from flipper_control.tools.calibrate import write_calibration

    path = tmp_path / 'calibration.yaml'
    shutil.copy(ROOT / 'config' / 'calibration.yaml', path)
    before = path.read_text()
    good = load_calibration(path)
    bad = Calibration({**good.joints, 'left_swing': replace(good.joints['left_swing'],
                                                            pulse_min_us=-5.0)})
    with pytest.raises(CalibrationError):
        write_calibration(path, bad)
    assert path.read_text() == before and sorted(p.name for p in tmp_path.iterdir()) == [
        'calibration.yaml']


@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGHUP])
def test_a_kill_or_a_closed_terminal_stops_pulses_before_the_exit(device, tmp_path, signum):
    terminal = Terminal('--port', str(device[1]), '--output', str(tmp_path / 'c.yaml'))
    try:
        terminal.expect('status: ')
        terminal.type('K', 'pulse 1100.0 us')
        wait_for(lambda: device[0].channels[0].target == 4400, 5.0, 'the jog at the mock')
        terminal.screen = ''
        terminal.process.send_signal(signum)
        terminal.expect('flipper_calibrate: pulses off, port closed')
        assert not any(channel.target for channel in device[0].channels[:4])
    finally:
        assert terminal.close() == 0


def test_a_swing_joint_is_calibrated_from_its_neutral_end_and_end_angle():
    import math

    from flipper_control.model.geometry import load_geometry
    from flipper_control.tools.calibrate import joint_from_marks, Marks
    joint = load_calibration(ROOT / 'config' / 'calibration.yaml').joints['left_swing']
    marks = Marks(low=1500.0, high=1800.0, measured=[(1800.0, math.radians(30))])
    calibrated, note = joint_from_marks(joint, marks, load_geometry())
    per_rad = 300.0 / math.radians(30)
    assert calibrated.pulse_min_us == pytest.approx(1500 + joint.angle_min_rad * per_rad, abs=0.1)
    assert calibrated.pulse_max_us == pytest.approx(1500 + joint.angle_max_rad * per_rad, abs=0.1)
    assert calibrated.to_target(0.0) == 6000 and calibrated.direction == 1   # neutral: 1500 us
    assert 'neutral and end' in note
