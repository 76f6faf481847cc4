"""mock_hardware: a Maestro emulator on a pseudo-terminal, standing in for the servos.

Behind it, the simulated servo shafts, and a simulated body that they move: the stroke
model's forces at the shafts' spread and swing rate, integrated by model/body.py (the body
the prediction uses), published as mock/odometry and on /tf (odom -> base_link, REP 105)
for a pool rehearsal.
"""

from dataclasses import dataclass
import math
import sys
import threading
import time

from geometry_msgs.msg import TransformStamped, Vector3Stamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from flipper_control.hardware.calibration import JOINTS, load_calibration
from flipper_control.hardware.errors import CalibrationError, SerialLinkError
from flipper_control.hardware.mock_device import DEVICE_FAULTS, MockMaestro
from flipper_control.hardware.mock_server import MockServer
from flipper_control.hardware.pty_port import MOCK_LINK, PtyPort
from flipper_control.hardware.servo_model import DEFAULT_TIME_CONSTANT_S, ServoBank
from flipper_control.model.body import BodyPose, SwimmingBody
from flipper_control.model.errors import ModelError
from flipper_control.model.evaluate import ModelTable
from flipper_control.model.geometry import load_geometry
from flipper_control.model.kinematics import SIDES
from flipper_control.nodes.common import (
    ConfigurationError,
    describe,
    GEOMETRY_OVERLAY_HELP,
    port_or_mock_link,
    read_parameters,
    robot_frame,
    run_node,
)
from flipper_control.nodes.conversions import water_speed_from_msg
from flipper_control.nodes.transforms import tf_message_class, TF_QOS, TF_TOPIC, transform_stamped
from flipper_control.robot.description import BASE_FRAME, ODOM_FRAME
from flipper_control.yaml_file import config_dir
from flipper_interfaces_msgs.srv import InjectFault

FAULTS = ('drop_link', *DEVICE_FAULTS, 'clear')   # drop_link and clear act on the port too
# A Mini Maestro over USB: one full-speed USB frame (1 ms) each way for a query and its
# reply through the CDC-ACM driver; we take 2 ms, at least as slow (docs/hardware.md).
MINI_MAESTRO_USB_REPLY_S = 0.002
MAX_FAULT_DURATION_S = 3600.0
# (spread, swing) shaft indices of each side in JOINTS order.
SIDE_CHANNELS = tuple((JOINTS.index(f'{side}_spread_servo'), JOINTS.index(f'{side}_swing'))
                      for side in SIDES)


@dataclass(frozen=True)
class MockParameters:
    """The node's parameters as declared (names and meanings in the descriptors)."""

    link_path: str
    calibration_file: str
    channel_count: int
    serial_timeout_s: float
    crc: bool
    device_number: int
    publish_rate: float
    odometry_rate: float
    reply_latency_s: float
    servo_time_constant_s: float
    servo_load: bool
    stop_linger_s: float
    geometry_overlay: str


class MockHardware(Node):
    EVENTS_EXECUTOR = True   # each step stamped when its shafts are sampled
    SYNCHRONOUS_PUBLICATION = True   # off the control path (dds.configure_dds)

    def __init__(self, node_name: str = 'mock_hardware', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.declare_parameter('link_path', '', describe(
            f"stable symlink to the pty clients open; '' = {MOCK_LINK}[_<robot>] "
            'for this namespace', True))
        self.declare_parameter('calibration_file', str(config_dir() / 'calibration.yaml'),
                               describe('calibration YAML (joint names, angle mapping)', True))
        self.declare_parameter('channel_count', 12, describe('emulated channels', True,
                                                             int_range=(6, 24)))
        self.declare_parameter('serial_timeout_s', 0.0, describe(
            'Maestro serial timeout: no byte for this long -> error bit 5, channels home; 0 = off',
            True, float_range=(0.0, 60.0)))
        self.declare_parameter('crc', False, describe('expect a CRC-7 byte per command', True))
        self.declare_parameter('device_number', 12, describe('Pololu protocol device number',
                                                             True, int_range=(0, 127)))
        self.declare_parameter('publish_rate', 50.0, describe('mock/joint_states rate (Hz)',
                                                              True, float_range=(1.0, 500.0)))
        self.declare_parameter('odometry_rate', 25.0, describe(
            'mock/odometry and /tf rate (Hz): every n-th step of publish_rate, the nearest; '
            'the body is stepped at every one', True, float_range=(1.0, 500.0)))
        self.declare_parameter('reply_latency_s', MINI_MAESTRO_USB_REPLY_S, describe(
            'delay of every reply (s); default: a Mini Maestro over USB', True,
            float_range=(0.0, 0.5)))
        self.declare_parameter('servo_time_constant_s', DEFAULT_TIME_CONSTANT_S, describe(
            'first-order lag of the simulated servo shafts (s)', True,
            float_range=(0.001, 1.0)))
        self.declare_parameter('stop_linger_s', 0.0, describe(
            'on a stop, keep serving while the host still talks, up to this long (s): a real '
            'Maestro outlives a Ctrl-C, so a driver stopped at the same moment (ros2 launch) '
            'parks on it; 0 = stop at once (bringup stops the driver first)', True,
            float_range=(0.0, 10.0)))
        self.declare_parameter('servo_load', False, describe(
            'slow spread servos by the membrane torque of the model (stall above rated)', True))
        self.declare_parameter('geometry_overlay', '', describe(
            f'{GEOMETRY_OVERLAY_HELP}, for the simulated water and servos', True))
        self.params = read_parameters(self, MockParameters)
        try:
            self.calibration = load_calibration(self.params.calibration_file)
            geometry = load_geometry(None, self.params.geometry_overlay or None)
        except (CalibrationError, ModelError) as error:
            raise ConfigurationError(str(error)) from error
        self.device = MockMaestro(channel_count=self.params.channel_count, crc=self.params.crc,
                                  device_number=self.params.device_number,
                                  serial_timeout_s=self.params.serial_timeout_s,
                                  reply_latency_s=self.params.reply_latency_s)
        joints = self.joints = [self.calibration.joints[name] for name in JOINTS]
        self._spread_joints = np.array(['spread' in name for name in JOINTS])
        self.servos = ServoBank(
            [j.max_velocity_rad_s for j in joints], [j.neutral_rad for j in joints],
            self.params.servo_time_constant_s,
            geometry.rated_torque_nm if self.params.servo_load else float('inf'))
        self.geometry = geometry
        self._table = ModelTable(geometry, samples=257)
        self.body = SwimmingBody(geometry)
        self.water_speed = 0.0
        self.base_frame = robot_frame(self, BASE_FRAME)
        self.odom_frame = robot_frame(self, ODOM_FRAME)
        self.tf_message = tf_message_class()
        self._last_step: float | None = None
        self._steps = 0
        self._odometry_every = max(1, round(self.params.publish_rate / self.params.odometry_rate))
        self.lock = threading.Lock()
        self.port = PtyPort(port_or_mock_link(self, self.params.link_path))
        self._open_port()
        # One message of each kind, filled at every step: building one costs more than the
        # step (a publish serializes it at once, so refilling it after is safe).
        self._shafts = JointState(name=list(JOINTS))
        self._shafts.header.frame_id = self.base_frame
        self._odometry = Odometry(child_frame_id=self.base_frame)
        self._odometry.header.frame_id = self.odom_frame
        self._transforms = self.tf_message(transforms=[TransformStamped()])
        self.joint_pub = self.create_publisher(JointState, 'mock/joint_states', 10)
        self.odometry_pub = self.create_publisher(Odometry, 'mock/odometry', 10)
        self.tf_pub = self.create_publisher(self.tf_message, TF_TOPIC, TF_QOS)
        self.create_subscription(Vector3Stamped, 'water_current', self._on_water, 10)
        self.create_timer(1.0 / self.params.publish_rate, self._publish)
        self.create_service(InjectFault, 'mock_hardware/inject_fault', self._inject_fault)
        self.create_service(Trigger, 'mock_hardware/reset_pose', self._reset_pose)
        self._reopen_timer = None
        self.server = MockServer(self.device, self.port, self.lock)
        self.server.start()

    def _open_port(self) -> None:
        try:
            device = self.port.open()
        except SerialLinkError as error:   # a user's file at the link path: never replaced
            raise ConfigurationError(str(error)) from error
        self.get_logger().info(f'mock Maestro on {device}, link {self.port.link}')

    def _publish(self) -> None:
        """Step the servo shafts and publish them: the true angles a real robot hides."""
        # The stamp is the instant the shafts are stepped to, taken with it: not after a wait
        # for the serial thread's lock (the body's steps are then the stamps' steps).
        now, stamp = time.monotonic(), self.get_clock().now().to_msg()
        with self.lock:
            self.device.step(now)
            positions = self.device.positions()
        commanded = np.array([j.to_angle(positions[j.channel]) if positions[j.channel]
                              else math.nan for j in self.joints])
        dt = 0.0 if self._last_step is None else now - self._last_step
        self._last_step = now
        before = self.servos.angles.copy()
        shafts = self.servos.step(dt, commanded, self._load(commanded))
        message = self._shafts
        message.header.stamp = stamp
        message.position = np.where(np.isfinite(commanded), shafts, math.nan).tolist()
        self.joint_pub.publish(message)
        if dt > 0:
            pose = self._move_body(dt, before, shafts)
            self._steps += 1
            if self._steps % self._odometry_every == 0:
                self._publish_odometry(stamp, pose)

    def _load(self, commanded: np.ndarray) -> np.ndarray:
        """Membrane torque (N*m) on the spread servos at their shaft angles; 0 on swing."""
        if not self.params.servo_load:
            return np.zeros(len(JOINTS))
        table = self._table
        angles = np.clip(self.servos.angles, table.grid[0], table.grid[-1])
        return np.where(self._spread_joints, np.interp(angles, table.grid, table.torque), 0.0)

    def _on_water(self, message: Vector3Stamped) -> None:
        speed, _ = water_speed_from_msg(message, self.base_frame)
        if speed is not None:   # the estimator and gait_phase log a refusal
            self.water_speed = speed

    def _move_body(self, dt: float, before: np.ndarray, after: np.ndarray) -> BodyPose:
        """Step the body under the model's net force of each flipper, from the true shafts."""
        rates = (after - before) / dt
        forces = [self._table.clipped_net_force(float(after[spread]), float(rates[swing]), flow)
                  for (spread, swing), flow in zip(SIDE_CHANNELS,
                                                   self.body.flows(self.water_speed))]
        return self.body.step(dt, *forces, self.water_speed)

    def _reset_pose(self, request, response: Trigger.Response) -> Trigger.Response:
        """Put the simulated body back at the odom origin, at rest (a new pool run)."""
        self.body.pose = BodyPose()
        response.success, response.message = True, 'body at the odom origin, at rest'
        return response

    def _publish_odometry(self, stamp, pose: BodyPose) -> None:
        message = self._odometry
        message.header.stamp = stamp
        position, orientation = message.pose.pose.position, message.pose.pose.orientation
        position.x, position.y = pose.x, pose.y
        orientation.z, orientation.w = math.sin(pose.yaw / 2), math.cos(pose.yaw / 2)
        message.twist.twist.linear.x, message.twist.twist.angular.z = pose.speed, pose.yaw_rate
        self.odometry_pub.publish(message)
        transform_stamped(self.odom_frame, self.base_frame, (pose.x, pose.y, 0.0),
                          (0.0, 0.0, orientation.z, orientation.w), stamp,
                          self._transforms.transforms[0])
        self.tf_pub.publish(self._transforms)

    def _inject_fault(self, request: InjectFault.Request,
                      response: InjectFault.Response) -> InjectFault.Response:
        fault = request.fault
        if fault not in FAULTS:
            response.success = False
            response.message = f'unknown fault {fault!r}; known: {", ".join(FAULTS)}'
            return response
        if fault == 'stuck_channel' and not 0 <= request.channel < self.device.channel_count:
            response.success = False
            last = self.device.channel_count - 1
            response.message = f'channel {request.channel} outside 0..{last}'
            return response
        if not (math.isfinite(request.duration)
                and 0.0 <= request.duration <= MAX_FAULT_DURATION_S):
            response.success = False
            response.message = (f'duration must be 0 (until cleared) or a finite number of '
                                f'seconds up to {MAX_FAULT_DURATION_S:g}, got {request.duration}')
            return response
        with self.lock:
            self._apply_fault(fault, request.channel)
        if request.duration > 0 and fault != 'clear':
            self._reopen_timer = threading.Timer(request.duration, self._clear_faults)
            self._reopen_timer.start()
        response.success = True
        response.message = f'{fault} injected' + (
            f' for {request.duration:g} s' if request.duration > 0 else ' until cleared')
        self.get_logger().warn(response.message)
        return response

    def _apply_fault(self, fault: str, channel: int) -> None:
        if fault == 'drop_link':
            self.port.close()
            self.server.drop_pending()
        elif fault == 'clear':
            self._clear_locked()
        else:
            self.device.inject(fault, channel)

    def _clear_faults(self) -> None:
        with self.lock:
            self._clear_locked()

    def _clear_locked(self) -> None:
        self.device.clear_faults()
        if not self.port.is_open:
            try:
                self._open_port()
            except ConfigurationError as error:   # the path was taken while the link was down
                self.get_logger().error(f'cannot restore the link: {error}')

    def finish(self) -> None:
        if self._reopen_timer is not None:
            self._reopen_timer.cancel()
        self.server.serve_while_talked_to(self.params.stop_linger_s)
        self.server.stop()
        self.port.close()


def main(args: list[str] | None = None) -> int:
    return run_node(MockHardware, args)


if __name__ == '__main__':
    sys.exit(main())
