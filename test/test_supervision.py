"""bringup as a supervisor: bad arguments said at once, stalls noticed, no orphan on SIGKILL.

In its own module so that no other bringup shares the ROS domain while these run.
"""

import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import time

import pytest
from ros_helpers import executable, NodeProcess, run_main, spin_until
from stop_rounds import stop_round, TrafficWatch
from swimmer import Swimmer

from flipper_control.tools.bringup import main as bringup_main
from flipper_interfaces_msgs.msg import GaitParams

pytestmark = [pytest.mark.system, pytest.mark.timeout(120)]

HELD = GaitParams(mode=GaitParams.MODE_HOLD, left_spread=2.0, right_spread=2.0,
                  swing_amplitude=0.3)


def _bringup(tmp_path: Path, *args: str, record: bool = False) -> NodeProcess:
    return NodeProcess([shutil.which('bringup'), '--runs-dir', str(tmp_path),
                        *([] if record else ['--no-record']), *args])


def _children(pid: int) -> dict[int, str]:
    """PID -> command line of every process whose parent is pid."""
    found = {}
    for entry in Path('/proc').iterdir():
        try:
            stat = (entry / 'stat').read_text()
            if entry.name.isdigit() and int(stat.rsplit(')', 1)[1].split()[1]) == pid:
                found[int(entry.name)] = (entry / 'cmdline').read_text().replace('\0', ' ')
        except (OSError, ValueError, IndexError):
            continue
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


def _wait_exit(process: NodeProcess, ros_node, timeout: float) -> int:
    spin_until(ros_node, lambda: process.process.poll() is not None, timeout,
               f'bringup to exit; its output so far: {process.output()}')
    return process.process.returncode


def test_silence_counts_from_the_last_heartbeat_or_from_the_start_for_a_node_never_heard():
    from flipper_control.tools.liveness import silent_nodes
    heard = {'gait_phase': 100.0, 'estimator': 100.5}
    watched = ['gait_phase', 'estimator', 'servo_driver']
    assert silent_nodes(watched, heard, 90.0, 101.5, 1.0, 30.0) == [('gait_phase', 1.5)]
    assert silent_nodes(watched, heard, 90.0, 120.5, 1.0, 30.0) == [
        ('servo_driver', 30.5), ('gait_phase', 20.5), ('estimator', 20.0)]


def test_a_regular_file_as_hardware_is_refused_at_once(tmp_path):
    fake = tmp_path / 'ttyACM0'
    fake.write_text('')
    result = subprocess.run([shutil.which('bringup'), '--hardware', str(fake)],
                            capture_output=True, text=True, timeout=30)   # the executable
    assert result.returncode == 2
    assert result.stderr.strip() == (f'bringup: error: serial port {fake} is not a character '
                                     'device (a Maestro is /dev/ttyACM0 or /dev/serial/by-id/...)')


def test_a_users_file_or_directory_as_the_mock_link_is_refused_and_kept(tmp_path):
    mine = tmp_path / 'maestro'
    mine.write_text('keep me')
    result = run_main(bringup_main, '--link', str(mine))
    assert result.returncode == 2
    assert result.stderr.strip() == (f'bringup: error: mock link {mine} is an existing file, '
                                     'not a symlink the mock made: choose another path')
    assert mine.read_text() == 'keep me'
    folder = tmp_path / 'folder'
    folder.mkdir()
    result = run_main(bringup_main, '--link', str(folder))
    assert result.returncode == 2 and 'is an existing directory' in result.stderr
    assert folder.is_dir()


@pytest.mark.parametrize('argv, required', [
    ([], 'false'), (['--deadman'], 'true'), (['--hardware', '/dev/null'], 'true'),
    (['--hardware', '/dev/null', '--no-deadman'], 'false')])
def test_the_driver_waits_for_the_deadman_with_real_hardware_or_when_asked(argv, required,
                                                                           tmp_path):
    from flipper_control.tools.bringup import node_set

    driver = next(child for child in node_set(argv, tmp_path) if child.name == 'servo_driver')
    assert f'require_estop_lock:={required}' in driver.argv


@pytest.mark.parametrize('value', ['nan', '0', '-1'])
def test_a_stall_timeout_that_could_never_fire_is_refused(value):
    result = run_main(bringup_main, '--stall-timeout', value)
    assert result.returncode == 2 and '--stall-timeout must be a number of seconds > 0' in \
        result.stderr


def test_a_params_file_with_a_syntax_error_is_one_line(tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text('servo_driver:\n  ros__parameters:\n    baud: [9600\n')
    result = run_main(bringup_main, '--params-file', str(params))
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert f'params file {params}: not valid YAML (line 4)' in result.stderr


def test_a_device_the_driver_cannot_configure_is_said_on_bringups_output(ros_node, tmp_path):
    process = _bringup(tmp_path, '--no-foxglove', '--hardware', '/dev/null')
    try:
        spin_until(ros_node, lambda: 'bringup: servo_driver: cannot configure: cannot open '
                   'serial port /dev/null' in process.output(), 20.0, 'the reason on stderr')
    finally:
        assert process.stop() == 0, process.output()


def test_a_parameter_of_the_wrong_type_names_node_and_parameter(ros_node, tmp_path):
    source = Path(__file__).resolve().parents[1] / 'config' / 'flipper_params.yaml'
    params = tmp_path / 'params.yaml'
    params.write_text(source.read_text().replace('command_timeout_s: 0.25',
                                                 'command_timeout_s: 1'))
    process = _bringup(tmp_path, '--no-foxglove', '--params-file', str(params), '--link',
                       str(tmp_path / 'm'))
    try:
        assert _wait_exit(process, ros_node, 30.0) == 1
    finally:
        process.stop()
    assert (f"servo_driver exited with 2: error: bad parameter (from -p or {params}): Trying "
            "to set parameter 'command_timeout_s' to '1' of type 'INTEGER', expecting type "
            "'DOUBLE'" in process.output()), process.output()
    assert 'Traceback' not in process.output()


def test_a_dead_recorder_is_said_and_a_stalled_node_stops_the_set(ros_node, tmp_path):
    process = _bringup(tmp_path, '--no-foxglove', '--link', str(tmp_path / 'maestro'),
                       record=True)
    try:
        swimmer = Swimmer(ros_node).ready()
        # bringup may match gait_phase's topics later than this test's node did.
        spin_until(ros_node, lambda: 'bringup: all nodes up' in process.output(), 30.0,
                   'bringup to hear every node')
        children = _children(process.process.pid)
        # The recorder shares a container with the estimator: neither is worth a swim.
        consumers = next(pid for pid, line in children.items()
                         if 'flipper_control.tools.container estimator recorder' in line)
        os.kill(consumers, signal.SIGSTOP)   # a hung estimator is said, not a failure either
        spin_until(ros_node, lambda: 'bringup: estimator stalled: nothing on its status on '
                   '/diagnostics for 1.' in process.output(), 10.0,
                   'bringup saying the estimator stalled')
        assert 'the robot runs on without it' in process.output()
        assert process.process.poll() is None
        os.kill(consumers, signal.SIGKILL)
        spin_until(ros_node, lambda: 'bringup: flipper_container (estimator, recorder) exited '
                   'with -9' in process.output(), 10.0, 'bringup saying the container died')
        assert 'the robot runs on without it' in process.output()
        seen = len(swimmer.states)
        spin_until(ros_node, lambda: len(swimmer.states) > seen + 5, 10.0, 'the set running on')
        assert process.process.poll() is None
        gait = next(pid for pid, line in children.items()
                    if 'flipper_control.nodes.gait_phase' in line)
        os.kill(gait, signal.SIGSTOP)   # alive, but not working: what a hung callback looks like
        stalled = time.monotonic()
        code = _wait_exit(process, ros_node, 15.0)
        noticed = time.monotonic() - stalled
    finally:
        process.stop()
    assert code == 1
    assert 'bringup: gait_phase stalled: nothing on flipper/gait_state for 1.' \
        in process.output(), process.output()
    assert noticed < 4.0   # 1 s to notice, then the ordered stop (the stopped node is killed)


def test_sigkill_of_bringup_stops_every_node_and_the_driver_parks(ros_node, tmp_path):
    link = tmp_path / 'maestro'
    mock = NodeProcess([executable('mock_hardware'), '--ros-args', '-p', f'link_path:={link}'])
    spin_until(ros_node, link.exists, 20.0, 'the mock pty')
    process = _bringup(tmp_path, '--foxglove-port', '0', '--hardware', str(link),
                       '--no-deadman')   # the mock as hardware: no deadman in this test
    try:
        swimmer = Swimmer(ros_node).ready()
        assert swimmer.call(HELD).success
        spin_until(ros_node, lambda: swimmer.mock and abs(
            swimmer.mock[-1][1]['left_spread_servo'] - 1.0) < 0.02, 10.0, 'the held pose')
        children = _children(process.process.pid)
        assert len(children) == 5, children   # driver, gait, estimator, state_publisher, foxglove
        process.process.kill()
        spin_until(ros_node, lambda: not any(_alive(pid) for pid in children), 10.0,
                   'every child of the killed bringup to exit')
        spin_until(ros_node, lambda: math.isnan(swimmer.mock[-1][1]['left_spread_servo']), 5.0,
                   'pulses off at the mock')
    finally:
        process.stop()
        mock.stop()
    powered = [p for _, p in swimmer.mock if not math.isnan(p['left_spread_servo'])]
    assert all(abs(powered[-1][name]) < 0.02 for name in powered[-1]), f'not parked: {powered[-1]}'


def test_every_node_exits_0_on_sigterm_or_sighup_while_messages_flow(ros_node, tmp_path):
    # One round, the nodes taking SIGTERM and SIGHUP (a closed terminal) in turn; SIGINT:
    # test_bringup_sigint (bringup sends it to every node). bench/stop_rounds.py gives every
    # node each signal, 20 rounds (docs/benchmarks.md).
    failures, _ = stop_round(TrafficWatch(ros_node), tmp_path, 0, (signal.SIGTERM, signal.SIGHUP))
    assert not failures, '\n'.join(failures)


def test_composed_the_robot_side_is_one_process_that_swims_and_parks_on_sigint(ros_node,
                                                                               tmp_path):
    process = _bringup(tmp_path, '--compose', '--no-foxglove', '--link',
                       str(tmp_path / 'maestro'))
    try:
        swimmer = Swimmer(ros_node).ready()
        commands = _children(process.process.pid).values()
        assert sum('flipper_control.tools.container servo_driver gait_phase estimator' in c
                   for c in commands) == 1, commands
        assert not any('flipper_control.nodes.servo_driver' in c for c in commands)
        assert swimmer.call(HELD).success
        spin_until(ros_node, lambda: swimmer.mock and abs(
            swimmer.mock[-1][1]['left_spread_servo'] - 1.0) < 0.02, 10.0, 'the held pose')
        process.process.send_signal(signal.SIGINT)
        code = _wait_exit(process, ros_node, 20.0)
    finally:
        process.stop()
    assert code == 0, process.output()
    powered = [p for _, p in swimmer.mock if not math.isnan(p['left_spread_servo'])]
    assert all(abs(powered[-1][name]) < 0.02 for name in powered[-1]), f'not parked: {powered[-1]}'


@pytest.mark.parametrize('argv, said', [
    (['no_such_node'], "invalid choice: 'no_such_node'"),
    (['gait_phase', 'gait_phase'], 'a node is named twice'),
    ([], 'the following arguments are required: NODE')])
def test_flipper_container_refuses_bad_node_lists_with_one_line(argv, said):
    result = subprocess.run([shutil.which('flipper_container'), *argv], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2
    assert said in result.stderr.strip().splitlines()[-1]
