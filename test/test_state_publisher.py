"""state_publisher and /tf for ROS tools: what RViz2, tf2_echo or a tf2 listener would hear.

bringup's set without the Foxglove server, in this process (test/inprocess.py); a plain
rclpy subscriber with tf2_ros's QoS. The message type is checked against independent
sources: ros2/geometry2's definition and rosbags' own RIHS01 hash of it.
"""

import hashlib
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
import pytest
from rclpy.qos import qos_profile_sensor_data
from rosbags.typesys import get_typestore, Stores
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from flipper_control.bag.definitions import type_hash
from flipper_control.hardware.calibration import JOINTS
from flipper_control.nodes.common import LATCHED_QOS
from flipper_control.nodes.transforms import tf_message_class, TF_QOS, TF_STATIC_QOS
from flipper_control.robot.description import urdf_file
from flipper_control.robot.kinematic_tree import KinematicTree

pytestmark = [pytest.mark.system, pytest.mark.timeout(120)]

# sha256 of tf2_msgs/msg/TFMessage.msg in ros2/geometry2, branch jazzy (commit 646342c6).
GEOMETRY2_JAZZY_TFMESSAGE_SHA256 = (
    'f3fca610a59b31ee4c7b740522ecdd0fd8c76002170088111409e4df513f1dfc')


@pytest.fixture(scope='module')
def robot(graph, tmp_path_factory):
    folder = tmp_path_factory.mktemp('tf')
    return graph.start_set(folder, '--link', str(folder / 'maestro'), '--no-record',
                           '--no-foxglove')


def _heard(graph, kind, topic: str, qos) -> list:
    heard: list = []
    graph.probe.create_subscription(kind, topic, heard.append, qos)
    return heard


def test_robot_description_tf_static_and_tf_reach_a_plain_ros_subscriber(graph, probe, robot):
    tf_message = tf_message_class()
    description = _heard(graph, String, 'robot_description', LATCHED_QOS)
    static = _heard(graph, tf_message, '/tf_static', TF_STATIC_QOS)
    dynamic = _heard(graph, tf_message, '/tf', TF_QOS)
    joints = _heard(graph, JointState, 'joint_states', qos_profile_sensor_data)
    tree = KinematicTree(urdf_file().read_text())
    moving = {j.child for j in tree.joints if j.kind != 'fixed'}
    # Late subscribers, all three: the latched ones arrive, /tf keeps coming.
    graph.wait_until(lambda: description and static and len(
        {t.child_frame_id for m in dynamic for t in m.transforms} & moving) == len(moving),
        30.0, 'robot_description, /tf_static and every moving joint on /tf')
    assert description[0].data == urdf_file().read_text()
    assert {t.child_frame_id for t in static[0].transforms} == {
        j.child for j in tree.joints if j.kind == 'fixed'}
    # A /tf of the joints carries the stamp of a joint_states message (not its own time).
    def stamp(header) -> tuple[int, int]:
        return header.stamp.sec, header.stamp.nanosec

    def from_joints() -> list:
        heard = {stamp(j.header) for j in joints}
        return [m for m in dynamic if m.transforms[0].child_frame_id != 'base_link'
                and stamp(m.transforms[0].header) in heard]
    graph.wait_until(lambda: len(from_joints()) >= 5, 10.0, '/tf stamped as joint_states')
    mimic_toes = {j.child for j in tree.joints if j.mimic}
    assert mimic_toes <= {t.child_frame_id for t in from_joints()[-1].transforms}
    body = [m.transforms[0] for m in dynamic if m.transforms[0].child_frame_id == 'base_link']
    assert body and body[-1].header.frame_id == 'odom'   # REP 105, from the mock's body


def test_a_malformed_joint_states_is_counted_and_the_node_keeps_publishing(graph, probe, robot):
    publisher = graph.start('state_publisher', namespace='malformed')
    tf_message = tf_message_class()
    dynamic = _heard(graph, tf_message, '/tf', TF_QOS)
    bad = probe.create_publisher(JointState, '/malformed/joint_states', 10)
    good = probe.create_publisher(JointState, '/malformed/joint_states', 10)
    bad.publish(JointState(name=list(JOINTS), position=[0.0]))
    graph.wait_until(lambda: publisher.rejected >= 1 or bad.publish(
        JointState(name=list(JOINTS), position=[0.0])), 10.0, 'the malformed message counted')
    graph.wait_until(lambda: 'joint_states ignored: 4 names but 1 positions' in
                     graph.log_text(), 10.0, 'the rejection logged')
    message = JointState(name=list(JOINTS), position=[0.1] * len(JOINTS))
    graph.wait_until(lambda: good.publish(message) or any(
        t.child_frame_id == 'malformed/left_limb' for m in dynamic for t in m.transforms),
        10.0, 'the next valid joint_states on /tf, prefixed by the namespace')


def test_tfmessage_is_the_standard_type_byte_for_byte_and_by_its_rihs01_hash():
    definition = Path(get_package_share_directory('tf2_msgs')) / 'msg' / 'TFMessage.msg'
    assert hashlib.sha256(definition.read_bytes()).hexdigest() == \
        GEOMETRY2_JAZZY_TFMESSAGE_SHA256
    rosbags = get_typestore(Stores.ROS2_JAZZY).hash_rihs01('tf2_msgs/msg/TFMessage')
    assert type_hash('tf2_msgs/msg/TFMessage') == rosbags
