"""The real node set (bringup's: mock, driver, gait, estimator) over DDS and the pty.

In this process (test/inprocess.py); flipperctl as the executable a user runs.
"""

import math
import shutil

from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist, Vector3, Vector3Stamped
import pytest
from ros_helpers import (
    run_main,
    spin_until,
    spin_until_future,
    wait_for_service,
)
from std_srvs.srv import Trigger
from swimmer import Swimmer

from flipper_control.hardware.calibration import JOINTS
from flipper_control.model.kinematics import servo_of_spread
from flipper_control.phases import SWIMMING
from flipper_interfaces_msgs.action import Swim
from flipper_interfaces_msgs.msg import FlipperCommand, FlipperEstimate, GaitParams, GaitState

pytestmark = [pytest.mark.system, pytest.mark.timeout(120)]

PUSH, GLIDE, RECOVER = SWIMMING
LEFT, RIGHT = JOINTS[0], JOINTS[2]   # the spread servo joints
SERVO_PUSH_S = 0.8 / 5.5          # forward presets' swing clipped to the 5.5 rad/s servo


@pytest.fixture(scope='module')
def node_set(graph, tmp_path_factory):
    """Bringup's set (mock, driver, gait, estimator) in this process, for the module."""
    folder = tmp_path_factory.mktemp('bringup')
    return graph.start_set(folder, '--link', str(folder / 'maestro'), '--no-record',
                           '--no-foxglove')


@pytest.fixture
def swimmer(node_set, probe):
    return Swimmer(probe).ready()


def _phase_starts(states: list[GaitState]) -> list[tuple[float, int]]:
    starts, last = [], None
    for state in states:
        if state.phase != last:
            stamp = state.header.stamp.sec + state.header.stamp.nanosec * 1e-9
            starts.append((stamp - state.phase_elapsed, state.phase))
            last = state.phase
    return starts


def test_three_strokes_on_the_mock(swimmer):
    feedback, first = [], len(swimmer.states)
    handle = swimmer.send('forward_85', 3, feedback)
    result = spin_until_future(swimmer.node, handle.get_result_async(), 30.0, 'result')
    assert result.status == GoalStatus.STATUS_SUCCEEDED
    assert result.result.strokes_completed == 3 and result.result.predicted_distance > 0
    starts = _phase_starts(swimmer.states[first:])
    phases = [p for _, p in starts if p]
    assert phases[:9] == [PUSH, GLIDE, RECOVER] * 3
    swimming = [(t, p) for t, p in starts if p][:9]
    durations = {PUSH: SERVO_PUSH_S, GLIDE: 0.3, RECOVER: 0.4}
    # 2.5 ticks of the 50 Hz gait: a boundary seen at a late tick (the suite's other worker
    # loads both cores; 0.033 s seen once in a fresh clone's run).
    for (t0, phase), (t1, _) in zip(swimming, swimming[1:]):
        assert t1 - t0 == pytest.approx(durations[phase], abs=0.05), phase
    assert {f.stroke for f in feedback} >= {1, 2, 3}
    spreads = [p[LEFT] for _, p in swimmer.reported if not math.isnan(p[LEFT])]
    swings = [p['left_swing'] for _, p in swimmer.reported if not math.isnan(p['left_swing'])]
    assert max(spreads) == pytest.approx(servo_of_spread(math.radians(85)), abs=0.02)
    assert min(spreads) == pytest.approx(0.0, abs=0.02)
    assert max(swings) == pytest.approx(0.4, abs=0.03) and min(swings) < -0.3
    # The true shafts lag the pulses (speed limit and first-order lag), but follow them.
    shafts = [p[LEFT] for _, p in swimmer.mock if not math.isnan(p[LEFT])]
    assert 0.7 * max(spreads) < max(shafts) <= max(spreads) + 1e-6
    assert swimmer.sources == {FlipperEstimate.SOURCE_COMMANDED, FlipperEstimate.SOURCE_MEASURED}


def test_turning_sends_asymmetric_spreads_to_the_right_channels(swimmer):
    start = len(swimmer.reported)
    handle = swimmer.send('turn_left_85', 2)
    spin_until_future(swimmer.node, handle.get_result_async(), 20.0, 'result')
    window = swimmer.reported[start:]
    assert max(p[RIGHT] for _, p in window) == pytest.approx(servo_of_spread(math.radians(85)),
                                                                      abs=0.02)
    assert max(p[LEFT] for _, p in window) == pytest.approx(servo_of_spread(math.radians(20)),
                                                                     abs=0.02)


def test_cmd_vel_turns_and_zero_twist_stops(swimmer):
    publisher = swimmer.node.create_publisher(Twist, 'cmd_vel', 10)
    twist = Twist()
    twist.linear.x, twist.angular.z = 0.1, 0.2
    spin_until(swimmer.node, lambda: publisher.publish(twist) or (
        swimmer.states and swimmer.states[-1].mode == GaitParams.MODE_SWIM
        and swimmer.states[-1].params.right_spread > swimmer.states[-1].params.left_spread),
        20.0, 'cmd_vel to start a left turn')
    publisher.publish(Twist())
    spin_until(swimmer.node, lambda: swimmer.states[-1].phase == 0, 10.0, 'stop on zero twist')


def test_water_current_raises_push_velocity_and_widens_spread(swimmer):
    assert swimmer.call(GaitParams(mode=GaitParams.MODE_SWIM, preset='flow_45')).success
    water = swimmer.node.create_publisher(Vector3Stamped, 'water_current', 10)
    current = Vector3Stamped()
    current.vector.x = -1.0            # 1 m/s toward -x, faster than UM = 5.5 x 0.09 m/s
    spin_until(swimmer.node, lambda: water.publish(current) or swimmer.states[
        -1].params.left_spread >= math.radians(144), 10.0, 'water_current to widen the spread')
    assert swimmer.states[-1].params.push_velocity == pytest.approx(5.5)
    water.publish(Vector3Stamped())
    spin_until(swimmer.node, lambda: swimmer.states[-1].params.left_spread == pytest.approx(
        math.radians(45)), 10.0, 'the spread back after the current stopped')
    swimmer.call(GaitParams(mode=GaitParams.MODE_STOP))


def test_cancel_finishes_at_a_safe_point_and_parks(swimmer):
    feedback = []
    handle = swimmer.send('forward_35', 0, feedback)
    spin_until(swimmer.node, lambda: any(f.stroke >= 2 for f in feedback), 15.0, 'two strokes')
    spin_until_future(swimmer.node, handle.cancel_goal_async(), 5.0, 'cancel')
    result = spin_until_future(swimmer.node, handle.get_result_async(), 10.0, 'result')
    assert result.status == GoalStatus.STATUS_CANCELED
    assert 'safe point' in result.result.message
    spin_until(swimmer.node, lambda: swimmer.mock and abs(
        swimmer.mock[-1][1]['left_spread_servo']) < 0.02 and abs(swimmer.mock[-1][1]['left_swing'])
        < 0.02, 5.0, 'parked at the mock')


def _trigger(swimmer, name: str):
    client = swimmer.node.create_client(Trigger, swimmer.name(name))
    wait_for_service(client)
    return spin_until_future(swimmer.node, client.call_async(Trigger.Request()), 10.0, name)


def test_an_estop_aborts_the_swim_and_the_reset_starts_nothing(graph, swimmer):
    feedback = []
    handle = swimmer.send('forward_35', 0, feedback)
    spin_until(swimmer.node, lambda: any(f.stroke >= 1 for f in feedback), 10.0, 'a stroke')
    assert _trigger(swimmer, 'estop').success
    result = spin_until_future(swimmer.node, handle.get_result_async(), 5.0, 'result')
    assert result.status == GoalStatus.STATUS_ABORTED and 'e-stop' in result.result.message
    spin_until(swimmer.node, lambda: swimmer.states[-1].phase == 0, 2.0, 'the gait idle')
    stroke = swimmer.states[-1].stroke
    try:
        # While e-stopped nothing starts motion: a goal, set_gait, start or cmd_vel.
        refused = spin_until_future(swimmer.node, swimmer.swim.send_goal_async(Swim.Goal(
            params=GaitParams(mode=GaitParams.MODE_SWIM, preset='forward_85'))), 10.0, 'goal')
        assert not refused.accepted
        response = swimmer.call(GaitParams(mode=GaitParams.MODE_SWIM, preset='forward_85'))
        assert not response.success and 'e-stop engaged' in response.message
        start = _trigger(swimmer, 'flipper/start')
        assert not start.success and 'e-stop engaged' in start.message
        cmd_vel = swimmer.node.create_publisher(Twist, swimmer.name('cmd_vel'), 10)
        # Published until refused: the warning is throttled per call site (2 s).
        graph.wait_until(lambda: cmd_vel.publish(Twist(linear=Vector3(x=0.1))) or
                         'cmd_vel rejected (' in graph.log_text(), 5.0, 'the refusal')
    finally:
        assert _trigger(swimmer, 'reset_estop').success
    spin_until(swimmer.node, lambda: swimmer.diagnostics.get('estop') == 'False', 5.0, 'reset')
    # The stick still held after the reset (and any queued message) does not restart motion.
    graph.wait_until(lambda: cmd_vel.publish(Twist(linear=Vector3(x=0.1))) or
                     'send a zero twist before moving again' in graph.log_text(), 5.0,
                     'the neutral-first refusal')
    swimmer.observe(1.0)   # more than a stroke of forward_35 would need to begin
    assert {s.phase for s in swimmer.states[-10:]} == {0} and swimmer.states[-1].stroke == stroke
    cmd_vel.publish(Twist())   # the stick released: cmd_vel moves the robot again (later tests)
    again = swimmer.send('forward_85', 1)   # a new goal moves it again
    result = spin_until_future(swimmer.node, again.get_result_async(), 20.0, 'the new goal')
    assert result.status == GoalStatus.STATUS_SUCCEEDED and result.result.strokes_completed == 1


def test_a_goal_keeps_its_stroke_count_while_set_gait_and_cmd_vel_steer_it(graph, swimmer):
    feedback = []
    handle = swimmer.send('forward_35', 2, feedback)
    spin_until(swimmer.node, lambda: feedback, 10.0, 'the goal running')
    assert swimmer.call(GaitParams(mode=GaitParams.MODE_SWIM, preset='forward_85')).success
    cmd_vel = swimmer.node.create_publisher(Twist, swimmer.name('cmd_vel'), 10)
    spin_until(swimmer.node, lambda: cmd_vel.get_subscription_count() > 0, 10.0, 'gait_phase')
    cmd_vel.publish(Twist(linear=Vector3(x=0.05)))
    result = spin_until_future(swimmer.node, handle.get_result_async(), 30.0, 'result')
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result.result.message
    assert result.result.strokes_completed == 2 and max(f.stroke for f in feedback) <= 2
    graph.wait_until(lambda: cmd_vel.publish(Twist(linear=Vector3(x=-0.5))) or   # backwards
                     'swims forward only' in graph.log_text(), 5.0, 'the refusal')
    swimmer.observe(0.3)
    assert swimmer.states[-1].phase == 0


def test_a_new_goal_preempts_cleanly(swimmer):
    running = []
    first = swimmer.send('forward_35', 0, running)
    spin_until(swimmer.node, lambda: running, 10.0, 'the first goal running')
    second = swimmer.send('forward_85', 1)
    old = spin_until_future(swimmer.node, first.get_result_async(), 10.0, 'first result')
    new = spin_until_future(swimmer.node, second.get_result_async(), 20.0, 'second result')
    assert old.status == GoalStatus.STATUS_ABORTED and 'preempted' in old.result.message
    assert new.status == GoalStatus.STATUS_SUCCEEDED and new.result.strokes_completed == 1


def test_a_nominal_run_has_no_watchdog_trip(swimmer):
    # Swim, idle between segments, turn, idle: gait_phase commands in every mode, so the
    # driver's watchdog must stay quiet. (A new DDS participant joining the graph can stall
    # a publisher for about 0.33 s on these wheels; none joins during this window.)
    def trips() -> int:
        swimmer.diagnostics.clear()
        spin_until(swimmer.node, lambda: 'watchdog_trips' in swimmer.diagnostics, 5.0,
                   'diagnostics')
        return int(swimmer.diagnostics['watchdog_trips'])

    before = trips()   # ready() has had answers from the driver and the gait: all matched
    estops = swimmer.diagnostics['estops']   # the module's set: an earlier test may e-stop
    for preset, strokes in (('forward_85', 2), ('turn_left_85', 1)):
        handle = swimmer.send(preset, strokes)
        spin_until_future(swimmer.node, handle.get_result_async(), 20.0, f'{preset} result')
        swimmer.observe(1.0)   # idle: commands keep coming
    assert trips() == before, swimmer.diagnostics
    assert swimmer.diagnostics['estops'] == estops


@pytest.mark.parametrize(('params', 'reason'), [
    (GaitParams(mode=GaitParams.MODE_SWIM, left_spread=4.0, right_spread=1.0, swing_amplitude=0.8,
                push_velocity=5.0, recover_velocity=2.0, glide_duration=0.3), 'outside [0, pi]'),
    (GaitParams(mode=GaitParams.MODE_SWIM, preset='no_such'), 'unknown preset'),
    (GaitParams(mode=GaitParams.MODE_SWIM, left_spread=float('nan'), right_spread=1.0,
                swing_amplitude=0.8, push_velocity=5.0, recover_velocity=2.0), 'must be finite'),
    (GaitParams(mode=GaitParams.MODE_SWIM, left_spread=1.0, right_spread=1.0,
                swing_amplitude=1e-12, push_velocity=5.0, recover_velocity=2.0),
     'push phase would last'),
    (GaitParams(mode=GaitParams.MODE_SWIM, left_spread=1.0, right_spread=1.0,
                swing_amplitude=0.8, push_velocity=1e-9, recover_velocity=2.0),
     'push phase would last'),
])
def test_bad_set_gait_is_rejected_and_changes_nothing(swimmer, params, reason):
    before = swimmer.states[-1].params
    response = swimmer.call(params)
    assert not response.success and reason in response.message
    swimmer.observe(0.3)
    assert swimmer.states[-1].params == before and swimmer.states[-1].phase == 0


def test_hold_with_zero_rates_holds_and_the_gait_keeps_running(swimmer):
    response = swimmer.call(GaitParams(mode=GaitParams.MODE_HOLD, left_spread=0.5,
                                       right_spread=0.5, swing_amplitude=0.1))
    assert response.success, response.message
    count = len(swimmer.states)
    spin_until(swimmer.node, lambda: len(swimmer.states) > count + 5, 5.0, 'gait_state goes on')
    assert swimmer.states[-1].phase == FlipperCommand.PHASE_HOLD
    swimmer.call(GaitParams(mode=GaitParams.MODE_STOP))


def test_a_swim_goal_is_validated_as_a_swim_before_acceptance(swimmer):
    goal = Swim.Goal(params=GaitParams(mode=GaitParams.MODE_HOLD, left_spread=1.0,
                                       right_spread=1.0, swing_amplitude=0.8), strokes=1)
    handle = spin_until_future(swimmer.node, swimmer.swim.send_goal_async(goal), 10.0, 'goal')
    assert not handle.accepted


def test_a_current_beyond_any_river_is_ignored_and_every_node_stays_up(swimmer, graph):
    water = swimmer.node.create_publisher(Vector3Stamped, 'water_current', 10)
    spin_until(swimmer.node, lambda: water.get_subscription_count() >= 2, 10.0, 'subscribers')
    for x in (-1e16, 1e300, -21.0):   # found by bench/fuzz.py: the estimator died on 1e16
        message = Vector3Stamped()
        message.vector.x = x
        water.publish(message)
    count = len(swimmer.states)
    swimmer.sources.clear()
    spin_until(swimmer.node, lambda: len(swimmer.states) > count + 5 and swimmer.sources,
               5.0, 'gait states and estimates still coming')
    graph.assert_healthy()
    swimmer.node.destroy_publisher(water)


def test_a_command_with_an_unknown_phase_is_counted(swimmer):
    publisher = swimmer.node.create_publisher(FlipperCommand, 'flipper/command', 10)
    spin_until(swimmer.node, lambda: publisher.get_subscription_count() > 0, 10.0, 'driver')
    swimmer.diagnostics.clear()
    spin_until(swimmer.node, lambda: 'unknown_phase_commands' in swimmer.diagnostics, 5.0, 'diag')
    before = int(swimmer.diagnostics['unknown_phase_commands'])
    for phase in (77, 255):
        publisher.publish(FlipperCommand(phase=phase))
    spin_until(swimmer.node, lambda: int(swimmer.diagnostics.get(
        'unknown_phase_commands', 0)) >= before + 2, 5.0, 'two unknown phases counted')
    swimmer.node.destroy_publisher(publisher)


def test_bad_parameter_change_is_rejected(swimmer):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client = swimmer.node.create_client(SetParameters, 'gait_phase/set_parameters')
    wait_for_service(client)
    bad = Parameter(name='default_preset', value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value='nope'))
    result = spin_until_future(swimmer.node, client.call_async(
        SetParameters.Request(parameters=[bad])), 5.0).results[0]
    assert not result.successful and 'unknown preset' in result.reason


@pytest.mark.parametrize('node', ['gait_phase', 'estimator'])
def test_use_sim_time_cannot_be_switched_at_run_time(swimmer, node):
    # With no /clock every node-clock timer would stop: the gait, then the whole set.
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    client = swimmer.node.create_client(SetParameters, f'{node}/set_parameters')
    wait_for_service(client)
    sim_time = Parameter(name='use_sim_time', value=ParameterValue(
        type=ParameterType.PARAMETER_BOOL, bool_value=True))
    [result] = spin_until_future(swimmer.node, client.call_async(
        SetParameters.Request(parameters=[sim_time])), 5.0).results
    assert not result.successful and 'fixed at start' in result.reason
    count = len(swimmer.states)
    spin_until(swimmer.node, lambda: len(swimmer.states) > count + 3, 5.0, 'gait_state on time')


def test_a_gait_on_sim_time_ticks_with_the_clock_not_the_wall(graph, probe, node_set):
    # The tick runs on the gait's control lane, on the node's clock: each 20 ms step of
    # /clock gives one command stamped on the clock, and with the clock stopped none comes.
    import time

    from rosgraph_msgs.msg import Clock

    graph.start('gait_phase', '-p', 'use_sim_time:=true', namespace='/sim_gait')
    stamps = []
    probe.create_subscription(FlipperCommand, '/sim_gait/flipper/command', lambda m: stamps.append(
        m.header.stamp.sec + m.header.stamp.nanosec * 1e-9), 200)
    clock = probe.create_publisher(Clock, '/clock', 10)
    spin_until(probe, lambda: clock.get_subscription_count() >= 1, 10.0, 'the gait on /clock')
    start_ns, period_ns = 100_000_000_000, 20_000_000
    for step in range(1, 26):   # 100.02 .. 100.50 s of /clock
        now = start_ns + step * period_ns
        clock.publish(Clock(clock=Time(sec=now // 1_000_000_000, nanosec=now % 1_000_000_000)))
        spin_until(probe, lambda now=now: stamps and stamps[-1] >= now * 1e-9 - 1e-6, 5.0,
                   f'the tick at {now * 1e-9:.2f} s of /clock')
    heard = len(stamps)
    time.sleep(0.3)   # a measurement window: the clock stands still, so must the gait
    assert len(stamps) == heard, 'the gait ticked with /clock stopped: a wall-clock timer'
    assert all(start_ns * 1e-9 <= s <= 100.5 + 1e-6 for s in stamps), stamps


def _ctl(*args: str):
    """Flipperctl through main(argv), in this process; its executable: the tests below."""
    from flipper_control.tools.flipperctl import main

    return run_main(main, '--timeout', '10', *args)


def test_flipperctl_swims_with_progress_and_reports_status(swimmer):
    swim = _ctl('swim', '2', '--preset', 'forward_35')
    assert swim.returncode == 0, swim.stderr
    assert 'stroke 2/2' in swim.stdout and '2 strokes' in swim.stdout
    status = _ctl('status')
    assert status.returncode == 0, status.stderr
    assert status.stdout.startswith('gait: IDLE') and 'connected=True' in status.stdout
    assert 'estimate: thrust' in status.stdout


def test_flipperctl_set_gait_in_degrees_and_rejections(swimmer):
    good = _ctl('set-gait', '--mode', 'hold', '--left-deg', '60', '--right-deg', '120',
                '--amplitude', '0.2')
    assert good.returncode == 0 and 'left 60 deg, right 120 deg' in good.stdout
    spin_until(swimmer.node, lambda: swimmer.mock and abs(
        swimmer.mock[-1][1]['right_spread_servo'] - math.radians(60)) < 0.02, 5.0, 'held 120 deg')
    bad = _ctl('set-gait', '--left-deg', '200')
    assert bad.returncode == 1 and 'rejected' in bad.stdout and 'outside [0, pi]' in bad.stdout
    assert _ctl('stop').returncode == 0


@pytest.mark.parametrize('strokes', ['4294967296', '-1', 'many'])
def test_flipperctl_rejects_a_stroke_count_the_goal_cannot_hold(strokes):
    from flipper_control.tools.flipperctl import main

    result = run_main(main, 'swim', strokes)   # argparse's, before any DDS
    assert result.returncode == 2 and 'argument strokes' in result.stderr, result.stderr


def test_flipperctl_estop_and_reset(swimmer):
    import subprocess

    estop = subprocess.run([shutil.which('flipperctl'), '--timeout', '10', 'estop'],
                           capture_output=True, text=True, timeout=60)   # the executable
    assert estop.returncode == 0 and 'latched' in estop.stdout
    spin_until(swimmer.node, lambda: swimmer.diagnostics.get('estop') == 'True', 5.0, 'estop')
    assert _ctl('reset-estop').returncode == 0
    spin_until(swimmer.node, lambda: swimmer.diagnostics.get('estop') == 'False', 5.0, 'reset')


def test_flipperctl_without_nodes_fails_in_one_line(tmp_path):
    import os
    import subprocess
    result = subprocess.run([shutil.which('flipperctl'), '--timeout', '1', 'start'],
                            capture_output=True, text=True, timeout=60,
                            env={**os.environ, 'ROS_DOMAIN_ID': '101'})
    assert result.returncode == 1
    assert result.stderr.strip() == ('flipperctl: error: service /flipper/start is not '
                                     'available (is bringup running?)')

