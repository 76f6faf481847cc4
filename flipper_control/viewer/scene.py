"""The robot in Foxglove's schemas: the URDF's transforms and the membrane between the toes.

Foxglove's 3D panel draws the URDF from robot_description and places its links by /tf
(state_publisher, live). The transforms here are for bags recorded before /tf
(flipper_bag foxglove): from the joint angles through robot/kinematic_tree. The membrane
is not a rigid link, so it is drawn as triangles between the toe pivot and neighbouring
toe tips, one list per flipper.
"""

from collections.abc import Mapping
import math

from foxglove.messages import (
    Color,
    FrameTransform,
    FrameTransforms,
    Point3,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)
import numpy as np

from flipper_control.model.kinematics import SIDES
from flipper_control.robot.description import (
    BASE_FRAME,
    flipper_frame,
    toe_tip_frame,
    TOES,
)
from flipper_control.robot.kinematic_tree import KinematicTree

MEMBRANE_COLOR = Color(r=0.2, g=0.6, b=0.9, a=0.5)
PIVOT = Point3(x=0.0, y=0.0, z=0.0)   # each sub-flipper's triangle starts at the toes' pivot
# Under the robot's namespace: <ns>/flipper/transforms (FrameTransforms) and .../membrane.
SCENE_TOPIC = 'flipper'


def timestamp(stamp_ns: int) -> Timestamp:
    return Timestamp(sec=stamp_ns // 1_000_000_000, nsec=stamp_ns % 1_000_000_000)


def _transform(parent: str, child: str, translation, quaternion,
               stamp: Timestamp) -> FrameTransform:
    x, y, z = (float(v) for v in translation)
    qx, qy, qz, qw = (float(v) for v in quaternion)
    return FrameTransform(timestamp=stamp, parent_frame_id=parent, child_frame_id=child,
                          translation=Vector3(x=x, y=y, z=z),
                          rotation=Quaternion(x=qx, y=qy, z=qz, w=qw))


class RobotScene:
    """The robot's frames and membrane for a set of joint angles (rad), frames prefixed."""

    def __init__(self, urdf_text: str, frame_id=lambda frame: frame) -> None:
        self.tree = KinematicTree(urdf_text)
        self.frame_id = frame_id
        # In its flipper's frame a membrane moves only with the joints below that frame.
        self._membrane_joints = self.tree.joints_below([flipper_frame(s) for s in SIDES])
        self._membrane_angles: tuple[float, ...] | None = None
        self._membrane_triangles: list[TriangleListPrimitive] = []

    def transforms(self, positions: Mapping[str, float], stamp_ns: int) -> FrameTransforms:
        """One transform per URDF joint, parent -> child."""
        stamp = timestamp(stamp_ns)
        return FrameTransforms(transforms=[
            _transform(self.frame_id(t.parent), self.frame_id(t.child), t.translation,
                       t.rotation, stamp) for t in self.tree.transforms(positions)])

    def body_transform(self, parent: str, pose, stamp_ns: int) -> FrameTransforms:
        """Return parent (odom) -> base_link from a geometry_msgs/Pose (the mock's odometry)."""
        p, q = pose.position, pose.orientation
        return FrameTransforms(transforms=[_transform(
            parent, self.frame_id(BASE_FRAME), (p.x, p.y, p.z), (q.x, q.y, q.z, q.w),
            timestamp(stamp_ns))])

    def membrane(self, positions: Mapping[str, float], stamp_ns: int) -> SceneUpdate:
        """Per flipper, the four sub-flippers as triangles (pivot, tip, next tip).

        The triangles are computed again only when a joint below a flipper frame moved: in
        a stroke the spread holds for most joint_states while the swing turns.
        """
        angles = tuple(self.tree.joint_angles(positions)[self._membrane_joints].tolist())
        if angles != self._membrane_angles:
            self._membrane_triangles = self._triangles(positions)
            self._membrane_angles = angles
        stamp = timestamp(stamp_ns)
        return SceneUpdate(entities=[SceneEntity(
            timestamp=stamp, frame_id=self.frame_id(flipper_frame(side)),
            id=f'{side}_membrane', frame_locked=True, triangles=[triangles])
            for side, triangles in zip(SIDES, self._membrane_triangles)])

    def _triangles(self, positions: Mapping[str, float]) -> list[TriangleListPrimitive]:
        poses = self.tree.link_poses(positions)
        triangles = []
        for side in SIDES:
            pivot_position, pivot_rotation = poses[flipper_frame(side)]
            # Into the flipper's frame: the inverse of a rotation matrix is its transpose.
            tips = ((np.array([poses[toe_tip_frame(side, toe)][0] for toe in TOES])
                     - pivot_position) @ pivot_rotation).tolist()
            corners = [Point3(x=x, y=y, z=z) for x, y, z in tips]
            triangles.append(TriangleListPrimitive(
                points=[point for near, far in zip(corners, corners[1:])
                        for point in (PIVOT, near, far)], color=MEMBRANE_COLOR))
        return triangles


def joint_positions(joint_state) -> dict[str, float]:
    """Name -> angle (rad) of a sensor_msgs/JointState; NaN (no pulses) left out."""
    return {name: value for name, value in zip(joint_state.name, joint_state.position)
            if math.isfinite(value)}
