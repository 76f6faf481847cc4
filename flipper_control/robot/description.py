"""urdf/flipper_robot.urdf, generated from the model so that the drawing and the estimator agree.

The toe lengths come from config/flipper_geometry.yaml, the mimic multipliers from the
model's kinematics (model/kinematics.toe_angles is linear in the servo angle, so its value
at 1 rad is each toe's multiplier), the joint limits from the calibration and the servo
travel. `flipper_model urdf` writes the file; test_robot_description checks the checked-in
copy is what the current config generates.

Frames (REP 103: x forward, y left, z up): base_link is the body. Per side, a rowing stroke:
<side>_swing turns <side>_limb about the vertical at the rear of the body (positive swing
pushes the flipper backward); <side>_flipper is the toe pivot, with toe c along its -x,
pointing outward from the body, and the fan in its x-z plane, so the flipper's face meets
the water in the direction of the push; the toes turn about its y axis. <side>_spread_servo
turns the servo horn; toes a, b, e, f are mimic joints of it; <side>_toe_<t>_tip sits at
each toe's tip.
"""

import math
from pathlib import Path
from xml.etree import ElementTree

from flipper_control.hardware.calibration import Calibration, load_calibration
from flipper_control.model.geometry import Geometry, load_geometry
from flipper_control.model.kinematics import SERVO_TRAVEL_RAD, SIDES, toe_angles
from flipper_control.robot.errors import DescriptionError
from flipper_control.yaml_file import config_dir, package_share

ROBOT_NAME = 'flipper_robot'
BASE_FRAME = 'base_link'
ODOM_FRAME = 'odom'   # REP 105: the body's drift-free-over-short-times parent frame
MOVING_TOES = ('a', 'b', 'e', 'f')   # the order of model/kinematics.toe_angles
TOES = ('a', 'b', 'c', 'e', 'f')
# Visual sizes only (the model does not use them): the body box and the bone thickness.
BODY_SIZE_M = (0.20, 0.10, 0.05)
TOE_RADIUS_M = 0.002


def urdf_file() -> Path:
    """urdf/flipper_robot.urdf: the installed share copy, or the source tree's."""
    return package_share() / 'urdf' / f'{ROBOT_NAME}.urdf'


def flipper_frame(side: str) -> str:
    """Return the frame of a flipper's toe pivot (the frame_id of its estimates)."""
    return f'{side}_flipper'


def toe_tip_frame(side: str, toe: str) -> str:
    return f'{side}_toe_{toe}_tip'


def _side_sign(side: str) -> float:
    return 1.0 if side == 'left' else -1.0


def _vector(values) -> str:
    return ' '.join(f'{float(v):.10g}' for v in values)


def _link(robot: ElementTree.Element, name: str, geometry: ElementTree.Element | None = None,
          xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0)) -> None:
    link = ElementTree.SubElement(robot, 'link', name=name)
    if geometry is not None:
        visual = ElementTree.SubElement(link, 'visual')
        ElementTree.SubElement(visual, 'origin', xyz=_vector(xyz), rpy=_vector(rpy))
        ElementTree.SubElement(visual, 'geometry').append(geometry)


def _joint(robot: ElementTree.Element, name: str, kind: str, parent: str, child: str,
           xyz=(0.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0), axis=(0.0, 1.0, 0.0),
           limits: tuple[float, float, float, float] | None = None,
           mimic: tuple[str, float] | None = None) -> None:
    joint = ElementTree.SubElement(robot, 'joint', name=name, type=kind)
    ElementTree.SubElement(joint, 'parent', link=parent)
    ElementTree.SubElement(joint, 'child', link=child)
    ElementTree.SubElement(joint, 'origin', xyz=_vector(xyz), rpy=_vector(rpy))
    if kind == 'fixed':
        return
    ElementTree.SubElement(joint, 'axis', xyz=_vector(axis))
    lower, upper, effort, velocity = limits
    ElementTree.SubElement(joint, 'limit', lower=_vector([lower]), upper=_vector([upper]),
                           effort=_vector([effort]), velocity=_vector([velocity]))
    if mimic:
        ElementTree.SubElement(joint, 'mimic', joint=mimic[0], multiplier=_vector([mimic[1]]),
                               offset='0')


def _cylinder(length: float) -> ElementTree.Element:
    return ElementTree.Element('cylinder', radius=_vector([TOE_RADIUS_M]),
                               length=_vector([length]))


def _add_side(robot: ElementTree.Element, geometry: Geometry, calibration: Calibration,
              side: str) -> None:
    swing = calibration.joints[f'{side}_swing']
    spread = calibration.joints[f'{side}_spread_servo']
    effort = geometry.rated_torque_nm
    sign = _side_sign(side)
    _link(robot, f'{side}_limb')
    _joint(robot, f'{side}_swing', 'revolute', BASE_FRAME, f'{side}_limb',
           (-BODY_SIZE_M[0] / 2, sign * geometry.body.flipper_lateral_offset_m, 0.0),
           axis=(0.0, 0.0, sign),
           limits=(swing.angle_min_rad, swing.angle_max_rad, effort, swing.max_velocity_rad_s))
    pivot = flipper_frame(side)
    _link(robot, pivot, ElementTree.Element('sphere', radius=_vector([2 * TOE_RADIUS_M])))
    _joint(robot, f'{side}_flipper_mount', 'fixed', f'{side}_limb', pivot,
           rpy=(0.0, 0.0, -sign * math.pi / 2))
    servo_joint = f'{side}_spread_servo'
    _link(robot, f'{side}_spread_servo_horn')
    servo_limits = (*SERVO_TRAVEL_RAD, effort, spread.max_velocity_rad_s)
    _joint(robot, servo_joint, 'revolute', pivot, f'{side}_spread_servo_horn',
           limits=servo_limits)
    multipliers = dict(zip(MOVING_TOES, toe_angles(geometry, 1.0, side).tolist()))
    for toe in TOES:
        length = getattr(geometry, f'toe_{toe}')
        bone = f'{side}_toe_{toe}'
        # The bone lies along -x from the pivot: a cylinder's axis is z, turned onto x.
        _link(robot, bone, _cylinder(length), xyz=(-length / 2, 0.0, 0.0),
              rpy=(0.0, math.pi / 2, 0.0))
        if toe == 'c':
            _joint(robot, f'{side}_toe_c', 'fixed', pivot, bone)
        else:
            toe_limits = sorted(multipliers[toe] * t for t in SERVO_TRAVEL_RAD)
            _joint(robot, bone, 'revolute', pivot, bone,
                   limits=(*toe_limits, effort, abs(multipliers[toe]) * spread.max_velocity_rad_s),
                   mimic=(servo_joint, multipliers[toe]))
        _link(robot, toe_tip_frame(side, toe))
        _joint(robot, f'{bone}_tip', 'fixed', bone, toe_tip_frame(side, toe), (-length, 0.0, 0.0))


def robot_urdf(geometry: Geometry | None = None, calibration: Calibration | None = None) -> str:
    """Return the URDF text for a geometry and a calibration (defaults: config/)."""
    geometry = geometry or load_geometry()
    calibration = calibration or load_calibration(config_dir() / 'calibration.yaml')
    if geometry.pivot_offset != 0.0:
        raise DescriptionError(
            f'pivot_offset_m={geometry.pivot_offset:g}: the URDF puts every toe on one pivot; '
            'a pivot offset needs a second pivot frame per side (not built)')
    robot = ElementTree.Element('robot', name=ROBOT_NAME)
    robot.append(ElementTree.Comment(
        ' Generated by `flipper_model urdf` from config/flipper_geometry.yaml and '
        'config/calibration.yaml; do not edit by hand. '))
    body = ElementTree.Element('box', size=_vector(BODY_SIZE_M))
    _link(robot, BASE_FRAME, body)
    for side in SIDES:
        _add_side(robot, geometry, calibration, side)
    ElementTree.indent(robot)
    return '<?xml version="1.0"?>\n' + ElementTree.tostring(robot, encoding='unicode') + '\n'
