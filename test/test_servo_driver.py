"""servo_driver against mock_hardware over a real pty.

In this process (the rig, test/inprocess.py); as OS processes where signals are the behaviour.
"""

import math
import os
from pathlib import Path
import shutil
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from ros_helpers import (
    DriverDiagnostics,
    executable,
    NodeProcess,
    spin_until,
    spin_until_future,
    thread_policies,
    wait_for_output,
    wait_for_path,
    wait_for_service,
)
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from flipper_interfaces_msgs.msg import FlipperCommand
from flipper_interfaces_msgs.srv import InjectFault

pytestmark = pytest.mark.system


class Rig:
    """The test's view: latest mock positions and diagnostics, a command publisher."""

    def __init__(self, node) -> None:
        self.node = node
        self.mock: dict[str, float] = {}
        self.mock_history: list[dict[str, float]] = []
        self.mock_stamp = 0.0   # header stamp of the latest mock/joint_states (s)
        self.measured: list[tuple[float, dict[str, float]]] = []
        self.diagnostics = DriverDiagnostics(node)
        node.create_subscription(JointState, 'mock/joint_states', self._on_mock, 10)
        node.create_subscription(JointState, 'joint_states', self._on_measured, 10)
        self.publisher = node.create_publisher(FlipperCommand, 'flipper/command', 10)

    def _on_mock(self, message: JointState) -> None:
        self.mock = dict(zip(message.name, message.position))
        self.mock_history.append(self.mock)
        self.mock_stamp = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9

    def _on_measured(self, message: JointState) -> None:
        self.measured.append((time.monotonic(), dict(zip(message.name, message.position))))

    def command(self, left: float, right: float, swing: float = 0.0) -> FlipperCommand:
        message = FlipperCommand()
        message.left.spread_angle, message.right.spread_angle = left, right
        message.left.swing_angle = message.right.swing_angle = swing
        self.publisher.publish(message)
        return message

    def hold(self, left: float, right: float, swing: float, until, timeout: float, what: str):
        """Keep commanding (20 Hz, under the watchdog) until a condition holds."""
        deadline = time.monotonic() + timeout
        while not until():
            if time.monotonic() > deadline:
                raise TimeoutError(f'{what}; mock={self.mock} diag={self.diagnostics}')
            self.command(left, right, swing)
            end = time.monotonic() + 0.05
            spin_until(self.node, lambda end=end: time.monotonic() > end, 1.0)

    def fresh_mock(self, count: int, action=lambda: None) -> None:
        """Wait for count more mock/joint_states messages (at 50 Hz), doing action meanwhile."""
        seen = len(self.mock_history)
        spin_until(self.node, lambda: action() or len(self.mock_history) >= seen + count, 3.0,
                   f'{count} fresh mock readings')

    def near(self, **expected: float) -> bool:
        return all(name in self.mock and abs(self.mock[name] - value) < 0.02
                   for name, value in expected.items())


PARAMS = Path(__file__).resolve().parents[1] / 'config' / 'flipper_params.yaml'
PARK_S = 0.2   # every in-process test ends with the driver's park: shorter than the 0.5 default


def _params(params: tuple[str, ...], tmp_path: Path) -> list[str]:
    return [arg for param in params for arg in ('-p', param.format(tmp=tmp_path))]


def _wait_active(rig: Rig, driver_params: tuple[str, ...]) -> None:
    wanted = 'False' if 'autostart:=false' in driver_params else 'True'
    spin_until(rig.node, lambda: rig.diagnostics.get('active') == wanted, 25.0,
               f'driver diagnostics with active={wanted}')


@pytest.fixture
def rig(graph, probe, tmp_path, request):
    """Mock and driver in this process (the rig); request.param may add (mock, driver) params."""
    mock_params, driver_params = getattr(request, 'param', ((), ()))
    link = tmp_path / 'maestro'
    rig = Rig(probe)
    rig.graph, rig.link = graph, link
    rig.mock_node = graph.start('mock_hardware', '-p', f'link_path:={link}',
                                *_params(mock_params, tmp_path))
    rig.driver_node = graph.start('servo_driver', '--params-file', str(PARAMS),
                                  '-p', f'port:={link}', '-p', 'autostart:=true',
                                  '-p', 'require_estop_lock:=false',
                                  '-p', f'park_s:={PARK_S}', *_params(driver_params, tmp_path))
    if not {'autostart:=false', 'require_estop_lock:=true'} & set(driver_params):
        graph.wait_until(lambda: getattr(rig.driver_node.core, 'active', False), 25.0,
                         'the driver active')   # core: None until configured
    spin_until(probe, lambda: 'active' in rig.diagnostics, 10.0, 'driver diagnostics')
    yield rig
    graph.reset()
    assert not Path(link).exists(), 'mock_hardware left its symlink behind'


@pytest.fixture
def process_rig(ros_node, tmp_path, request):
    """Mock and driver as OS processes, for what the process boundary is: signals, SIGSTOP."""
    mock_params, driver_params = getattr(request, 'param', ((), ()))
    link = tmp_path / 'maestro'
    mock = NodeProcess([executable('mock_hardware'), '--ros-args', '-p', f'link_path:={link}',
                        *_params(mock_params, tmp_path)])
    wait_for_path(link, 20.0)
    driver = NodeProcess([executable('servo_driver'), '--ros-args', '--params-file', str(PARAMS),
                          '-p', f'port:={link}', '-p', 'autostart:=true',
                          '-p', 'require_estop_lock:=false',
                          *_params(driver_params, tmp_path)])
    rig = Rig(ros_node)
    rig.link, rig.mock_process, rig.driver_process = link, mock, driver
    try:
        _wait_active(rig, driver_params)
        yield rig
    finally:
        driver.stop()
        mock.stop()
        assert not Path(link).exists(), 'mock_hardware left its symlink behind'


@pytest.mark.parametrize('rig', [
    ((), ()),
    (('crc:=true',), ('crc:=true',)),
    (('device_number:=12',), ('device_number:=12',)),
    ((), ('multiple_targets:=false',)),
], indirect=True, ids=['compact', 'crc', 'pololu_protocol', 'micro_maestro_set_target'])
def test_command_reaches_the_mock_on_the_right_channels(rig):
    rig.hold(1.0, 2.0, 0.3, lambda: rig.near(left_spread_servo=0.5, right_spread_servo=1.0,
                                             left_swing=0.3, right_swing=0.3), 10.0,
             'mock never reached the commanded pose')


def test_clamping_and_nan_rejection(rig):
    rig.hold(1.0, 1.0, 5.0, lambda: rig.near(left_swing=0.8, right_swing=0.8), 10.0,
             'swing 5 rad was not clamped to 0.8')
    for _ in range(5):  # well inside the 0.25 s watchdog: the last good target must stay
        rig.command(float('nan'), 1.0, 0.0)
    # And bytes that are no FlipperCommand (a raw publisher: DDS matches the type name only).
    for _ in range(3):
        rig.publisher.publish(b'\x00\x01\x00\x00\x05\x00')
    rig.fresh_mock(3)   # 60 ms at the mock's 50 Hz
    assert rig.near(left_spread_servo=0.5, left_swing=0.8), 'a NaN command moved the servos'
    spin_until(rig.node, lambda: int(rig.diagnostics.get('rejected_commands', '0')) >= 8, 3.0,
               'eight counted rejections')
    assert int(rig.diagnostics['clamps']) > 0
    assert 'flipper/command rejected: FlipperCommand: malformed CDR' in rig.graph.log_text()
    rig.graph.assert_healthy()


# With use_sim_time and no /clock the safety timing still runs: it is on a steady clock.
# (Switching use_sim_time at run time is refused: test_no_parameter_changes_at_run_time.)
@pytest.mark.parametrize('rig', [((), ()), ((), ('use_sim_time:=true',))], indirect=True,
                         ids=['wall', 'use_sim_time_no_clock'])
def test_watchdog_goes_to_the_safe_pose(rig):
    rig.hold(2.0, 2.0, 0.4, lambda: rig.near(left_spread_servo=1.0, left_swing=0.4), 10.0, 'pose')
    spin_until(rig.node, lambda: rig.near(left_spread_servo=0.0, right_spread_servo=0.0,
                                          left_swing=0.0),
               5.0, 'the safe pose after the command timeout')
    spin_until(rig.node, lambda: int(rig.diagnostics.get('watchdog_trips', '0')) >= 1, 3.0,
               'a counted watchdog trip in diagnostics')


def test_estop_latches_until_reset(rig):
    rig.hold(2.0, 2.0, 0.0, lambda: rig.near(left_spread_servo=1.0), 10.0, 'pose')
    estop = rig.node.create_client(Trigger, 'estop')
    reset = rig.node.create_client(Trigger, 'reset_estop')
    wait_for_service(estop)
    assert spin_until_future(rig.node, estop.call_async(Trigger.Request()), 5.0).success
    rig.hold(1.0, 1.0, 0.0, lambda: math.isnan(rig.mock.get('left_spread_servo', 0.0)), 5.0,
             'pulses did not stop on e-stop')
    assert spin_until_future(rig.node, reset.call_async(Trigger.Request()), 5.0).success
    rig.hold(1.0, 1.0, 0.0, lambda: rig.near(left_spread_servo=0.5), 5.0, 'no motion after reset')


def test_link_drop_reconnects_and_resumes(rig):
    rig.hold(1.0, 1.0, 0.0, lambda: rig.near(left_spread_servo=0.5), 10.0, 'pose')
    inject = rig.node.create_client(InjectFault, 'mock_hardware/inject_fault')
    wait_for_service(inject)
    reply = spin_until_future(rig.node, inject.call_async(
        InjectFault.Request(fault='drop_link', duration=1.0)), 5.0)
    assert reply.success, reply.message
    rig.hold(1.2, 1.2, 0.0, lambda: rig.diagnostics.get('connected') == 'False', 5.0,
             'driver never reported the link down')
    rig.hold(1.2, 1.2, 0.0, lambda: int(rig.diagnostics.get('reconnects', '0')) >= 1
             and rig.near(left_spread_servo=0.6), 10.0, 'no reconnect and resume')
    rig.graph.assert_healthy()


def _inject(rig, fault: str, duration: float = 0.0) -> InjectFault.Response:
    inject = rig.node.create_client(InjectFault, 'mock_hardware/inject_fault')
    wait_for_service(inject)
    return spin_until_future(rig.node, inject.call_async(
        InjectFault.Request(fault=fault, duration=duration)), 5.0)


@pytest.mark.parametrize('fault, level, message', [
    ('garbage', DiagnosticStatus.ERROR, 'invalid replies'),
    ('silent', DiagnosticStatus.ERROR, 'not answering'),
])
def test_a_garbage_or_silent_device_shows_in_diagnostics_and_commands_still_move(
        rig, fault, level, message):
    rig.hold(1.0, 1.0, 0.0, lambda: rig.near(left_spread_servo=0.5), 10.0, 'pose')
    spin_until(rig.node, lambda: rig.diagnostics.get('level') == DiagnosticStatus.OK[0], 5.0,
               'diagnostics OK on a healthy device')
    assert _inject(rig, fault).success
    rig.hold(1.4, 1.4, 0.0, lambda: rig.diagnostics.get('level') == level[0]
             and message in rig.diagnostics['message'], 5.0, f'{fault} reported')
    rig.hold(1.6, 1.6, 0.0, lambda: rig.near(left_spread_servo=0.8), 10.0,
             'commands still move it')
    if fault == 'garbage':
        assert int(rig.diagnostics['invalid_replies']) > 0
        assert all(abs(p['left_swing']) <= 0.8 + 1e-6 for _, p in rig.measured
                   if not math.isnan(p['left_swing'])), 'an invalid reply reached joint_states'
    rig.graph.assert_healthy()


def test_garbage_and_slow_answers_do_not_crash_the_driver(rig):
    inject = rig.node.create_client(InjectFault, 'mock_hardware/inject_fault')
    wait_for_service(inject)
    for fault in ('garbage', 'slow', 'silent'):
        assert spin_until_future(rig.node, inject.call_async(
            InjectFault.Request(fault=fault, duration=0.0)), 5.0).success
    rig.hold(1.0, 1.0, 0.0, lambda: rig.near(left_spread_servo=0.5), 10.0,
             'commands still move it')
    unknown = spin_until_future(rig.node, inject.call_async(InjectFault.Request(fault='fire')),
                                5.0)
    assert not unknown.success and 'unknown fault' in unknown.message
    for duration in (math.inf, 1e300, math.nan, -1.0):
        reply = _inject(rig, 'slow', duration)
        assert not reply.success and 'duration must be' in reply.message
    rig.graph.assert_healthy()


def _logged(graph, text: str) -> str:
    """Wait for a line of the graph's /rosout that holds text; return the whole log."""
    return graph.wait_until(lambda: text in graph.log_text() and graph.log_text(), 10.0,
                            f'{text!r} logged')


def test_configure_fails_cleanly_on_a_missing_port(graph, probe, tmp_path):
    missing = tmp_path / 'no_such_port'
    graph.start('servo_driver', '-p', f'port:={missing}', '-p', 'autostart:=true')
    assert f'cannot open serial port {missing}' in _logged(graph, 'configure failed')
    graph.assert_healthy()   # the driver stays up, unconfigured


@pytest.fixture
def no_gc():
    """Garbage collection off for one test: what a node leaves to it shows."""
    import gc

    gc.disable()
    yield gc
    gc.enable()


def test_a_driver_built_again_in_the_same_process_still_logs(graph, probe, tmp_path, no_gc):
    # A stopped driver that lingers until garbage collection kept its /rosout registration;
    # collected after the next one of its name was built, it took that one's logging away.
    first = graph.start('servo_driver', '-p', f'port:={tmp_path / "first"}',
                        '-p', 'autostart:=true')
    _logged(graph, f'cannot open serial port {tmp_path / "first"}')
    graph.stop(first)
    del first
    graph.start('servo_driver', '-p', f'port:={tmp_path / "second"}', '-p', 'autostart:=true')
    no_gc.collect()
    _logged(graph, f'cannot open serial port {tmp_path / "second"}')   # retried each 1 s


@pytest.mark.parametrize('name', ['servo_driver', 'gait_phase'])
def test_a_stopped_node_leaves_the_graph_without_garbage_collection(graph, probe, name, no_gc):
    # A lifecycle state machine or an action server kept the rcl node until GC ran.
    node = graph.start(name, namespace='gone')
    graph.wait_until(lambda: (name, '/gone') in probe.get_node_names_and_namespaces(),
                     10.0, f'/gone/{name} in the graph')
    graph.stop(node)
    del node
    graph.wait_until(lambda: (name, '/gone') not in probe.get_node_names_and_namespaces(),
                     5.0, f'/gone/{name} gone from the graph')


def test_the_mock_refuses_a_users_file_as_its_link_and_keeps_it(graph, probe, tmp_path):
    from flipper_control.nodes.common import ConfigurationError

    mine = tmp_path / 'maestro'
    mine.write_text('keep me')
    with pytest.raises(ConfigurationError, match=f'mock link {mine} is an existing file'):
        graph.start('mock_hardware', '-p', f'link_path:={mine}')
    assert mine.read_text() == 'keep me'


def test_configure_fails_cleanly_on_a_bad_calibration(graph, probe, tmp_path):
    bad = tmp_path / 'calibration.yaml'
    bad.write_text('joints: {}\n')
    graph.start('servo_driver', '-p', f'calibration_file:={bad}', '-p', 'autostart:=true',
                '-p', f'port:={tmp_path / "no_such_port"}')
    assert (f"{bad}: joints: 'left_spread_servo' is a required property"
            in _logged(graph, 'configure failed'))
    from flipper_control.namespace import driver_status_name

    diagnostics = DriverDiagnostics(probe)
    seen = []   # the driver's statuses (an estimator shares /diagnostics)
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda array: seen.extend(
        status for status in array.status if status.name == driver_status_name('')), 10)
    spin_until(probe, lambda: len(seen) >= 5, 10.0, '5 diagnostics (2 s, two retry periods)')
    assert 'cannot configure: ' in diagnostics['message']
    assert graph.log_text().count('configure failed') == 1, 'retried an unchanged file'
    shutil.copy(PARAMS.with_name('calibration.yaml'), bad)   # fixed: tried again at once
    assert 'cannot open serial port' in _logged(graph, 'cannot open serial port')


def test_no_parameter_changes_at_run_time_safety_ones_included(rig):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client = rig.node.create_client(SetParameters, 'servo_driver/set_parameters')
    wait_for_service(client)

    def double(name: str, value: float) -> Parameter:
        return Parameter(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=value))
    port = Parameter(name='port', value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value='/dev/null'))
    sim_time = Parameter(name='use_sim_time', value=ParameterValue(
        type=ParameterType.PARAMETER_BOOL, bool_value=True))
    before = rig.driver_node.core.config
    # One request each: rclpy answers a request's parameters one by one.
    for parameter in (double('command_timeout_s', 10.0), double('estop_lock_timeout_s', 60.0),
                      double('command_timeout_s', -1.0), port, sim_time):
        [result] = spin_until_future(rig.node, client.call_async(
            SetParameters.Request(parameters=[parameter])), 5.0).results
        expected = 'fixed at start' if parameter.name == 'use_sim_time' else 'read-only'
        assert not result.successful and expected in result.reason, (parameter.name, result)
    assert rig.driver_node.core.config == before


def test_lifecycle_deactivate_parks_then_stops_pulses_and_cleanup_unconfigures(rig):
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    rig.hold(2.0, 2.0, 0.4, lambda: rig.near(left_spread_servo=1.0), 10.0, 'pose')
    change = rig.node.create_client(ChangeState, 'servo_driver/change_state')
    get = rig.node.create_client(GetState, 'servo_driver/get_state')
    wait_for_service(change)
    for transition in (Transition.TRANSITION_DEACTIVATE, Transition.TRANSITION_CLEANUP):
        request = ChangeState.Request(transition=Transition(id=transition))
        assert spin_until_future(rig.node, change.call_async(request), 5.0).success
    spin_until(rig.node, lambda: math.isnan(rig.mock.get('left_spread_servo', 0.0)), 3.0,
               'pulses off after deactivate')
    state = spin_until_future(rig.node, get.call_async(GetState.Request()), 5.0)
    assert state.current_state.id == State.PRIMARY_STATE_UNCONFIGURED
    rig.fresh_mock(15, lambda: rig.command(1.0, 1.0) and None)   # 0.3 s of commands
    assert math.isnan(rig.mock['left_spread_servo']), 'an unconfigured driver moved the servos'


def test_estop_lock_silence_engages_the_latch(rig):
    from std_msgs.msg import Bool

    lock = rig.node.create_publisher(Bool, 'estop_lock', 10)
    # A live lock publisher: motion allowed.
    spin_until(rig.node, lambda: lock.publish(Bool(data=False)) or (
        rig.command(1.0, 1.0) and rig.near(left_spread_servo=0.5)), 5.0,
        'motion with the lock live')
    rig.hold(1.0, 1.0, 0.0, lambda: math.isnan(rig.mock.get('left_spread_servo', 0.0)), 5.0,
             'silence on estop_lock did not engage the e-stop')
    spin_until(rig.node, lambda: rig.diagnostics.get('estop') == 'True', 3.0, 'estop in diag')


@pytest.mark.parametrize('rig', [((), ('require_estop_lock:=true',))], indirect=True)
def test_with_require_estop_lock_no_pulse_until_the_deadman_is_heard(rig):
    from std_msgs.msg import Bool

    spin_until(rig.node, lambda: 'waiting for an estop_lock' in rig.diagnostics.get(
        'message', ''), 5.0, 'the driver saying it waits for the lock')
    rig.fresh_mock(10, lambda: rig.command(1.0, 1.0))
    assert math.isnan(rig.mock['left_spread_servo']), 'a pulse before the lock was heard'
    assert rig.diagnostics.get('active') == 'False'
    lock = rig.node.create_publisher(Bool, 'estop_lock', 10)
    rig.hold(1.0, 1.0, 0.0, lambda: lock.publish(Bool(data=False)) or rig.near(
        left_spread_servo=0.5), 10.0, 'no motion once the lock was heard')


SLOW_SPREAD = 20  # Maestro speed units: 20 x 0.25 us per 10 ms = 500 us/s


@pytest.mark.parametrize('rig', [((), ('calibration_file:={tmp}/slow.yaml',))], indirect=True)
def test_joint_states_follow_the_configured_servo_speed(rig):
    # 1000 us of pulse range for pi/2 rad at 500 us/s: pi/4 rad/s on the spread servo.
    rig.hold(0.0, 0.0, 0.0, lambda: rig.near(left_spread_servo=0.0), 10.0, 'closed pose')
    start = time.monotonic()
    rig.hold(3.14159, 0.0, 0.0, lambda: time.monotonic() - start > 1.0, 5.0, 'waiting')
    expected_rate = math.pi / 4
    # The ramp's slope, wherever it starts: a new DDS participant elsewhere on the host can
    # delay the first command by ~0.3 s (docs/benchmarks.md), which is not the servo speed.
    ramp = [(t - start, p['left_spread_servo']) for t, p in rig.measured
            if t > start and 0.05 < p['left_spread_servo'] < 1.5]
    assert len(ramp) >= 5, f'no ramp in joint_states: {rig.measured[-5:]}'
    slope = np.polyfit(*zip(*ramp), 1)[0]
    assert slope == pytest.approx(expected_rate, rel=0.2), ramp
    assert 0.3 < rig.mock['left_spread_servo'] < 1.2   # still ramping, not at pi/2


@pytest.fixture(autouse=True)
def _slow_calibration(tmp_path):
    text = (Path(__file__).resolve().parents[1] / 'config' / 'calibration.yaml').read_text()
    (tmp_path / 'slow.yaml').write_text(text.replace('speed: 0', f'speed: {SLOW_SPREAD}', 1))


def test_unknown_executor_is_a_one_line_configuration_error():
    import subprocess
    result = subprocess.run([executable('servo_driver'), '--ros-args', '-p', 'executor:=fast'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip() == ("error: executor must be one of ('events', 'single', "
                                     "'multi'), got 'fast'")


def test_sigint_parks_then_stops_pulses(process_rig):
    rig = process_rig
    rig.hold(2.0, 2.0, 0.4, lambda: rig.near(left_spread_servo=1.0, left_swing=0.4), 10.0, 'pose')
    positions = rig.mock_history
    rig.driver_process.process.send_signal(signal.SIGINT)   # spin meanwhile: keep every sample
    spin_until(rig.node, lambda: rig.driver_process.process.poll() is not None and positions
               and math.isnan(positions[-1]['left_spread_servo']), 5.0, 'exit with pulses off')
    assert rig.driver_process.process.returncode == 0
    parked = [p for p in positions if not math.isnan(p['left_spread_servo'])]
    assert parked and abs(parked[-1]['left_spread_servo']) < 0.1, \
        'no park before the pulses stopped'


@pytest.mark.skipif(os.geteuid() != 0, reason='SCHED_FIFO needs root or CAP_SYS_NICE')
def test_the_shipped_params_run_every_driver_thread_sched_fifo(process_rig):
    # The threads made after the node (the I/O thread, the lane) inherit the policy.
    pid = process_rig.driver_process.process.pid
    assert set(thread_policies(pid)) == {os.SCHED_FIFO}
    assert {os.sched_getparam(int(task.name)).sched_priority
            for task in Path(f'/proc/{pid}/task').iterdir()} == {50}
    assert 'SCHED_FIFO priority 50 on every thread of servo_driver' in \
        process_rig.driver_process.output()
    process_rig.hold(1.0, 1.0, 0.2, lambda: process_rig.near(left_spread_servo=0.5), 10.0,
                     'a command through the realtime driver')


def test_without_the_privilege_the_driver_says_so_and_runs_with_normal_scheduling(tmp_path):
    # setpriv takes CAP_SYS_NICE out of the bounding set: as for a user without an rtprio limit.
    with NodeProcess(['setpriv', '--bounding-set=-sys_nice', '--inh-caps=-sys_nice',
                      executable('servo_driver'), '--ros-args', '--params-file', str(PARAMS),
                      '-p', f'port:={tmp_path / "no_device"}']) as driver:
        wait_for_output(driver, 'realtime_priority 50 not applied (PermissionError', 30.0)
        assert 'grant CAP_SYS_NICE or an rtprio limit' in driver.output()
        assert set(thread_policies(driver.process.pid)) == {os.SCHED_OTHER}
        assert driver.process.poll() is None
        assert driver.stop() == 0
        assert 'Traceback' not in driver.output()


@pytest.mark.parametrize('process_rig', [(('serial_timeout_s:=0.3',),
                                          ('maestro_serial_timeout_s:=0.3',))], indirect=True)
def test_a_frozen_driver_is_caught_by_the_maestros_own_serial_timeout(process_rig):
    rig = process_rig
    rig.hold(2.0, 2.0, 0.4, lambda: rig.near(left_spread_servo=1.0, left_swing=0.4), 10.0, 'pose')
    rig.driver_process.process.send_signal(signal.SIGSTOP)   # the host stops talking
    frozen = time.time()   # the clock of the mock's stamps (system time, this host)
    try:
        spin_until(rig.node, lambda: all(math.isnan(v) for v in rig.mock.values()), 3.0,
                   'the mock sending the servos home (pulses off)')
        went_home = rig.mock_stamp - frozen   # in the mock's own time, not the delivery's
    finally:
        rig.driver_process.process.send_signal(signal.SIGCONT)
    # The 0.3 s timeout, the mock's 50 Hz step and 0.2 s for its process to be scheduled on
    # a loaded 2-core machine; delivery to this test is not counted (once 0.7 s late).
    assert went_home < 0.3 + 0.2
    spin_until(rig.node, lambda: 'SERIAL_TIMEOUT' in rig.diagnostics.get('maestro_errors', ''),
               5.0, 'the driver reading the timeout in the error register')


@pytest.mark.parametrize('rig', [((), ('autostart:=false',))], indirect=True)
def test_activate_with_a_silent_device_goes_through_on_error_then_activates_again(rig, capfd):
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState

    change = rig.node.create_client(ChangeState, 'servo_driver/change_state')
    get = rig.node.create_client(GetState, 'servo_driver/get_state')
    wait_for_service(change)
    configure = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_CONFIGURE))
    assert spin_until_future(rig.node, change.call_async(configure), 5.0).success
    assert _inject(rig, 'silent').success
    activate = ChangeState.Request(transition=Transition(id=Transition.TRANSITION_ACTIVATE))
    assert not spin_until_future(rig.node, change.call_async(activate), 10.0).success
    state = spin_until_future(rig.node, get.call_async(GetState.Request()), 5.0)
    assert state.current_state.id == State.PRIMARY_STATE_UNCONFIGURED
    # Written to stderr within the transition (rcutils logs synchronously), so already there.
    logged = capfd.readouterr().err
    assert 'did not answer' in logged and 'error processing' in logged, logged
    # The device answers again: a new configure and activate takes commands again (the
    # error's finish had closed the command lane).
    assert _inject(rig, 'clear').success
    assert spin_until_future(rig.node, change.call_async(configure), 5.0).success
    assert spin_until_future(rig.node, change.call_async(activate), 10.0).success
    rig.hold(1.2, 1.2, 0.0, lambda: rig.near(left_spread_servo=0.6), 10.0,
             'no command reached the mock after the error and a new activate')
    rig.graph.assert_healthy()


@pytest.mark.parametrize('args, expected', [
    (['-p', 'feedback_rate:=50'], "error: bad parameter: Trying to set parameter 'feedback_rate'"),
    (['-p', 'feedback_rate:=0.0'], 'error: bad parameter:'),
    (['--params-file', '{tmp}/broken.yaml'], 'error: params file {tmp}/broken.yaml: not valid '
                                              'YAML (line 3)'),
    (['--params-file', '{tmp}/flat.yaml'], 'error: params file {tmp}/flat.yaml: expected'),
    (['--params-file', '{tmp}/missing.yaml'], 'error: params file {tmp}/missing.yaml: No such'),
], ids=['int_for_float', 'out_of_range', 'params_yaml_syntax', 'params_not_nodes',
        'params_missing'])
def test_bad_parameters_exit_2_with_one_line(tmp_path, args, expected):
    import subprocess
    (tmp_path / 'broken.yaml').write_text('servo_driver:\n  ros__parameters: [unclosed\n')
    (tmp_path / 'flat.yaml').write_text('port: /dev/ttyACM0\n')
    result = subprocess.run([executable('servo_driver'), '--ros-args',
                             *[a.format(tmp=tmp_path) for a in args]],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(expected.format(tmp=tmp_path)), result.stderr
    assert 'Traceback' not in result.stderr
