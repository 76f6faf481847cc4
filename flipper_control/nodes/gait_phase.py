"""gait_phase: the push / glide / recover gait on the node clock -> flipper/command."""

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
import math
import sys
import threading
import time

from geometry_msgs.msg import Twist, Vector3Stamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from flipper_control.gait.errors import GaitError
from flipper_control.gait.machine import ESTOPPED_REFUSAL, GaitMachine
from flipper_control.gait.params import (
    apply_limits,
    Gait,
    GaitLimits,
    load_presets,
    MODE_STOP,
    MODE_SWIM,
    resolve,
)
from flipper_control.gait.steering import adapt_to_current, TWIST_DEADBAND, TwistMap
from flipper_control.hardware.calibration import load_calibration
from flipper_control.hardware.errors import CalibrationError
from flipper_control.hardware.realtime import normal_scheduling
from flipper_control.model.errors import ModelError
from flipper_control.model.geometry import load_geometry
from flipper_control.model.stroke import predict_swim
from flipper_control.nodes.common import (
    apply_realtime_priority,
    ConfigurationError,
    declare_realtime_priority,
    describe,
    ESTOP_STATE_TOPIC,
    GEOMETRY_OVERLAY_HELP,
    Lane,
    LATCHED_QOS,
    read_parameters,
    refuse_sim_time_change,
    robot_frame,
    run_node,
)
from flipper_control.nodes.conversions import (
    gait_from_msg,
    gait_to_msg,
    side_to_msg,
    water_speed_from_msg,
)
from flipper_control.phases import Phase
from flipper_control.robot.description import BASE_FRAME
from flipper_control.yaml_file import config_dir
from flipper_interfaces_msgs.action import Swim
from flipper_interfaces_msgs.msg import FlipperCommand, GaitState
from flipper_interfaces_msgs.srv import SetGait

# Strokes predicted from rest for a goal: its own count, as long as that is at most
# PREDICTED_SWIM_S of swimming (beyond: the last pace), and at least MIN_PREDICTED_STROKES.
# The prediction is Python on a 1 ms grid (about 1 ms per second of swim) sharing the GIL
# with the control timer, so its cost is bounded by swim time, not by stroke count.
PREDICTED_SWIM_S = 20.0
MIN_PREDICTED_STROKES = 3
SWIM_RESULT_KEPT_S = 60
STATE_HISTORY_DEPTH = 130   # 10 s of 10 Hz states and 3 phase changes per second
# Every action client subscribes to the action's feedback. With none for this long (after
# DDS drops a dead client: its lease, 3 s in config/fastdds_profile.xml) the running Swim
# goal's client is gone (SIGKILL, a lost link): the robot parks and the goal aborts.
SWIM_CLIENT_GONE_S = 1.0
CLIENT_CHECK_PERIOD_S = 0.25
MID_STROKE = (Phase.GLIDE, Phase.RECOVER)   # not logged (each line is also a /rosout publish)


@dataclass(frozen=True)
class GaitParameters:
    """The node's parameters as declared (names and meanings in the descriptors)."""

    rate: float
    state_rate: float
    presets_file: str
    calibration_file: str
    geometry_file: str
    geometry_overlay: str
    default_preset: str


class GaitPhase(Node):
    def __init__(self, node_name: str = 'gait_phase', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.add_on_set_parameters_callback(refuse_sim_time_change)
        config = config_dir()
        self.declare_parameter('rate', 50.0, describe('flipper/command rate (Hz)', True,
                                                      float_range=(1.0, 500.0)))
        self.declare_parameter('state_rate', 10.0, describe('flipper/gait_state rate (Hz)', True,
                                                            float_range=(0.5, 100.0)))
        self.declare_parameter('presets_file', str(config / 'gaits.yaml'),
                               describe('gait presets YAML', True))
        self.declare_parameter('calibration_file', str(config / 'calibration.yaml'),
                               describe('calibration YAML: swing speed and travel limits', True))
        self.declare_parameter('geometry_file', '', describe('model geometry YAML; empty = '
                                                             'config/flipper_geometry.yaml', True))
        self.declare_parameter('geometry_overlay', '', describe(GEOMETRY_OVERLAY_HELP, True))
        self.declare_parameter('default_preset', 'forward_85', describe(
            'preset used by flipper/start and cmd_vel before any set_gait'))
        declare_realtime_priority(self)
        self.params = read_parameters(self, GaitParameters)
        # Before any thread of ours: the lane inherits SCHED_FIFO, the predictor drops it.
        apply_realtime_priority(self)
        self.base_frame = robot_frame(self, BASE_FRAME)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._load_config()
        self.machine = GaitMachine()
        self.requested = self._limited(self.presets[self.params.default_preset])
        self.water_speed = 0.0
        self.water_note = ''
        self.active_goal = None
        self.estops = 0         # e-stops heard: a goal running across one is aborted
        # After an e-stop cmd_vel needs a zero twist before it moves the robot again: a held
        # stick (or a queued message) must not restart motion after the reset.
        self.cmd_vel_armed = True
        self.rejected_inputs = 0   # cmd_vel / water_current that made no valid gait
        # The machine is stepped on the control lane and changed by the executor's callbacks.
        self.lock = threading.RLock()
        self._wakeup = Future()   # the Swim goal's coroutine awaits it (_wake_goal)
        self._goal_events = 0
        # The stroke model takes ~0.1 s: never on the control timer's thread of work, and
        # never at SCHED_FIFO (realtime_priority), where it would hold a core from the rest.
        self._predictor = ThreadPoolExecutor(max_workers=1, initializer=normal_scheduling)
        self._twist_map = self._predictor.submit(TwistMap.build, self.geometry, self.requested,
                                                 self.limits)
        self._command = FlipperCommand()   # refilled at every tick (a publish serializes it)
        self._command.header.frame_id = self.base_frame
        self.command_pub = self.create_publisher(FlipperCommand, 'flipper/command', 10)
        # Every phase change is a GaitState: a reliable reader that falls behind under load
        # must not lose one to a short history (a PUSH lasts 0.15 s), so keep 10 s of them.
        self.state_pub = self.create_publisher(GaitState, 'flipper/gait_state',
                                               STATE_HISTORY_DEPTH)
        self.create_service(SetGait, 'flipper/set_gait', self._on_set_gait)
        self.create_service(Trigger, 'flipper/start', self._on_start)
        self.create_service(Trigger, 'flipper/stop', self._on_stop)
        self.create_subscription(Twist, 'cmd_vel', self._on_cmd_vel, 10)
        self.create_subscription(Vector3Stamped, 'water_current', self._on_water, 10)
        self.create_subscription(Bool, ESTOP_STATE_TOPIC, self._on_estop_state, LATCHED_QOS)
        # Results kept 60 s, not rclpy's 900: every kept goal is in each status message, and
        # thousands of them (bench/fuzz.py) slowed goal responses beyond 5 s.
        self.swim_server = ActionServer(
            self, Swim, 'flipper/swim', execute_callback=self._execute_swim,
            goal_callback=self._on_goal, cancel_callback=lambda _: CancelResponse.ACCEPT,
            result_timeout=SWIM_RESULT_KEPT_S)
        self._last_output = None   # (output, stamp) of the last tick
        # The tick and the state on a lane of their own: the executor of the services, the
        # Swim action and the parameters is not woken at every tick (docs/benchmarks.md).
        self.control = Lane(self, 'control')
        self.control.timer(1.0 / self.params.rate, self._tick)
        self.control.timer(1.0 / self.params.state_rate, self._publish_state)
        self._swim_feedback = self.resolve_topic_name('flipper/swim') + '/_action/feedback'
        self._client_missing_since: float | None = None
        self.goal_client_gone = False
        self.create_timer(CLIENT_CHECK_PERIOD_S, self._check_goal_client,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.control.start()

    def destroy_node(self) -> None:
        """Destroy the Swim action server and the predictor's thread with the node.

        rclpy's destroy_node leaves waitables to garbage collection, and the action server
        keeps the rcl node alive with its /rosout registration until then (servo_driver's
        lifecycle state machine did the same).
        """
        self.control.close()
        self.swim_server.destroy()
        self._predictor.shutdown(wait=False, cancel_futures=True)
        super().destroy_node()

    def _load_config(self) -> None:
        try:
            self.presets = load_presets(self.params.presets_file)
            calibration = load_calibration(self.params.calibration_file)
            self.geometry = load_geometry(self.params.geometry_file or None,
                                          self.params.geometry_overlay or None)
        except (GaitError, CalibrationError, ModelError) as error:
            raise ConfigurationError(str(error)) from error
        if self.params.default_preset not in self.presets:
            raise ConfigurationError(f'default_preset {self.params.default_preset!r} is not in '
                                     f'{self.params.presets_file}')
        swings = [calibration.joints[n] for n in ('left_swing', 'right_swing')]
        self.limits = GaitLimits(
            max_swing_velocity=min(j.max_velocity_rad_s for j in swings),
            max_swing_amplitude=min(j.angle_max_rad - j.angle_min_rad for j in swings))

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == 'default_preset' and parameter.value not in self.presets:
                known = ', '.join(sorted(self.presets))
                return SetParametersResult(successful=False, reason=(
                    f'unknown preset {parameter.value!r}; known: {known}'))
        changed = {p.name: p.value for p in parameters if p.name == 'default_preset'}
        self.params = replace(self.params, **changed)
        return SetParametersResult(successful=True)

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _limited(self, gait: Gait) -> Gait:
        applied, notes = apply_limits(gait, self.limits)
        for note in notes:
            self.get_logger().warn(note)
        return applied

    def _apply(self, gait: Gait, strokes: int | None = None) -> Gait:
        """Resolve, validate, limit and hand a gait to the machine; raise GaitError if bad.

        strokes None steers: a running swim (a Swim goal's too) keeps its stroke bound.
        """
        with self.lock:
            if gait.mode == MODE_STOP and not gait.preset:   # a stop needs no valid swim fields
                self.machine.request_stop(self.now())
                return self.machine.gait.with_values(mode=MODE_STOP)
            self.machine.check_allowed(gait)
            applied = self._limited(resolve(gait, self.presets))
            if applied.mode != MODE_STOP:
                self.requested = applied
            in_force, self.water_note = adapt_to_current(applied, self.water_speed,
                                                         self.geometry, self.limits)
            if self.water_note:
                self.get_logger().warn(self.water_note)
            self.machine.set_gait(in_force, self.now(), strokes)
            return in_force

    # Operator interfaces.
    def _on_set_gait(self, request: SetGait.Request,
                     response: SetGait.Response) -> SetGait.Response:
        try:
            applied = self._apply(gait_from_msg(request.params))
        except GaitError as error:
            response.success, response.message = False, str(error)
            response.applied = gait_to_msg(self.machine.gait)
            self.get_logger().warn(f'set_gait rejected: {error}')
            return response
        response.success = True
        response.message = self.water_note or 'applied'
        response.applied = gait_to_msg(applied)
        return response

    def _on_start(self, request, response: Trigger.Response) -> Trigger.Response:
        try:
            self._apply(self.requested.with_values(mode=MODE_SWIM))
        except GaitError as error:
            response.success, response.message = False, str(error)
            return response
        name = self.requested.preset or 'custom'
        response.success, response.message = True, f'swimming ({name})'
        return response

    def _on_stop(self, request, response: Trigger.Response) -> Trigger.Response:
        with self.lock:
            self.machine.request_stop(self.now())
        response.success, response.message = True, 'stopping at the next safe point, then parking'
        return response

    def _on_cmd_vel(self, message: Twist) -> None:
        values = (message.linear.x, message.angular.z)
        if not all(math.isfinite(v) for v in values):
            self.rejected_inputs += 1
            self.get_logger().warn(f'cmd_vel with NaN/inf ignored ({self.rejected_inputs} so far)',
                                   throttle_duration_sec=2.0)
            return
        if message.linear.x < -TWIST_DEADBAND:
            self.rejected_inputs += 1
            self.get_logger().warn(f'cmd_vel rejected ({self.rejected_inputs} so far): linear.x '
                                   f'{message.linear.x:g} m/s, but the robot swims forward only '
                                   '(a zero twist stops)', throttle_duration_sec=2.0)
            return
        if abs(values[0]) < TWIST_DEADBAND and abs(values[1]) < TWIST_DEADBAND:
            self.cmd_vel_armed = True
        elif not self.cmd_vel_armed and not self.machine.estopped:
            self.rejected_inputs += 1
            self.get_logger().warn(f'cmd_vel rejected ({self.rejected_inputs} so far): after an '
                                   'e-stop, send a zero twist before moving again',
                                   throttle_duration_sec=2.0)
            return
        if not self._twist_map.done():
            self.get_logger().warn('cmd_vel ignored: the model tables are still being built',
                                   throttle_duration_sec=2.0)
            return
        self._apply_or_reject('cmd_vel', self._twist_map.result().gait_for(self.requested,
                                                                           *values))

    def _on_water(self, message: Vector3Stamped) -> None:
        speed, problem = water_speed_from_msg(message, self.base_frame)
        if speed is None:
            self.rejected_inputs += 1
            self.get_logger().warn(f'water_current ignored: {problem} '
                                   f'({self.rejected_inputs} so far)',
                                   throttle_duration_sec=2.0)
            return
        changed = (speed > 0) != (self.water_speed > 0) or abs(speed - self.water_speed) > 0.01
        self.water_speed = speed
        if changed and self.machine.swimming:
            self._apply_or_reject('water_current', self.requested)

    def _on_estop_state(self, message: Bool) -> None:
        """Stop at once on an e-stop; after the reset stay idle (ISO 13850: no restart)."""
        with self.lock:
            self._take_estop_state(message.data)

    def _take_estop_state(self, engaged: bool) -> None:
        if engaged == self.machine.estopped:
            return
        if engaged:
            self.estops += 1
            self.cmd_vel_armed = False
            self.machine.estop()
            self._wake_goal()   # it aborts
            self.get_logger().error('e-stop engaged: gait stopped; after reset_estop it stays '
                                    'idle until a new start or goal')
        else:
            self.machine.reset_estop()
            self.get_logger().info('e-stop reset: idle until a new start or goal')

    def _apply_or_reject(self, source: str, gait: Gait) -> None:
        """Apply a gait a topic asked for; a bad one is logged and counted, never raised."""
        try:
            self._apply(gait)
        except GaitError as error:
            self.rejected_inputs += 1
            self.get_logger().warn(f'{source} rejected ({self.rejected_inputs} so far): {error}',
                                   throttle_duration_sec=2.0)

    # Swim action: the coroutine waits on a future the control lane completes.
    def _wake_goal(self) -> None:
        """Wake the Swim goal's coroutine (the lock held); it reads the machine when it runs.

        Counted, so that a change while the coroutine is busy is not lost. With a goal
        running, the executor is woken: the lane's tick is not one of its entities.
        """
        self._goal_events += 1
        if not self._wakeup.done():
            self._wakeup.set_result(True)
        executor = self.executor
        if executor is not None and self.active_goal is not None:
            executor.wake()

    @staticmethod
    def _goal_gait(goal: Swim.Goal) -> Gait:
        """Return the gait of a Swim goal: always a swim, whatever mode its params carry."""
        return gait_from_msg(goal.params).with_values(mode=MODE_SWIM)

    def _on_goal(self, goal_request: Swim.Goal) -> GoalResponse:
        if self.machine.estopped:
            self.get_logger().warn(f'swim goal rejected: {ESTOPPED_REFUSAL}')
            return GoalResponse.REJECT
        try:
            self._limited(resolve(self._goal_gait(goal_request), self.presets))
        except GaitError as error:
            self.get_logger().warn(f'swim goal rejected: {error}')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute_swim(self, goal_handle) -> Swim.Result:
        self.active_goal = goal_handle   # a newer goal preempts this one
        self.goal_client_gone, self._client_missing_since = False, None
        estops_before = self.estops
        goal = goal_handle.request
        result = Swim.Result()
        try:
            gait = self._apply(self._goal_gait(goal), goal.strokes)
        except GaitError as error:   # validated on acceptance; the config may have changed since
            self.active_goal = None
            result.message = f'rejected: {error}'
            goal_handle.abort()
            return result
        prediction = self._predictor.submit(predict_swim, self.geometry, gait,
                                            _predicted_strokes(gait, goal.strokes))
        cancelling, seen = False, self._goal_events
        while True:
            with self.lock:   # shared with a goal this one preempts, so never replaced pending
                if self._goal_events == seen and self._wakeup.done():
                    self._wakeup = Future()
                wakeup = self._wakeup if self._goal_events == seen else None
            if wakeup is not None:   # else a change came while this one was busy
                await wakeup
            with self.lock:
                seen = self._goal_events
                outcome, cancelling = self._follow_goal(goal_handle, result, prediction,
                                                        estops_before, cancelling)
            if outcome is not None:
                return outcome

    def _follow_goal(self, goal_handle, result: Swim.Result, prediction, estops_before: int,
                     cancelling: bool) -> tuple[Swim.Result | None, bool]:
        """One wake-up of a Swim goal (the lock held): (its result if it ended, cancelling)."""
        done = self.machine.strokes_done
        predicted = prediction.result().distance_after(done) if prediction.done() else 0.0
        result.strokes_completed, result.predicted_distance = done, predicted
        if self.active_goal is not goal_handle:
            result.message = 'preempted by a newer goal'
            goal_handle.abort()
            return result, cancelling
        if self.estops != estops_before:
            self.active_goal = None
            result.message = f'aborted: e-stop engaged after {done} strokes'
            goal_handle.abort()
            return result, cancelling
        if (goal_handle.is_cancel_requested or self.goal_client_gone) and not cancelling:
            cancelling = True
            self.machine.request_stop(self.now())
        goal_handle.publish_feedback(Swim.Feedback(
            stroke=self.machine.stroke, phase=self.machine.phase,
            predicted_distance=result.predicted_distance))
        if self.machine.phase != Phase.IDLE:
            return None, cancelling
        self.active_goal = None
        if self.goal_client_gone:
            self.goal_client_gone = False
            result.message = (f'aborted: its client left (no subscriber on the Swim feedback '
                              f'for {SWIM_CLIENT_GONE_S:g} s); parked at a safe point')
            goal_handle.abort()
        elif cancelling:
            result.message = 'cancelled: parked at a safe point'
            goal_handle.canceled()
        else:
            result.message = f'{done} strokes done'
            goal_handle.succeed()
        return result, cancelling

    def _check_goal_client(self) -> None:
        """Stop a Swim goal whose client has left the graph (see SWIM_CLIENT_GONE_S)."""
        if self.active_goal is None or self.goal_client_gone or \
                self.count_subscribers(self._swim_feedback) > 0:
            self._client_missing_since = None
            return
        now = time.monotonic()
        if self._client_missing_since is None:
            self._client_missing_since = now
        elif now - self._client_missing_since >= SWIM_CLIENT_GONE_S:
            self.goal_client_gone = True
            self.get_logger().warn(f"the Swim goal's client left (no feedback subscriber for "
                                   f'{SWIM_CLIENT_GONE_S:g} s): parking at a safe point')
            with self.lock:
                self._wake_goal()

    # Control loop.
    def _tick(self) -> None:
        """On the control lane: step the machine, publish the command, wake a Swim goal.

        The command and a phase change's state carry the instant the machine was stepped
        to, not when they were published: a wait for the GIL between the two (the goal's
        prediction runs beside) must not move a phase boundary.
        """
        stamp = self.get_clock().now()
        with self.lock:
            output = self.machine.step(stamp.nanoseconds * 1e-9)
        message = self._command
        message.phase, message.stroke = output.phase, output.stroke
        side_to_msg(output.left, message.left)
        side_to_msg(output.right, message.right)
        message.header.stamp = stamp.to_msg()
        self.command_pub.publish(message)
        self._last_output = output, message.header.stamp
        if output.phase_changed:
            # Debug: rclpy's logger reads its caller's source line at every call (7 % of the
            # node in py-spy at one line a stroke); every phase is on gait_state.
            if output.phase not in MID_STROKE:
                self.get_logger().debug(f'stroke {output.stroke}: {Phase(output.phase).name}')
            self._publish_state()
        # After the state: a client hears gait_state's phase before the goal's feedback.
        with self.lock:
            if output.phase_changed or (self.active_goal is not None
                                        and self.active_goal.is_cancel_requested):
                self._wake_goal()

    def _publish_state(self) -> None:
        """Publish the machine's state as of the last tick, stamped with that tick's instant."""
        if self._last_output is None:
            return
        output, stamp = self._last_output
        state = GaitState(mode=self.machine.gait.mode if output.phase else MODE_STOP,
                          phase=output.phase, stroke=output.stroke,
                          phase_elapsed=output.phase_elapsed,
                          phase_duration=output.phase_duration,
                          params=gait_to_msg(self.machine.gait))
        state.header.stamp = stamp
        state.header.frame_id = self.base_frame
        self.state_pub.publish(state)


def _predicted_strokes(gait, strokes: int) -> int:
    """How many strokes to predict from rest for a goal of strokes (0 = until cancelled)."""
    affordable = max(MIN_PREDICTED_STROKES, int(PREDICTED_SWIM_S / sum(gait.durations)))
    return min(strokes, affordable) if strokes else affordable


def main(args: list[str] | None = None) -> int:
    return run_node(GaitPhase, args)


if __name__ == '__main__':
    sys.exit(main())
