"""flipper_doctor against the mock Maestro on a pty, and against what goes wrong on day one."""

import os
from pathlib import Path
import shutil
import subprocess

import pytest
from ros_helpers import mock_on_pty

from flipper_control.hardware.mock_device import MockMaestro

pytestmark = [pytest.mark.pty, pytest.mark.beside]

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def device(tmp_path):
    """Serve a 6-channel mock Maestro on a pty; yield (device, link path)."""
    maestro = MockMaestro(channel_count=6)
    with mock_on_pty(tmp_path, maestro) as link:
        yield maestro, link


def _doctor(*args: str) -> subprocess.CompletedProcess:
    result = subprocess.run([shutil.which('flipper_doctor'), '--timeout', '0.3', *args],
                            capture_output=True, text=True, timeout=60)
    assert 'Traceback' not in result.stdout + result.stderr
    return result


def test_every_check_passes_against_the_mock(device):
    result = _doctor('--port', str(device[1]))
    assert result.returncode == 0, result.stdout
    assert result.stdout.splitlines()[-1] == 'flipper_doctor: all checks passed'
    for name in ('port', 'permission', 'answers', 'error register', 'channels', 'calibration',
                 'ros discovery'):
        assert f'ok   {name}: ' in result.stdout
    assert 'note maestro serial timeout: not readable over the serial port' in result.stdout
    if os.geteuid() == 0:   # root has CAP_SYS_NICE
        assert 'ok   realtime scheduling: SCHED_FIFO 50 permitted' in result.stdout


def test_realtime_scheduling_that_will_be_refused_is_a_note_with_the_fix(device):
    # setpriv takes CAP_SYS_NICE out of the bounding set (an rtprio limit of 0 stays).
    result = subprocess.run(['setpriv', '--bounding-set=-sys_nice', '--inh-caps=-sys_nice',
                             shutil.which('flipper_doctor'), '--timeout', '0.3', '--port',
                             str(device[1])], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout   # a note: the driver runs without it
    line = next(line for line in result.stdout.splitlines() if 'realtime scheduling' in line)
    assert line.startswith('note realtime scheduling: realtime_priority 50 will be refused '
                           '(no CAP_SYS_NICE and an rtprio limit of 0)'), line
    assert 'limits.conf' in line


def _regular_file(path: Path) -> Path:
    path.write_text('')
    return path


@pytest.mark.parametrize(('make', 'expected'), [
    (lambda tmp: tmp / 'nothing', 'No such file or directory'),
    (lambda tmp: _regular_file(tmp / 'ttyACM0'), 'is a regular file'),
    (lambda tmp: tmp, 'is a directory'),
], ids=['missing', 'regular_file', 'directory'])
def test_a_wrong_port_fails_its_line_with_the_fix(tmp_path, make, expected):
    port = make(tmp_path)
    result = _doctor('--port', str(port))
    assert result.returncode == 1
    line = next(line for line in result.stdout.splitlines() if line.startswith('FAIL port'))
    assert expected in line
    assert '      fix: ' in result.stdout
    assert 'failed: port' in result.stdout


def test_a_device_that_never_answers_points_at_the_serial_mode(device):
    device[0].faults.silent = True
    result = _doctor('--port', str(device[1]))
    assert result.returncode == 1
    assert 'FAIL answers: ' in result.stdout and 'USB Dual Port' in result.stdout


def test_a_calibration_beyond_the_devices_channels_is_named(device, tmp_path):
    calibration = tmp_path / 'calibration.yaml'
    calibration.write_text((ROOT / 'config' / 'calibration.yaml').read_text().replace(
        'channel: 3', 'channel: 11'))
    result = _doctor('--port', str(device[1]), '--calibration', str(calibration))
    assert result.returncode == 1
    assert 'FAIL channels: channel 11 of the calibration is beyond the device' in result.stdout
    assert 'Micro Maestro has 6 channels' in result.stdout


def test_a_bad_calibration_fails_with_the_field(device, tmp_path):
    calibration = tmp_path / 'calibration.yaml'
    calibration.write_text('joints: {}\n')
    result = _doctor('--port', str(device[1]), '--calibration', str(calibration))
    assert result.returncode == 1
    assert (f"FAIL calibration: {calibration}: joints: 'left_spread_servo' is a required"
            in result.stdout)


@pytest.mark.parametrize('args, error', [
    (['--timeout', '-1'], 'argument --timeout: -1 is outside 0.001..60 s'),
    (['--timeout', 'nan'], 'argument --timeout: nan is outside 0.001..60 s'),
    (['--baud', '-5'], 'argument --baud: -5 is outside 9600..200000 baud'),
], ids=['negative_timeout', 'nan_timeout', 'negative_baud'])
def test_bad_arguments_are_one_line_and_exit_2(args, error):
    from ros_helpers import run_main

    from flipper_control.tools.doctor import main

    result = run_main(main, *args)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1] == f'flipper_doctor: error: {error}'
