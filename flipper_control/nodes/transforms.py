"""ROS /tf and /tf_static as tf2_ros's broadcasters send them: topics, QoS, message building.

tf2_msgs has no PyPI wheel: scripts/setup.sh builds the standard TFMessage where none is
importable (local_interfaces/tf2_msgs); on a full install the real package is used.
"""

from geometry_msgs.msg import TransformStamped
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from flipper_control.nodes.common import ConfigurationError

TF_TOPIC, TF_STATIC_TOPIC = '/tf', '/tf_static'   # absolute: one tree for every robot
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)   # DynamicBroadcasterQoS
TF_STATIC_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)   # StaticBroadcasterQoS


def tf_message_class() -> type:
    """Return tf2_msgs/msg/TFMessage, or say how to get it."""
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError as missing:
        raise ConfigurationError(f'tf2_msgs is not importable ({missing}): run '
                                 './scripts/setup.sh, or source a ROS install that has it'
                                 ) from None
    return TFMessage


def transform_stamped(parent: str, child: str, translation, rotation, stamp,
                      stamped: TransformStamped | None = None) -> TransformStamped:
    """Build parent -> child: translation (m), rotation as a quaternion (x, y, z, w).

    stamped: a message to fill instead of a new one (a 50 Hz publisher reuses its own).
    """
    stamped = TransformStamped() if stamped is None else stamped
    stamped.header.stamp, stamped.header.frame_id = stamp, parent
    stamped.child_frame_id = child
    to, turn = stamped.transform.translation, stamped.transform.rotation
    to.x, to.y, to.z = (float(v) for v in translation)
    turn.x, turn.y, turn.z, turn.w = (float(v) for v in rotation)
    return stamped
