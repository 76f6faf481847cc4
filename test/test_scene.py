"""The live view's scene against independent routes: scipy's rotations and Google's protobuf.

KinematicTree.link_poses chains homogeneous matrices one depth at a time; here each link
is composed from `transforms` (scipy rotations, one joint at a time). The membrane's
SceneUpdate is decoded by Google's protobuf with the schema the Foxglove SDK ships, not
read back through the SDK that encoded it.
"""

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from flipper_control.model.kinematics import SIDES
from flipper_control.robot.description import flipper_frame, toe_tip_frame, TOES, urdf_file
from flipper_control.robot.kinematic_tree import KinematicTree
from flipper_control.viewer.scene import RobotScene

pytestmark = pytest.mark.unit

TREE = KinematicTree(urdf_file().read_text())


def _composed(positions: dict[str, float]) -> dict[str, tuple[np.ndarray, Rotation]]:
    """Each link's pose: its parent's, then its joint's transform (scipy)."""
    poses = {TREE.root: (np.zeros(3), Rotation.identity())}
    for transform in TREE.transforms(positions):
        position, rotation = poses[transform.parent]
        poses[transform.child] = (position + rotation.apply(transform.translation),
                                  rotation * Rotation.from_quat(transform.rotation))
    return poses


def _random_positions(seed: int) -> dict[str, float]:
    angles = np.random.default_rng(seed).uniform(-1.5, 1.5, len(TREE.movable))
    return dict(zip(TREE.movable, angles.tolist()))


@pytest.mark.parametrize('seed', range(5))
def test_link_poses_are_the_urdf_transforms_composed(seed):
    positions = _random_positions(seed)
    poses = TREE.link_poses(positions)
    expected = _composed(positions)
    assert poses.keys() == expected.keys()
    for link, (position, rotation) in expected.items():
        assert np.allclose(poses[link][0], position, atol=1e-12), link
        assert np.allclose(poses[link][1], rotation.as_matrix(), atol=1e-12), link


def _decoded(update):
    """Decode a SceneUpdate's bytes with Google's protobuf and the SDK's own schema."""
    schema = update.get_schema()
    files = descriptor_pb2.FileDescriptorSet.FromString(bytes(schema.data))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    message = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    return message.FromString(bytes(update.encode()))


def test_the_membrane_is_pivot_tip_next_tip_in_each_flippers_frame():
    positions = _random_positions(7)
    update = _decoded(RobotScene(urdf_file().read_text()).membrane(positions, 1_500_000_007))
    poses = _composed(positions)
    assert [e.frame_id for e in update.entities] == [flipper_frame(side) for side in SIDES]
    for side, entity in zip(SIDES, update.entities):
        assert (entity.id, entity.frame_locked) == (f'{side}_membrane', True)
        assert (entity.timestamp.seconds, entity.timestamp.nanos) == (1, 500_000_007)
        [triangles] = entity.triangles
        points = np.array([[p.x, p.y, p.z] for p in triangles.points]).reshape(-1, 3, 3)
        pivot_position, pivot_rotation = poses[flipper_frame(side)]
        tips = np.array([pivot_rotation.inv().apply(poses[toe_tip_frame(side, toe)][0]
                                                    - pivot_position) for toe in TOES])
        assert len(points) == len(TOES) - 1   # one triangle per sub-flipper
        assert np.allclose(points[:, 0], 0.0, atol=1e-12)   # the toes' pivot
        assert np.allclose(points[:, 1], tips[:-1], atol=1e-12)
        assert np.allclose(points[:, 2], tips[1:], atol=1e-12)
        assert 0.0 < triangles.color.a < 1.0   # the bones show through


def _points(update) -> list[list[tuple]]:
    return [[(p.x, p.y, p.z) for p in entity.triangles[0].points] for entity in update.entities]


def test_the_kept_membrane_is_what_a_fresh_scene_draws_as_spread_and_swing_move():
    """The triangles are kept while only joints above the flipper frames (the swing) move."""
    urdf = urdf_file().read_text()
    scene = RobotScene(urdf)
    start = _random_positions(11)
    poses = [start, {**start, 'left_swing': 0.3}, {**start, 'right_spread_servo': 0.2},
             {**start, 'right_spread_servo': 0.2, 'right_swing': -0.4}, start]
    for index, positions in enumerate(poses):
        kept = _decoded(scene.membrane(positions, index))
        fresh = _decoded(RobotScene(urdf).membrane(positions, index))
        assert np.allclose(_points(kept), _points(fresh), atol=1e-12), index   # rounding
        assert kept.entities[0].timestamp.nanos == index   # the stamp is each call's own
    assert not any(TREE.joints[i].name.endswith('_swing')
                   for i in TREE.joints_below([flipper_frame(side) for side in SIDES]))
