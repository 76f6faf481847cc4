"""state_publisher: robot_description, /tf_static and /tf from joint_states.

robot_state_publisher's role, with its topics, QoS and semantics (ros/robot_state_publisher,
jazzy 3.3.3), so that RViz2, tf2_echo, a tf2 listener or foxglove_bridge see the robot:
robot_description (transient local, depth 1) is the URDF; /tf_static (transient local)
carries every fixed joint once; /tf (tf2_ros's broadcaster QoS, depth 100) carries the
moving joints named in each joint_states message and the mimic toes that follow them,
stamped with that message's stamp, at most publish_frequency times a second. Frames carry
the robot's prefix under a namespace (robot1/base_link), as every node of the set names
them.
"""

from dataclasses import dataclass
import math
from pathlib import Path
import sys

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from flipper_control.nodes.common import (
    ConfigurationError,
    describe,
    LATCHED_QOS,
    polled_node,
    read_parameters,
    refuse_sim_time_change,
    robot_frame,
    run_node,
    take_all,
)
from flipper_control.nodes.transforms import (
    tf_message_class,
    TF_QOS,
    TF_STATIC_QOS,
    TF_STATIC_TOPIC,
    TF_TOPIC,
    transform_stamped,
)
from flipper_control.robot.description import urdf_file
from flipper_control.robot.errors import DescriptionError
from flipper_control.robot.kinematic_tree import KinematicTree, Transform


@dataclass(frozen=True)
class StatePublisherParameters:
    """The node's parameters as declared (names and meanings in the descriptors)."""

    robot_description_file: str
    publish_frequency: float


class StatePublisher(Node):
    EVENTS_EXECUTOR = True   # consumes joint_states on a take timer
    SYNCHRONOUS_PUBLICATION = True   # off the control path (dds.configure_dds)

    def __init__(self, node_name: str = 'state_publisher', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.tf_message = tf_message_class()
        self.add_on_set_parameters_callback(refuse_sim_time_change)
        self.declare_parameter('robot_description_file', '', describe(
            "URDF to publish; empty = the package's urdf/flipper_robot.urdf", True))
        self.declare_parameter('publish_frequency', 20.0, describe(
            "/tf at most this often (Hz; robot_state_publisher's default 20); the latest "
            'joint_states of each period is published, with its stamp', True,
            float_range=(0.1, 1000.0)))
        self.params = read_parameters(self, StatePublisherParameters)
        try:
            urdf = Path(self.params.robot_description_file or urdf_file()).read_text()
            self.tree = KinematicTree(urdf)
        except (OSError, DescriptionError) as error:
            raise ConfigurationError(f'robot description: {error}') from error
        self.frames = {link: robot_frame(self, link) for joint in self.tree.joints
                       for link in (joint.parent, joint.child)}
        self.rejected = 0
        self.create_publisher(String, 'robot_description', LATCHED_QOS).publish(
            String(data=urdf))
        self.create_publisher(self.tf_message, TF_STATIC_TOPIC, TF_STATIC_QOS).publish(
            self._message(self.tree.fixed_transforms(), self.get_clock().now().to_msg()))
        self.tf_pub = self.create_publisher(self.tf_message, TF_TOPIC, TF_QOS)
        self.side = polled_node(self)
        self.joint_states = self.side.create_subscription(
            JointState, 'joint_states', lambda _: None, qos_profile_sensor_data)
        self.create_timer(1.0 / self.params.publish_frequency, self._take,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _take(self) -> None:
        taken = take_all(self.joint_states)
        if taken:
            self._publish(taken[-1][0])

    def _publish(self, message: JointState) -> None:
        if len(message.name) != len(message.position):
            self.rejected += 1
            self.get_logger().warn(f'joint_states ignored: {len(message.name)} names but '
                                   f'{len(message.position)} positions ({self.rejected} so far)',
                                   throttle_duration_sec=2.0)
            return
        positions = {name: value for name, value in zip(message.name, message.position)
                     if math.isfinite(value)}   # NaN: no pulse, no angle to show
        transforms = self.tree.moving_transforms(positions)
        if transforms:
            self.tf_pub.publish(self._message(transforms, message.header.stamp))

    def _message(self, transforms: list[Transform], stamp):
        return self.tf_message(transforms=[transform_stamped(
            self.frames[t.parent], self.frames[t.child], t.translation, t.rotation, stamp)
            for t in transforms])


def main(args: list[str] | None = None) -> int:
    return run_node(StatePublisher, args)


if __name__ == '__main__':
    sys.exit(main())
