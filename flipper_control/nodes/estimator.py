"""estimator: the flipper model applied to commanded and measured angles -> flipper/estimate."""

from dataclasses import dataclass
import math
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from flipper_control.hardware.calibration import JOINTS
from flipper_control.model.body import SwimmingBody
from flipper_control.model.errors import ModelError
from flipper_control.model.estimate import (
    estimate_pair,
    FlipperPairEstimate,
    table_estimate_pair,
)
from flipper_control.model.evaluate import ModelTable
from flipper_control.model.geometry import load_geometry
from flipper_control.model.kinematics import servo_from_spread, SIDES
from flipper_control.namespace import ESTIMATOR_STATUS_SUFFIX
from flipper_control.nodes.common import (
    ConfigurationError,
    describe,
    GEOMETRY_OVERLAY_HELP,
    polled_node,
    read_parameters,
    refuse_sim_time_change,
    robot_frame,
    run_node,
    take_all,
)
from flipper_control.nodes.conversions import water_speed_from_msg
from flipper_control.nodes.fixed_cdr import FixedLayout
from flipper_control.robot.description import BASE_FRAME, flipper_frame
from flipper_interfaces_msgs.msg import FlipperCommand, FlipperEstimate

# Inputs queued per stream between two takes (50 Hz, a take every 0.1 s: five; more if slow).
QUEUE_DEPTH = 50
MAX_BODY_STEP_S = 0.1   # the dead-reckoned body's longest step: a gap is not a glide
# bringup takes the status as the estimator's heartbeat (1 s to stall): 4 a second, not a
# reader of every estimate (100 a second, each a send for the estimator).
DIAGNOSTICS_PERIOD_S = 0.25


@dataclass(frozen=True)
class EstimatorParameters:
    """The node's parameters as declared (names and meanings in the descriptors)."""

    geometry_file: str
    geometry_overlay: str
    exact_model: bool
    take_period_s: float


class Estimator(Node):
    EVENTS_EXECUTOR = True   # consumes on a take timer; each estimate stamped as its input
    SYNCHRONOUS_PUBLICATION = True   # off the control path (dds.configure_dds)

    def __init__(self, node_name: str = 'estimator', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.add_on_set_parameters_callback(refuse_sim_time_change)
        self.declare_parameter('geometry_file', '', describe(
            'model geometry YAML (drag form included); empty = config/flipper_geometry.yaml',
            True))
        self.declare_parameter('geometry_overlay', '', describe(GEOMETRY_OVERLAY_HELP, True))
        self.declare_parameter('exact_model', False, describe(
            'evaluate the model exactly per message (0.5 ms) instead of on its table '
            '(11 us; interpolation error in docs/model.md)', True))
        self.declare_parameter('take_period_s', 0.1, describe(
            'how often to take the commands and joint states that arrived (one wake-up for '
            'both streams; each still gets its estimate, stamped as its input, at most this '
            'late)', True,
            float_range=(0.001, 0.5)))
        self.params = read_parameters(self, EstimatorParameters)
        self.base_frame = robot_frame(self, BASE_FRAME)
        self.side_frames = [robot_frame(self, flipper_frame(side)) for side in SIDES]
        try:
            self.geometry = load_geometry(self.params.geometry_file or None,
                                          self.params.geometry_overlay or None)
        except ModelError as error:
            raise ConfigurationError(str(error)) from error
        self.table = None if self.params.exact_model else ModelTable(self.geometry)
        self.water_speed = 0.0
        # The body's speed, dead-reckoned from the measured estimates: each flipper's force
        # is the flow it meets (current + body speed -+ yaw rate x arm), as in the model.
        self.body = SwimmingBody(self.geometry)
        self.rejected = 0
        self.estimates = 0
        self._reported_rejected = 0   # rejections up to the last status
        self._last_swing: tuple[float, float, float] | None = None   # t, left, right
        # Each estimate packed in one call, its frames fixed (filling a message and rclpy's
        # conversion of it cost more than the model).
        self.layout = FixedLayout(FlipperEstimate, {
            'header.frame_id': self.base_frame, 'left.frame_id': self.side_frames[0],
            'right.frame_id': self.side_frames[1]})
        # A take's burst (an estimate per input taken) stays in the history for a late ack.
        self.publisher = self.create_publisher(FlipperEstimate, 'flipper/estimate',
                                               2 * QUEUE_DEPTH)
        self.side = polled_node(self)
        self.streams = [(self.side.create_subscription(kind, topic, lambda _: None, QUEUE_DEPTH),
                         handler) for kind, topic, handler in (
            (FlipperCommand, 'flipper/command', self._on_command),
            (JointState, 'joint_states', self._on_joints))]
        self.create_subscription(Vector3Stamped, 'water_current', self._on_water, 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.params.take_period_s, self._take, clock=steady)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._diagnostics, clock=steady)

    def _take(self) -> None:
        for subscription, handler in self.streams:
            for message, _ in take_all(subscription):
                handler(message)

    def _on_water(self, message: Vector3Stamped) -> None:
        speed, problem = water_speed_from_msg(message, self.base_frame)
        if speed is None:
            return self._reject('water_current', problem)
        self.water_speed = speed

    def _on_command(self, message: FlipperCommand) -> None:
        values = (message.left.spread_angle, message.right.spread_angle,
                  message.left.swing_velocity, message.right.swing_velocity)
        if not all(math.isfinite(v) for v in values):
            return self._reject('flipper/command')
        try:
            servo = servo_from_spread(self.geometry, values[:2])
        except ModelError:
            return self._reject('flipper/command')
        self._publish(FlipperEstimate.SOURCE_COMMANDED, message.header.stamp, servo, values[2:])

    def _on_joints(self, message: JointState) -> None:
        positions = dict(zip(message.name, message.position))
        if not all(name in positions and math.isfinite(positions[name]) for name in JOINTS):
            return self._reject('joint_states')
        now = message.header.stamp.sec + message.header.stamp.nanosec * 1e-9
        rates, dt = (0.0, 0.0), 0.0
        if self._last_swing is not None and now > self._last_swing[0]:
            dt = now - self._last_swing[0]
            rates = ((positions['left_swing'] - self._last_swing[1]) / dt,
                     (positions['right_swing'] - self._last_swing[2]) / dt)
        self._last_swing = (now, positions['left_swing'], positions['right_swing'])
        # The driver takes Get Position replies a little outside the calibrated range
        # (REPLY_MARGIN_QUS): a reading at a stop is the stop, not an invalid angle.
        servo = np.clip([positions['left_spread_servo'], positions['right_spread_servo']],
                        self.geometry.servo_min, self.geometry.servo_max)
        pair = self._publish(FlipperEstimate.SOURCE_MEASURED, message.header.stamp, servo,
                             rates)
        if dt > 0.0:   # a gap in the readings is not integrated as one long step
            left, right = pair.left, pair.right
            self.body.step(min(dt, MAX_BODY_STEP_S), left['thrust'] - left['drag'],
                           right['thrust'] - right['drag'], self.water_speed)

    def _reject(self, topic: str,
                problem: str = 'missing, NaN, inf or out-of-range values') -> None:
        self.rejected += 1
        self.get_logger().warn(f'{topic} ignored: {problem} ({self.rejected} so far)',
                               throttle_duration_sec=2.0)

    def _publish(self, source: int, stamp, servo: tuple, rates: tuple) -> FlipperPairEstimate:
        flows = self.body.flows(self.water_speed)
        pair = (estimate_pair(self.geometry, servo, rates, flows) if self.table is None else
                table_estimate_pair(self.table, servo, rates, flows))
        self.publisher.publish(self.layout.pack({
            'header': {'stamp': {'sec': stamp.sec, 'nanosec': stamp.nanosec}},
            'source': source, 'left': pair.left, 'right': pair.right,
            'total_thrust': pair.total_thrust, 'total_drag': pair.total_drag,
            'net_force': pair.net_force, 'yaw_moment': pair.yaw_moment}))
        self.estimates += 1
        margin = min(pair.left['servo_torque_margin'], pair.right['servo_torque_margin'])
        if margin < 0:
            self.get_logger().warn(f'servo torque margin {margin:.2f} < 0: the spread servo '
                                   'cannot hold this spread', throttle_duration_sec=2.0)
        return pair


    def _diagnostics(self) -> None:
        """Publish the status: estimates made, inputs rejected (WARN if any since the last)."""
        fresh = self.rejected - self._reported_rejected
        self._reported_rejected = self.rejected
        status = DiagnosticStatus(
            name=self.get_fully_qualified_name() + ESTIMATOR_STATUS_SUFFIX,
            level=DiagnosticStatus.WARN if fresh else DiagnosticStatus.OK,
            message=f'{fresh} inputs rejected since the last status' if fresh else 'ok',
            hardware_id='model')
        status.values = [KeyValue(key=key, value=str(value)) for key, value in (
            ('estimates', self.estimates), ('rejected_inputs', self.rejected),
            ('model', 'table' if self.table is not None else 'exact'),
            ('water_speed_m_s', self.water_speed))]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        array.header.frame_id = self.base_frame
        self.diag_pub.publish(array)

    def finish(self) -> None:
        self.side.destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(Estimator, args)


if __name__ == '__main__':
    sys.exit(main())
