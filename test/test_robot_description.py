"""urdf/flipper_robot.urdf against the model: ROS's URDF parser, the mimic ratios, the FK."""

import math

import numpy as np
import pytest
from urdf_parser_py.urdf import URDF

from flipper_control.hardware.calibration import JOINTS
from flipper_control.model.area import tip_gaps
from flipper_control.model.geometry import load_geometry
from flipper_control.model.kinematics import SERVO_TRAVEL_RAD, SIDES, toe_angles
from flipper_control.robot.description import (
    flipper_frame,
    MOVING_TOES,
    robot_urdf,
    toe_tip_frame,
    urdf_file,
)
from flipper_control.robot.errors import DescriptionError
from flipper_control.robot.kinematic_tree import KinematicTree

pytestmark = pytest.mark.unit

GEOMETRY = load_geometry()
SWEEP = np.linspace(*SERVO_TRAVEL_RAD, 91)


def test_the_checked_in_urdf_is_what_the_config_generates():
    assert urdf_file().read_text() == robot_urdf(), (
        'urdf/flipper_robot.urdf is stale: flipper_model urdf --out urdf/flipper_robot.urdf')


def test_ros_urdf_parser_reads_it_with_the_models_mimic_ratios():
    robot = URDF.from_xml_string(urdf_file().read_text())
    joints = {joint.name: joint for joint in robot.joints}
    assert set(JOINTS) <= set(joints)   # joint_states names drive the description
    for side in SIDES:
        ratios = toe_angles(GEOMETRY, 1.0, side)   # toe angle per servo radian
        for toe, ratio in zip(MOVING_TOES, ratios):
            mimic = joints[f'{side}_toe_{toe}'].mimic
            assert mimic.joint == f'{side}_spread_servo'
            assert mimic.multiplier == pytest.approx(ratio, abs=1e-9)
        assert abs(ratios[1]) == pytest.approx(1 / GEOMETRY.gear_ratio)   # b: 1/1.5625
        servo = joints[f'{side}_spread_servo']
        assert (servo.limit.lower, servo.limit.upper) == pytest.approx(SERVO_TRAVEL_RAD)
    assert robot.get_root() == 'base_link'


def _tips(tree: KinematicTree, side: str, servo: float) -> dict[str, np.ndarray]:
    """Toe tips in the flipper's own frame, from the forward kinematics."""
    poses = tree.link_poses({f'{side}_spread_servo': servo, f'{side}_swing': 0.37})
    pivot, rotation = poses[flipper_frame(side)]
    return {toe: rotation.T @ (poses[toe_tip_frame(side, toe)][0] - pivot) for toe in 'abcef'}


@pytest.mark.parametrize('side', SIDES)
def test_fk_toe_tips_give_the_models_gaps_and_spread(side):
    tree = KinematicTree(urdf_file().read_text())
    for servo in SWEEP:
        tips = _tips(tree, side, servo)
        c_axis = tips['c'] / np.linalg.norm(tips['c'])
        # Eq. 20 measures b-c and c-e at the inner toe's radius, along toe c.
        gaps = [np.linalg.norm(tips['a'] - tips['b']),
                np.linalg.norm(tips['b'] - c_axis * GEOMETRY.toe_b),
                np.linalg.norm(tips['e'] - c_axis * GEOMETRY.toe_e),
                np.linalg.norm(tips['f'] - tips['e'])]
        assert gaps == pytest.approx(tip_gaps(GEOMETRY, servo), abs=1e-9)
        for toe in 'abcef':
            assert np.linalg.norm(tips[toe]) == pytest.approx(getattr(GEOMETRY, f'toe_{toe}'),
                                                              abs=1e-9)
        cosine = tips['a'] @ tips['f'] / np.linalg.norm(tips['a']) / np.linalg.norm(tips['f'])
        assert math.acos(np.clip(cosine, -1, 1)) == pytest.approx(2 * servo, abs=1e-7)


def test_the_flipper_face_meets_the_water_in_the_push_direction():
    """Rowing: the fan's normal is the body's x, and positive swing moves it backward."""
    tree = KinematicTree(urdf_file().read_text())
    for side in SIDES:
        still = tree.link_poses({})[toe_tip_frame(side, 'c')][0]
        pushed = tree.link_poses({f'{side}_swing': 0.3})[toe_tip_frame(side, 'c')][0]
        assert pushed[0] < still[0]
        _, rotation = tree.link_poses({})[flipper_frame(side)]
        assert abs((rotation @ [0.0, 1.0, 0.0])[0]) == pytest.approx(1.0)


@pytest.mark.parametrize('text, message', [
    ('<robot', 'not XML'),
    ('<robot><joint name="j" type="prismatic"><parent link="a"/><child link="b"/></joint>'
     '</robot>', "type 'prismatic'"),
    ('<robot><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<axis xyz="1 1 0"/></joint></robot>', 'not a unit vector'),
    ('<robot><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<origin xyz="0 nan 0"/></joint></robot>', 'finite numbers'),
    ('<robot><joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>'
     '<joint name="k" type="fixed"><parent link="b"/><child link="a"/></joint></robot>',
     'one tree'),
    ('<robot><joint name="j" type="revolute"><parent link="a"/><child link="b"/>'
     '<mimic joint="ghost"/></joint></robot>', "unknown joint 'ghost'"),
])
def test_a_bad_urdf_is_a_clear_error(text, message):
    with pytest.raises(DescriptionError, match=message):
        KinematicTree(text)


def test_a_pivot_offset_is_refused_rather_than_drawn_wrong():
    with pytest.raises(DescriptionError, match='pivot_offset_m=0.005'):
        robot_urdf(GEOMETRY.with_pivot_offset(0.005))


def test_an_unwritable_urdf_or_layout_output_is_one_line(tmp_path, capsys):
    from flipper_control.tools.model_cli import main as flipper_model
    from flipper_control.viewer.layout import main as layout

    missing = tmp_path / 'no' / 'file'
    assert flipper_model(['urdf', '--out', str(missing)]) == 2
    assert layout(['--out', str(missing)]) == 2
    err = capsys.readouterr().err
    assert err.count(f'cannot write {missing}: No such file or directory') == 2
