"""Forward kinematics of a URDF: joint angles -> the pose of every link (plain Python).

What robot_state_publisher does on a full install, for the joint types our URDF uses
(revolute, continuous, fixed; mimic joints follow their leader). A joint's child frame is
parent * origin(xyz, rpy) * rotation(axis, angle), as the URDF specification defines it.
Rotations by scipy (one vectorised call per update for every joint).
"""

from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple
from xml.etree import ElementTree

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from flipper_control.robot.errors import DescriptionError

MOVING_TYPES = ('revolute', 'continuous')
SUPPORTED_TYPES = (*MOVING_TYPES, 'fixed')


class Transform(NamedTuple):
    """parent -> child: translation (m) and rotation as a quaternion (x, y, z, w)."""

    parent: str
    child: str
    translation: NDArray
    rotation: NDArray


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float]
    mimic: tuple[str, float, float] | None   # leader joint, multiplier, offset


def _floats(element: ElementTree.Element | None, attribute: str, default: str,
            where: str) -> tuple[float, ...]:
    text = default if element is None else element.get(attribute, default)
    try:
        values = tuple(float(v) for v in text.split())
    except ValueError:
        raise DescriptionError(f'{where}: {attribute}="{text}" is not a list of numbers') from None
    if len(values) != len(default.split()) or not np.all(np.isfinite(values)):
        raise DescriptionError(f'{where}: {attribute}="{text}" needs '
                               f'{len(default.split())} finite numbers')
    return values


def _joint(element: ElementTree.Element) -> UrdfJoint:
    name, kind = element.get('name'), element.get('type')
    where = f'joint {name!r}'
    if kind not in SUPPORTED_TYPES:
        raise DescriptionError(f'{where}: type {kind!r} is not one of {SUPPORTED_TYPES}')
    parent, child = element.find('parent'), element.find('child')
    if parent is None or child is None:
        raise DescriptionError(f'{where}: needs a <parent link=> and a <child link=>')
    origin = element.find('origin')
    mimic = element.find('mimic')
    leader = None
    if mimic is not None:
        multiplier = _floats(mimic, 'multiplier', '1', where)[0]
        leader = (mimic.get('joint'), multiplier, _floats(mimic, 'offset', '0', where)[0])
    axis = _floats(element.find('axis'), 'xyz', '1 0 0', where)
    if kind != 'fixed' and not np.isclose(np.linalg.norm(axis), 1.0):
        raise DescriptionError(f'{where}: axis {axis} is not a unit vector')
    xyz, rpy = (_floats(origin, key, '0 0 0', where) for key in ('xyz', 'rpy'))
    return UrdfJoint(name, kind, parent.get('link'), child.get('link'), xyz, rpy, axis, leader)


def _in_tree_order(joints: list[UrdfJoint]) -> tuple[str, list[UrdfJoint]]:
    """Return the root link and the joints, parents first; raise on a loop or two roots."""
    children = {j.child for j in joints}
    roots = {j.parent for j in joints} - children
    if len(roots) != 1 or len(children) != len(joints):
        raise DescriptionError(f'the joints do not form one tree (roots: {sorted(roots)})')
    root = roots.pop()
    ordered, known = [], {root}
    remaining = list(joints)
    while remaining:
        ready = [j for j in remaining if j.parent in known]
        if not ready:
            raise DescriptionError('the joints form a loop')
        ordered += ready
        known.update(j.child for j in ready)
        remaining = [j for j in remaining if j not in ready]
    return root, ordered


class KinematicTree:
    """A URDF's joint tree; `transforms` and `link_poses` for a set of joint angles (rad)."""

    def __init__(self, urdf_text: str) -> None:
        try:
            robot = ElementTree.fromstring(urdf_text)
        except ElementTree.ParseError as error:
            raise DescriptionError(f'the URDF is not XML: {error}') from None
        self.root, self.joints = _in_tree_order([_joint(j) for j in robot.iter('joint')])
        names = {j.name for j in self.joints}
        for joint in self.joints:
            if joint.mimic and joint.mimic[0] not in names:
                raise DescriptionError(f'joint {joint.name!r} mimics unknown joint '
                                       f'{joint.mimic[0]!r}')
        self.movable = tuple(j.name for j in self.joints
                             if j.kind in MOVING_TYPES and j.mimic is None)
        self._origins = Rotation.from_euler('xyz', [j.rpy for j in self.joints])
        self._offsets = np.array([j.xyz for j in self.joints])
        self._axes = np.array([j.axis for j in self.joints])
        self._links = (self.root, *(j.child for j in self.joints))   # link k + 1 = joint k's child
        self._origin_matrices = self._origins.as_matrix()
        self._local = np.tile(np.eye(4), (len(self.joints), 1, 1))   # parent -> child, 4x4
        self._local[:, :3, 3] = self._offsets
        # Rodrigues: rotation(axis, angle) = I + sin(angle) K + (1 - cos(angle)) K^2.
        self._cross = np.cross(self._axes[:, None, :], -np.eye(3)[None, :, :])   # K per joint
        self._cross_squared = self._cross @ self._cross
        self._levels = self._depth_levels()

    def joint_angles(self, positions: Mapping[str, float]) -> NDArray:
        """Each joint's angle (rad): its own, its leader's x multiplier + offset, 0 if fixed."""
        angles = np.zeros(len(self.joints))
        for index, joint in enumerate(self.joints):
            if joint.kind == 'fixed':
                continue
            if joint.mimic:
                leader, multiplier, offset = joint.mimic
                angles[index] = multiplier * float(positions.get(leader, 0.0)) + offset
            else:
                angles[index] = float(positions.get(joint.name, 0.0))
        return angles

    def transforms(self, positions: Mapping[str, float]) -> list[Transform]:
        """One parent -> child transform per joint (what /tf would carry)."""
        angles = self.joint_angles(positions)
        rotations = (self._origins * Rotation.from_rotvec(self._axes * angles[:, None])).as_quat()
        return [Transform(j.parent, j.child, self._offsets[i], rotations[i])
                for i, j in enumerate(self.joints)]

    def fixed_transforms(self) -> list[Transform]:
        """Return the fixed joints' transforms (what /tf_static carries, once)."""
        return [t for t, j in zip(self.transforms({}), self.joints) if j.kind == 'fixed']

    def moving_transforms(self, positions: Mapping[str, float]) -> list[Transform]:
        """Return the moving joints named in positions and their mimics (what /tf carries).

        robot_state_publisher's rule: a joint not in the message is not published.
        """
        return [t for t, j in zip(self.transforms(positions), self.joints)
                if j.kind != 'fixed' and (j.mimic[0] if j.mimic else j.name) in positions]

    def joints_below(self, frames: list[str]) -> NDArray:
        """Return the indices of the joints whose child link is below one of these links."""
        below, indices = set(frames), []
        for index, joint in enumerate(self.joints):   # in tree order: parents first
            if joint.parent in below:
                below.add(joint.child)
                indices.append(index)
        return np.array(indices, dtype=int)

    def _depth_levels(self) -> list[tuple[NDArray, NDArray]]:
        """Joint indices by depth, each with its parent link's index (0 = the root)."""
        link_index = {link: index for index, link in enumerate(self._links)}
        depth = {self.root: 0}
        for joint in self.joints:   # in tree order: a parent's depth is known first
            depth[joint.child] = depth[joint.parent] + 1
        levels = []
        for level in range(1, max(depth.values(), default=0) + 1):
            joints = [i for i, j in enumerate(self.joints) if depth[j.child] == level]
            levels.append((np.array(joints),
                           np.array([link_index[self.joints[i].parent] for i in joints])))
        return levels

    def link_poses(self, positions: Mapping[str, float]) -> dict[str, tuple[NDArray, NDArray]]:
        """Every link's position (m) and rotation matrix (3x3) in the root frame.

        Homogeneous matrices, one vectorised product per depth of the tree: per link, scipy
        and numpy's call overheads cost more than the chain's arithmetic (foxglove_server
        builds the membrane from this at scene_rate_hz).
        """
        angles = self.joint_angles(positions)[:, None, None]
        local = self._local.copy()
        turns = (np.eye(3) + np.sin(angles) * self._cross
                 + (1.0 - np.cos(angles)) * self._cross_squared)
        local[:, :3, :3] = self._origin_matrices @ turns
        poses = np.empty((len(self._links), 4, 4))
        poses[0] = np.eye(4)
        for joints, parents in self._levels:
            poses[joints + 1] = poses[parents] @ local[joints]
        return {link: (poses[k, :3, 3], poses[k, :3, :3]) for k, link in enumerate(self._links)}
