"""servo_driver: lifecycle node driving the flipper servos through a Pololu Maestro.

The rules live in hardware/driver_core.py and the port in hardware/driver_io.py (one I/O
thread); this file wires ROS to them. Callbacks only hand data to the core and wake the
I/O thread, so no callback waits for the device.
"""

from dataclasses import dataclass
import os
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, State, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from flipper_control.hardware.calibration import JOINTS, load_calibration
from flipper_control.hardware.driver_core import (
    CommandOutcome,
    DriverConfig,
    DriverCore,
    Health,
)
from flipper_control.hardware.driver_io import DriverIO
from flipper_control.hardware.errors import CalibrationError, MaestroError
from flipper_control.hardware.protocol import error_names
from flipper_control.hardware.pty_port import MOCK_LINK
from flipper_control.hardware.serial_link import BAUD_RANGE, SerialLink
from flipper_control.namespace import DRIVER_STATUS_SUFFIX
from flipper_control.nodes.common import (
    apply_realtime_priority,
    declare_executor,
    declare_realtime_priority,
    describe,
    ESTOP_REQUEST_TOPIC,
    ESTOP_SERVICE_QOS,
    ESTOP_STATE_TOPIC,
    Lane,
    LATCHED_QOS,
    port_or_mock_link,
    read_parameters,
    refuse_sim_time_change,
    robot_frame,
    run_node,
)
from flipper_control.nodes.fixed_cdr import FlatReader
from flipper_control.robot.description import BASE_FRAME
from flipper_control.yaml_file import config_dir
from flipper_interfaces_msgs.msg import FlipperCommand

AUTOSTART_RETRY_S = 1.0
LOG_THROTTLE_S = 2.0
FIRST_REPLY_TIMEOUT_S = 1.0   # on_activate: the device must answer within this
IO_STOP_MARGIN_S = 0.5
DIAGNOSTICS_PERIOD_S = 0.5
KNOWN_PHASES = frozenset(value for name, value in vars(FlipperCommand).items()
                         if name.startswith('PHASE_'))
@dataclass(frozen=True)
class DriverParameters:
    """The node's parameters as declared (names and meanings in the descriptors)."""

    port: str
    baud: int
    calibration_file: str
    device_number: int
    crc: bool
    multiple_targets: bool
    command_timeout_s: float
    feedback_rate: float
    reply_timeout_s: float
    maestro_serial_timeout_s: float
    estop_lock_timeout_s: float
    command_max_age_s: float
    park_s: float
    autostart: bool
    require_estop_lock: bool


class ServoDriver(LifecycleNode):
    def __init__(self, node_name: str = 'servo_driver', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._declare_parameters()
        declare_executor(self)
        self.params = read_parameters(self, DriverParameters)
        self.base_frame = robot_frame(self, BASE_FRAME)
        self.port = port_or_mock_link(self, self.params.port)
        # Every parameter is read-only (the safety ones too: not changeable over the network)
        # and use_sim_time is fixed at start.
        self.add_on_set_parameters_callback(refuse_sim_time_change)
        self.core: DriverCore | None = None
        self.io: DriverIO | None = None
        self.lock = threading.Lock()
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)   # safety: never sim time
        self.joint_pub = self.create_publisher(JointState, 'joint_states', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Bool, 'estop_lock', self._on_estop_lock, 10)
        self.create_service(Trigger, 'estop', self._on_estop, qos_profile=ESTOP_SERVICE_QOS)
        self.create_subscription(Bool, ESTOP_REQUEST_TOPIC, self._on_estop_request,
                                 ESTOP_SERVICE_QOS)
        self.create_service(Trigger, 'reset_estop', self._on_reset_estop,
                            qos_profile=ESTOP_SERVICE_QOS)
        self.estop_state_pub = self.create_publisher(Bool, ESTOP_STATE_TOPIC, LATCHED_QOS)
        self._estop_state_lock = threading.Lock()
        self._estop_published: bool | None = None
        self._publish_estop_state()
        self.configure_failure = ''
        self._activate_on_lock = False
        self._failed_calibration: tuple | None = None   # file_stamp at a failed load
        # Twice a second: bringup takes diagnostics as the driver's heartbeat (1 s to stall).
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._diagnostics, clock=self.steady)
        self.command_reader = FlatReader(FlipperCommand)
        self.commands = self._command_lane()
        apply_realtime_priority(self)
        if self.params.autostart:
            self._autostart_timer = self.create_timer(0.01, self._autostart_once,
                                                      clock=self.steady)

    def _declare_parameters(self) -> None:
        declare = self.declare_parameter
        declare('port', '', describe("serial device; '' = the mock's link for this namespace "
                                     f'({MOCK_LINK}[_<robot>])', True))
        declare('baud', 115200, describe('baud rate', True, int_range=BAUD_RANGE))
        declare('calibration_file', str(config_dir() / 'calibration.yaml'),
                describe('calibration YAML', True))
        declare('device_number', -1, describe(
            'Pololu protocol device number; -1 = compact protocol', True, int_range=(-1, 127)))
        declare('crc', False, describe('append the CRC-7 byte', True))
        declare('multiple_targets', True, describe(
            'one Set Multiple Targets frame (Mini Maestro); false: Set Target per channel '
            '(Micro Maestro 6)', True))
        declare('command_timeout_s', 0.25, describe(
            'no command for this long while active -> safe pose', True,
            float_range=(0.02, 10.0)))
        declare('feedback_rate', 20.0, describe(
            'joint_states rate (Hz): Get Position of every joint in one exchange', True,
            float_range=(0.1, 200.0)))
        declare('reply_timeout_s', 0.05, describe(
            'a feedback exchange not answered within this counts as a timeout', True,
            float_range=(0.005, 1.0)))
        declare('maestro_serial_timeout_s', 0.0, describe(
            'the serial timeout set on the Maestro itself (Control Center, Serial Settings): '
            'it sends the servos home if the host goes quiet; the serial protocol cannot read '
            'it, so say it here; 0 = not set', True, float_range=(0.0, 60.0)))
        declare('estop_lock_timeout_s', 0.5, describe(
            'silence on estop_lock beyond this, once a publisher was seen, engages the e-stop',
            True, float_range=(0.05, 60.0)))
        declare('command_max_age_s', 1.0, describe(
            'a flipper/command stamped further than this from the driver clock is rejected '
            '(unstamped commands are accepted)', True, float_range=(0.01, 3600.0)))
        declare('park_s', 0.5, describe(
            'deactivate / shutdown: hold the safe pose this long, then stop pulses', True,
            float_range=(0.0, 5.0)))
        declare_realtime_priority(self)
        declare('require_estop_lock', self.get_parameter('port').value != '', describe(
            'refuse activation, so pulses, until an estop_lock (flipperctl deadman) is heard; '
            "default true with a real port, false on the mock (port '')", True))
        declare('autostart', False, describe(
            'configure and activate at start, retrying configure every second until it works',
            True))

    def _autostart_once(self) -> None:
        """Configure and activate; on failure stay unconfigured and retry (port may appear).

        A calibration that failed to load is tried again only once its file changes (or on
        a configure request); an activation held back by require_estop_lock, when the lock
        is heard.
        """
        if self._autostart_timer is None:   # an events executor's queued tick, after destroy
            return
        self.destroy_timer(self._autostart_timer)
        self._autostart_timer = None
        if (self._failed_calibration is not None
                and file_stamp(self.params.calibration_file) == self._failed_calibration):
            self._retry_autostart()
            return
        if self.trigger_configure() == TransitionCallbackReturn.SUCCESS:
            self._activate_or_retry()
            return
        self._retry_autostart()

    def _activate_or_retry(self) -> None:
        if self.trigger_activate() == TransitionCallbackReturn.SUCCESS:
            return
        if self.core is not None and self.core.waiting_for_lock:
            self._activate_on_lock = True
        else:   # the device did not answer: on_error closed the port (core None)
            self._retry_autostart()

    def _retry_autostart(self) -> None:
        self._autostart_timer = self.create_timer(AUTOSTART_RETRY_S, self._autostart_once,
                                                  clock=self.steady)

    def _config(self) -> DriverConfig:
        device = self.params.device_number
        return DriverConfig(
            command_timeout_s=self.params.command_timeout_s,
            estop_lock_timeout_s=self.params.estop_lock_timeout_s, park_s=self.params.park_s,
            command_max_age_s=self.params.command_max_age_s,
            device=None if device < 0 else device, crc=self.params.crc,
            multiple_targets=self.params.multiple_targets,
            require_estop_lock=self.params.require_estop_lock)

    # Lifecycle transitions (ros2_control's hardware pattern).
    def _command_lane(self) -> Lane:
        """Take commands on a thread of their own, which writes each frame itself.

        Neither this node's executor (its many entities) nor the I/O thread is on the command
        path (docs/benchmarks.md, "The command path at the wire").
        """
        lane = Lane(self, 'commands')
        lane.subscribe(FlipperCommand, 'flipper/command', self._on_command_cdr, 10, raw=True)
        return lane.start()

    def _on_command_cdr(self, data: bytes) -> None:
        """Read a command's bytes (FlatReader: half of rclpy's take, docs/benchmarks.md)."""
        try:
            message = self.command_reader.read(data)
        except ValueError as error:   # a raw publisher's bytes; DDS matched the type name
            with self.lock:
                if self.core is not None:
                    self.core.counters.rejected_commands += 1
            self.get_logger().warn(f'flipper/command rejected: {error}',
                                   throttle_duration_sec=LOG_THROTTLE_S)
            return
        self._on_command(message)

    def on_configure(self, state: State) -> TransitionCallbackReturn:
        if self.commands.closed:   # finish() closed it: an error, then a new configure
            self.commands = self._command_lane()
        link = SerialLink(self.port, self.params.baud)
        calibration_stamp = file_stamp(self.params.calibration_file)
        try:
            calibration = load_calibration(self.params.calibration_file)
            self._failed_calibration = None
            link.open()
        except (CalibrationError, MaestroError) as error:
            if isinstance(error, CalibrationError):
                self._failed_calibration = calibration_stamp
            if str(error) != self.configure_failure:   # said once, not at every retry
                self.get_logger().error(f'configure failed: {error}' + (
                    ' (tried again when the file changes)' if isinstance(
                        error, CalibrationError) and self.params.autostart else ''))
            self.configure_failure = str(error)
            return TransitionCallbackReturn.FAILURE
        self.configure_failure = ''
        self._check_serial_timeout()
        self.core = DriverCore(calibration, self._config())
        self.core.connected_at(time.monotonic())
        self.io = DriverIO(self.core, link, self.lock, 1.0 / self.params.feedback_rate,
                           self.params.reply_timeout_s, self._publish_joints, self._log)
        self.io.start()
        self.get_logger().info(f'configured on {link.port}')
        return TransitionCallbackReturn.SUCCESS

    def _check_serial_timeout(self) -> None:
        """Feedback exchanges keep the Maestro's own timeout from firing: say if too rare."""
        timeout = self.params.maestro_serial_timeout_s
        period = 1.0 / self.params.feedback_rate
        if timeout and period > timeout / 2:
            self.get_logger().warn(
                f'feedback every {period:g} s is too rare for the Maestro serial timeout of '
                f'{timeout:g} s: raise feedback_rate above {2 / timeout:g} Hz')
        elif not timeout:
            self.get_logger().info('maestro_serial_timeout_s is 0: if this host dies, the '
                                   'Maestro holds its last pulses (docs/hardware.md)')

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        asked = time.monotonic()   # a reply to a query sent from now on, not one in flight
        if not self.io.wait_until(lambda: self.io.answered_query_at >= asked,
                                  FIRST_REPLY_TIMEOUT_S):
            self.get_logger().error(f'activate failed: the device on {self.io.link.port} did '
                                    f'not answer within {FIRST_REPLY_TIMEOUT_S:g} s')
            return TransitionCallbackReturn.ERROR
        with self.lock:
            refusal = self.core.activate()
        if refusal:
            self.get_logger().error(f'activate refused: {refusal}')
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info('active: accepting flipper/command')
        self._diagnostics()   # a state change is on /diagnostics at once, not at the next tick
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        self._park_and_wait()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        self._close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        self.finish()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: State) -> TransitionCallbackReturn:
        """Safe pose if the port is alive, then pulses off, port closed -> unconfigured."""
        self.get_logger().error('error processing: parking, stopping pulses, closing the port')
        self.finish()
        return TransitionCallbackReturn.SUCCESS

    def destroy_node(self) -> None:
        """Destroy the lifecycle state machine too, at once.

        rclpy 7.1's LifecycleNode leaves it to garbage collection, and it keeps the rcl node
        alive with its /rosout registration: a driver of the same name built after this one
        in the process (the test rig, a container) then logged nowhere.
        """
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()

    def finish(self) -> None:
        """Park, then stop pulses and close the port, on any exit (Ctrl-C included)."""
        self.commands.close()   # no command after the park
        if self.core is not None:
            self._park_and_wait()
        self._close()

    def _park_and_wait(self) -> None:
        if self.core is None or self.io is None:
            return
        with self.lock:
            self.core.park(time.monotonic())
        self.io.wake()
        wait_s = self.core.config.park_s + IO_STOP_MARGIN_S
        if self.io.alive and self.core.connected and not self.io.wait_until(
                lambda: self.core.parked, wait_s):
            self.get_logger().warn(f'pulses-off not confirmed within {wait_s:g} s')

    def _close(self) -> None:
        if self.io is not None:
            self.io.stop()
            self.io.link.close()
        self.core = self.io = None

    # Commands and safety.
    def _on_command(self, message: FlipperCommand) -> None:
        """On the command thread: core and io are taken once (a cleanup may clear them)."""
        core, io = self.core, self.io
        if core is None or io is None:
            return
        stamp = message.header.stamp
        age = None if stamp.sec == 0 and stamp.nanosec == 0 else (
            self.get_clock().now().nanoseconds * 1e-9 - (stamp.sec + stamp.nanosec * 1e-9))
        values = (message.left.spread_angle, message.left.swing_angle,
                  message.right.spread_angle, message.right.swing_angle)
        with self.lock:
            outcome, clamped = core.command(values, time.monotonic(), age)
            unknown_phase = message.phase not in KNOWN_PHASES
            core.counters.unknown_phase_commands += unknown_phase
        if unknown_phase:
            self.get_logger().warn(f'flipper/command with unknown phase {message.phase} (counted '
                                   'in diagnostics); a publisher of another interface version?',
                                   throttle_duration_sec=LOG_THROTTLE_S)
        if outcome == CommandOutcome.ACCEPTED:
            if not io.write_now():   # on this thread: no hand-over to the I/O thread
                io.wake()
            if clamped:
                self.get_logger().warn(f'clamped {", ".join(clamped)} to the calibrated range',
                                       throttle_duration_sec=LOG_THROTTLE_S)
        elif outcome == CommandOutcome.REJECTED:
            self.get_logger().warn('rejected flipper/command with NaN or inf; keeping the last '
                                   'target', throttle_duration_sec=LOG_THROTTLE_S)
        elif outcome == CommandOutcome.STALE:
            self.get_logger().warn(
                f'rejected flipper/command stamped {age:+.3f} s from the driver clock '
                f'(command_max_age_s); check the clocks and use_sim_time',
                throttle_duration_sec=LOG_THROTTLE_S)

    def _engage_estop(self, why: str) -> None:
        if self.core is None:
            return
        with self.lock:
            engaged = self.core.estop(why)
        self.io.wake()
        self._publish_estop_state()
        if engaged:
            self.get_logger().error(f'E-STOP engaged ({why}): no pulses until reset_estop')

    def _on_estop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.core is None:
            response.success, response.message = False, 'not configured: no pulses are sent'
            return response
        self._engage_estop('estop service')
        self._diagnostics()   # at once, not at the next tick
        response.success, response.message = True, 'e-stop latched: pulses off'
        return response

    def _on_estop_request(self, message: Bool) -> None:
        if message.data:
            self._engage_estop(f'true on {ESTOP_REQUEST_TOPIC}')
            self._diagnostics()

    def _on_reset_estop(self, request: Trigger.Request,
                        response: Trigger.Response) -> Trigger.Response:
        if self.core is None:
            response.success, response.message = False, 'not configured'
            return response
        with self.lock:
            response.success, response.message = self.core.reset_estop(time.monotonic())
        self._diagnostics()   # publishes estop_state too
        if response.success:
            self.io.rules_changed()   # the silence rule of estop_lock applies again
            self.get_logger().info(response.message)
        else:
            self.get_logger().warn(response.message)
        return response

    def _on_estop_lock(self, message: Bool) -> None:
        if self.core is None:
            return
        with self.lock:
            engaged = self.core.lock(message.data, time.monotonic())
        if engaged:
            self.io.wake()
            self._publish_estop_state()
            self.get_logger().error('E-STOP engaged (estop_lock true): no pulses until '
                                    'reset_estop')
            return
        self.io.rules_changed()   # the first message arms the silence rule
        if self._activate_on_lock:   # autostart held back by require_estop_lock
            self._activate_on_lock = False
            self.get_logger().info('estop_lock heard: activating')
            self._activate_or_retry()

    def _publish_estop_state(self) -> None:
        """Publish the latch on estop_state when it changed (from any thread)."""
        with self._estop_state_lock:
            with self.lock:
                estopped = self.core is not None and self.core.estopped
            if estopped != self._estop_published:
                self._estop_published = estopped
                self.estop_state_pub.publish(Bool(data=estopped))

    # Feedback and diagnostics.
    def _publish_joints(self, angles: dict[str, float]) -> None:
        """From the I/O thread, as the reply arrives: the stamp is the arrival time."""
        if not self.context.ok():
            return   # shutting down: the I/O thread still parks, nobody listens
        message = JointState(name=list(JOINTS), position=[angles[n] for n in JOINTS])
        message.header.stamp = self.get_clock().now().to_msg()
        message.header.frame_id = self.base_frame
        try:
            self.joint_pub.publish(message)
        except RCLError:
            pass     # the context shut down between the check and the publish

    def _log(self, level: str, text: str) -> None:
        """Log for the I/O thread (rclpy fixes one severity per call site, hence four).

        'event' is a safety state change (e-stop, watchdog): rare, so never throttled, which
        a shared throttled call site would do to the second event within LOG_THROTTLE_S.
        """
        logger = self.get_logger()
        if level == 'error':
            logger.error(text, throttle_duration_sec=LOG_THROTTLE_S)
        elif level == 'warn':
            logger.warn(text, throttle_duration_sec=LOG_THROTTLE_S)
        elif level == 'event':
            logger.warn(text)
            self._publish_estop_state()   # e.g. estop_lock went silent
        else:
            logger.info(text)

    def _diagnostics(self) -> None:
        self._publish_estop_state()   # any path the calls above missed, within 0.5 s
        status = DiagnosticStatus(name=self.get_fully_qualified_name() + DRIVER_STATUS_SUFFIX,
                                  hardware_id=f'pololu_maestro@{self.port}')
        values = self._diagnostic_values(status)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        array.header.frame_id = self.base_frame
        self.diag_pub.publish(array)

    def _diagnostic_values(self, status: DiagnosticStatus) -> dict:
        core = self.core
        if core is None:
            status.level, status.message = ((DiagnosticStatus.ERROR, f'cannot configure: '
                                             f'{self.configure_failure}') if self.configure_failure
                                            else (DiagnosticStatus.WARN, 'unconfigured'))
            return {'connected': False, 'active': False, 'estop': False}
        with self.lock:
            level, status.message = core.health(time.monotonic())
            errors, core.maestro_errors = core.maestro_errors, 0
            latencies = np.array(core.latencies_ms)
            values = {'connected': core.connected, 'active': core.active,
                      'maestro_serial_timeout_s': self.params.maestro_serial_timeout_s,
                      'estop': core.estopped, 'estop_reason': core.estop_reason or 'none',
                      'estop_lock': core.lock_state(time.monotonic()), 'state': core.state.value,
                      'reconnects': self.io.link.reconnects,
                      'maestro_errors': ','.join(error_names(errors)) or 'none',
                      **vars(core.counters)}
        if self.io.failure is not None:
            level, status.message = Health.ERROR, f'I/O thread died: {self.io.failure}'
        status.level = bytes((int(level),))
        if latencies.size:
            p50, p99 = np.percentile(latencies, [50, 99])
            values['command_latency_p50_ms'] = f'{p50:.3f}'
            values['command_latency_p99_ms'] = f'{p99:.3f}'
            values['command_latency_max_ms'] = f'{latencies.max():.3f}'
        return values


def file_stamp(path: str) -> tuple | None:
    """Identify a file's version (inode, size, mtime); None if it cannot be read."""
    try:
        status = os.stat(path)
    except OSError:
        return None
    return status.st_ino, status.st_size, status.st_mtime_ns


def main(args: list[str] | None = None) -> int:
    return run_node(ServoDriver, args)


if __name__ == '__main__':
    sys.exit(main())
