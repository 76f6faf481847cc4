"""Several robots in one ROS graph, and flipperctl as an operator (namespaces, signals).

Two bringups, robot1 and robot2, share this session's ROS domain; in its own module so that
no root-namespace bringup runs beside them. Timed, not `beside`: under SCHED_IDLE the twelve
processes got no CPU for over a minute while the timed tests loaded both cores (fresh clone
48 and a CI run: robot1's action server gone from the graph for 60 s), so they run in turn
with the timed tests, at normal priority.
"""

import math
import shutil
import signal
import subprocess

from diagnostic_msgs.msg import DiagnosticArray
import pytest
from ros_helpers import (
    NodeProcess,
    run_main,
    spin_until,
    spin_until_future,
    wait_for_output,
    wait_for_service,
)
from std_srvs.srv import Trigger
from swimmer import Swimmer

from flipper_control.hardware.pty_port import mock_link_path
from flipper_control.namespace import (
    driver_status_name,
    estimator_status_name,
    NamespaceError,
    robot_name,
    robot_namespace,
)

pytestmark = [pytest.mark.system, pytest.mark.timeout(180)]

ROBOTS = ('robot1', 'robot2')
PARK_TOLERANCE_RAD = 0.03
SWING_MOVED_RAD = 0.3   # the forward presets swing +-0.4 rad


@pytest.mark.unit
@pytest.mark.parametrize(('text', 'namespace'), [
    ('', ''), ('/', ''), ('robot1', '/robot1'), ('/robot1/', '/robot1'),
    ('pool/robot_2', '/pool/robot_2')])
def test_a_namespace_is_normalised(text, namespace):
    assert robot_namespace(text) == namespace


@pytest.mark.unit
@pytest.mark.parametrize('text', ['1robot', 'robot-1', 'a//b', 'ro bot', '~robot'])
def test_a_bad_namespace_is_refused_with_the_rule(text):
    with pytest.raises(NamespaceError, match='is not a ROS namespace'):
        robot_namespace(text)


@pytest.mark.unit
def test_each_robot_gets_its_own_mock_port():
    assert mock_link_path(robot_name('')) == '/tmp/flipper_maestro'
    assert mock_link_path(robot_name('/pool/robot1')) == '/tmp/flipper_maestro_pool_robot1'


@pytest.mark.parametrize('command', [['bringup'], ['flipperctl', 'status']])
def test_a_bad_namespace_is_a_usage_error_of_bringup_and_flipperctl(command):
    import importlib

    main = importlib.import_module(f'flipper_control.tools.{command[0]}').main   # argv checks
    result = run_main(main, '--namespace', 'robot-1', *command[1:])
    assert result.returncode == 2, result.stderr
    assert "namespace 'robot-1' is not a ROS namespace" in result.stderr
    assert 'Traceback' not in result.stderr


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    folder = tmp_path_factory.mktemp('fleet')
    processes = [NodeProcess([shutil.which('bringup'), '--namespace', robot, '--runs-dir',
                              str(folder), '--link', str(folder / f'maestro_{robot}'),
                              '--no-record', '--no-foxglove', '--no-state-publisher'])
                 for robot in ROBOTS]
    yield folder
    for process in processes:
        process.stop(timeout=10.0)


# Twelve processes start at once on two cores: their readiness waits longer than one set's.
PATIENCE = 2.0


@pytest.fixture
def robots(fleet, fleet_swimmers) -> dict[str, Swimmer]:
    return {robot: swimmer.ready(PATIENCE) for robot, swimmer in fleet_swimmers.items()}


@pytest.fixture(scope='module')
def fleet_swimmers(fleet, module_ros_node) -> dict[str, Swimmer]:
    """One observer per robot for the module (each test starts from ready(): idle, parked)."""
    return {robot: Swimmer(module_ros_node, f'/{robot}') for robot in ROBOTS}


def _max_swing(swimmer: Swimmer, since: int) -> float:
    return max((abs(p['left_swing']) for _, p in swimmer.mock[since:]
                if not math.isnan(p['left_swing'])), default=0.0)


def _parked(swimmer: Swimmer) -> bool:
    return bool(swimmer.mock) and all(abs(value) < PARK_TOLERANCE_RAD
                                      for value in swimmer.mock[-1][1].values())


def test_each_robot_has_its_own_port_run_folder_and_diagnostics(fleet, robots):
    assert sorted(p.name.split('-')[1] for p in fleet.glob('run-*')) == list(ROBOTS)
    heard, node = {}, robots['robot1'].node
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: heard.update(
        {s.name: s.hardware_id for s in m.status}), 10)
    spin_until(node, lambda: len(heard) >= 4, 10.0, 'both drivers and estimators on /diagnostics')
    assert heard == {
        **{driver_status_name(f'/{robot}'): f'pololu_maestro@{fleet}/maestro_{robot}'
           for robot in ROBOTS},
        **{estimator_status_name(f'/{robot}'): 'model' for robot in ROBOTS}}


def test_a_goal_to_robot1_moves_only_robot1_and_an_estop_on_robot2_stops_only_robot2(robots):
    one, two = robots['robot1'], robots['robot2']
    start_one, start_two = len(one.mock), len(two.mock)
    handle = one.send('forward_85', 2)
    result = spin_until_future(one.node, handle.get_result_async(), 30.0, 'robot1 result')
    assert result.result.strokes_completed == 2
    assert _max_swing(one, start_one) > SWING_MOVED_RAD
    assert _max_swing(two, start_two) < PARK_TOLERANCE_RAD

    estop = two.node.create_client(Trigger, two.name('estop'))
    wait_for_service(estop)
    assert spin_until_future(two.node, estop.call_async(Trigger.Request()), 10.0).success
    spin_until(two.node, lambda: two.diagnostics.get('estop') == 'True', 5.0, 'robot2 e-stop')
    assert one.diagnostics.get('estop') == 'False'
    reset = two.node.create_client(Trigger, two.name('reset_estop'))
    wait_for_service(reset)
    assert spin_until_future(two.node, reset.call_async(Trigger.Request()), 10.0).success


def _flipperctl(*args: str, **kwargs) -> subprocess.Popen:
    return subprocess.Popen([shutil.which('flipperctl'), '--namespace', 'robot1', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


# SIGHUP is a dropped SSH session; SIGINT takes the same handler (the service-wait test).
@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGHUP])
def test_a_signal_to_flipperctl_swim_cancels_the_goal_parks_and_exits_130(robots, signum):
    one = robots['robot1']
    first = len(one.states)
    process = _flipperctl('swim', '0', '--preset', 'forward_85')
    try:
        spin_until(one.node, lambda: any(s.phase != 0 for s in one.states[first:]), 20.0,
                   'flipperctl to start the swim')
        process.send_signal(signum)
        out, err = process.communicate(timeout=15.0)
    finally:
        process.kill()
    assert process.returncode == 130, (out, err)
    assert 'Traceback' not in out + err
    assert f'{signum.name}: cancelling' in out and 'cancelled: parked at a safe point' in out
    spin_until(one.node, lambda: one.states[-1].phase == 0 and _parked(one), 5.0,
               'robot1 idle and parked after the cancel')
    stroke = one.states[-1].stroke
    one.observe(1.0)
    assert one.states[-1].stroke == stroke and one.states[-1].phase == 0


def test_flipperctl_status_waits_for_every_source(robots):
    result = subprocess.run([shutil.which('flipperctl'), '--namespace', 'robot2', 'status'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    # The driver's line, whatever its health: a late reply under load is a WARN, not a miss.
    assert result.stdout.startswith('gait: IDLE') and '\ndriver: ' in result.stdout
    assert 'active=True' in result.stdout and 'connected=True' in result.stdout
    assert 'estimate: thrust' in result.stdout


def test_flipperctl_status_names_each_source_that_never_came(fleet):
    result = subprocess.run([shutil.which('flipperctl'), '--namespace', 'robot9', '--timeout',
                             '1', 'status'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 1 and result.stdout == ''
    assert result.stderr.splitlines() == [
        'flipperctl: nothing on flipper/gait_state (is gait_phase running?) within 1 s',
        'flipperctl: nothing on /diagnostics from the driver (is servo_driver running?) '
        'within 1 s',
        'flipperctl: nothing on flipper/estimate (is the estimator running?) within 1 s']


def test_a_signal_while_flipperctl_waits_for_a_service_exits_130(fleet, module_ros_node):
    process = subprocess.Popen([shutil.which('flipperctl'), '--namespace', 'robot9', '--timeout',
                                '30', 'start'], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True)
    try:
        # Its node in the graph: it is up and waiting for robot9's service (none exists).
        spin_until(module_ros_node, lambda: ('flipperctl', '/robot9') in
                   module_ros_node.get_node_names_and_namespaces() or process.poll() is not None,
                   20.0, 'flipperctl waiting')
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=10.0)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130, (out, err)
    assert err.strip() == 'flipperctl: interrupted by SIGINT'


@pytest.mark.timeout(60)   # the refusal comes when the driver answers, however late
def test_a_deadman_too_slow_for_the_drivers_lock_timeout_is_refused(robots):
    from flipper_control.tools.flipperctl import main

    result = run_main(main, '--namespace', 'robot1', 'deadman', '--rate', '1.5')
    assert result.returncode == 2   # a warning first if the driver answered after 2 s
    assert result.stderr.strip().splitlines()[-1] == (
        'flipperctl: error: --rate 1.5 sends every 0.67 s, but the driver e-stops after 0.5 s '
        'of silence: use --rate 4 or more')


def test_a_deadman_that_finds_no_driver_says_so(fleet):
    with NodeProcess([shutil.which('flipperctl'), '--namespace', 'robot9', 'deadman']) as deadman:
        wait_for_output(deadman, 'flipperctl: warning: no servo_driver answered under /robot9 '
                        'within 2 s (another --namespace or ROS_DOMAIN_ID?)', 20.0)
        deadman.process.send_signal(signal.SIGINT)
        assert deadman.process.wait(10.0) == 130
