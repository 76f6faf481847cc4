"""A robot and an operator station on two hosts: two network namespaces and a veth pair.

Discovery is set as docs/deployment.md tells users for a pool's Wi-Fi: automatic discovery
on each host only (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and the other host named in
ROS_STATIC_PEERS, so nothing relies on multicast. The operator's deadman (flipperctl deadman)
holds estop_lock released; cutting the link must stop the robot within the lock's timeout,
and the robot must stay stopped when the link returns, until reset-estop.
"""

from dataclasses import dataclass
import json
import os
import shutil
import subprocess
import sys
import time

import pytest
from ros_helpers import NodeProcess, PEERS

pytestmark = [pytest.mark.system, pytest.mark.timeout(180)]

ESTOP_LOCK_TIMEOUT_S = 0.5   # config/flipper_params.yaml
CUT_TO_STOP_LIMIT_S = ESTOP_LOCK_TIMEOUT_S + 0.5   # + the driver's check and the mock's 50 Hz
STAYS_STOPPED_S = 1.0   # after the deadman is heard again: still no pulses


@dataclass
class Host:
    namespace: str
    device: str
    address: str
    env: dict

    def command(self, *argv: str) -> list[str]:
        return ['ip', 'netns', 'exec', self.namespace, *argv]


def _ip(*argv: str) -> None:
    subprocess.run(['ip', *argv], check=True, capture_output=True, text=True, timeout=10)


def _remove(namespaces: list[str]) -> None:
    for namespace in namespaces:
        pids = subprocess.run(['ip', 'netns', 'pids', namespace], capture_output=True,
                              text=True, timeout=10).stdout.split()
        for pid in pids:
            subprocess.run(['kill', '-9', pid], capture_output=True, timeout=10)
        subprocess.run(['ip', 'netns', 'del', namespace], capture_output=True, timeout=10)


@pytest.fixture
def hosts():
    tag = os.getpid() % 100000
    robot_ns, operator_ns = f'flipper_robot_{tag}', f'flipper_op_{tag}'
    subnet = f'10.231.{tag % 250}'
    robot_dev, operator_dev = f'flr{tag}', f'flo{tag}'
    try:
        _ip('netns', 'add', robot_ns)
        _ip('netns', 'add', operator_ns)
        _ip('link', 'add', robot_dev, 'type', 'veth', 'peer', 'name', operator_dev)
        for namespace, device, host in ((robot_ns, robot_dev, 1), (operator_ns, operator_dev, 2)):
            _ip('link', 'set', device, 'netns', namespace)
            _ip('-n', namespace, 'addr', 'add', f'{subnet}.{host}/30', 'dev', device)
            _ip('-n', namespace, 'link', 'set', 'lo', 'up')
            _ip('-n', namespace, 'link', 'set', device, 'up')
    except (OSError, subprocess.CalledProcessError) as error:
        _remove([robot_ns, operator_ns])
        detail = getattr(error, 'stderr', '') or error
        pytest.skip(f'cannot create network namespaces here ({str(detail).strip()}); '
                    'this test needs root and `ip netns`')
    discovery = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    robot = Host(robot_ns, robot_dev, f'{subnet}.1',
                 {**discovery, 'ROS_STATIC_PEERS': f'{subnet}.2'})
    operator = Host(operator_ns, operator_dev, f'{subnet}.2',
                    {**discovery, 'ROS_STATIC_PEERS': f'{subnet}.1'})
    yield robot, operator
    _remove([robot_ns, operator_ns])


class Events:
    """The robot observer's JSON lines, read as they come."""

    def __init__(self, process: NodeProcess) -> None:
        self.process = process

    def all(self) -> list[dict]:
        return [json.loads(line) for line in self.process.output().splitlines()
                if line.startswith('{')]

    def wait(self, match, timeout: float, what: str) -> dict:
        """Return the first event that match() accepts, waiting up to timeout (polled)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = next((e for e in self.all() if match(e)), None)
            if found is not None:
                return found
            if self.process.process.poll() is not None:
                break
            time.sleep(0.05)   # polls a file another process writes; not a fixed wait
        raise TimeoutError(f'no {what} within {timeout:g} s; observer: {self.process.output()}')


def _flipperctl(host: Host, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(host.command(shutil.which('flipperctl'), '--timeout', '15', *args),
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, **host.env})


def test_link_cut_stops_the_robot_and_it_stays_stopped_until_reset(hosts, tmp_path):
    robot, operator = hosts
    bringup = NodeProcess(robot.command(shutil.which('bringup'), '--no-record', '--no-foxglove',
                                        '--runs-dir',
                                        str(tmp_path), '--link', str(tmp_path / 'maestro')),
                          env=robot.env)
    observer = NodeProcess(robot.command(sys.executable, str(PEERS / 'robot_observer.py'),
                                         '0.3'), env=robot.env)
    deadman = NodeProcess(operator.command(shutil.which('flipperctl'), 'deadman'),
                          env=operator.env)
    events = Events(observer)
    try:
        events.wait(lambda e: e['event'] == 'lock', 60.0, "the operator's deadman on the robot")
        events.wait(lambda e: e['event'] == 'pulses' and e['on'], 60.0, 'pulses on the mock')
        # The driver must have heard the deadman itself (the observer may have heard it first).
        events.wait(lambda e: e['event'] == 'driver' and e['estop_lock'] == 'released', 30.0,
                    'the driver to hear the deadman (diagnostics estop_lock=released)')
        status = _flipperctl(operator, 'status')
        assert status.returncode == 0, status.stderr   # the operator sees the robot's topics

        cut = time.time()
        _ip('-n', robot.namespace, 'link', 'set', robot.device, 'down')
        stopped = events.wait(lambda e: e['event'] == 'pulses' and not e['on'] and e['t'] > cut,
                              10.0, 'pulses off after the link cut')
        events.wait(lambda e: e['event'] == 'driver' and e['estop'] == 'True' and e['t'] > cut,
                    10.0, 'the e-stop in the diagnostics')
        restored = time.time()
        _ip('-n', robot.namespace, 'link', 'set', robot.device, 'up')
        heard = events.wait(lambda e: e['event'] == 'lock' and e['t'] > restored, 30.0,
                            'the deadman again after the link returned')
        with pytest.raises(TimeoutError):   # nothing may restart the pulses before the reset
            events.wait(lambda e: e['event'] == 'pulses' and e['on'] and e['t'] > cut,
                        heard['t'] + STAYS_STOPPED_S - time.time(), 'pulses before the reset')

        asked = time.time()
        reset = _flipperctl(operator, 'reset-estop')
        answered = time.time()
        assert reset.returncode == 0, reset.stdout + reset.stderr
        moving = events.wait(lambda e: e['event'] == 'pulses' and e['on'] and e['t'] > cut,
                             10.0, 'pulses after the reset')
    finally:
        for process in (deadman, observer, bringup):
            process.stop(timeout=10.0)
    print(f'\nlink cut -> pulses off on the mock: {stopped["t"] - cut:.3f} s; '
          f'link up -> deadman heard again: {heard["t"] - restored:.3f} s; '
          f'reset-estop (flipperctl started) -> pulses on: {moving["t"] - asked:.3f} s '
          f'(after its answer: {moving["t"] - answered:+.3f} s)')
    assert stopped['t'] - cut < CUT_TO_STOP_LIMIT_S
    driver_log = next(tmp_path.glob('run-*/logs/servo_driver.log')).read_text()
    assert 'E-STOP engaged (estop_lock went silent)' in driver_log, (
        driver_log, deadman.output())
