"""The robot's body in the water: the stroke model's body, one time step at a time.

One body model for the prediction (model/stroke.predict_swim integrates a stroke's force
series) and for the mock's simulated pose (nodes/mock_hardware steps it from the simulated
servo shafts), so the two can only differ by what the servos really did:
  (m + m_added) dv/dt = F - c w|w|,  w = v + Va,  c = 1/2 rho CD A   (forward, body frame)
  yaw rate = yaw moment / yaw damping                                  (+ turns left)
v is the speed over ground and w the speed through the water: a current Va (toward -x, the
model's incident flow) drags the body backward as it does the flippers.
"""

from dataclasses import dataclass
import math

from flipper_control.model.geometry import Geometry


def body_drag_coefficient(geometry: Geometry) -> float:
    """C of the body's drag c v|v| (kg/m): 1/2 rho CD A."""
    body = geometry.body
    return 0.5 * geometry.water.density_kg_m3 * body.drag_coefficient * body.frontal_area_m2


def moving_mass(geometry: Geometry) -> float:
    """Mass (kg) the forces accelerate: the body's and the water it carries along."""
    return geometry.body.mass_kg + geometry.body.added_mass_kg


def velocity_step(velocity: float, force: float, dt: float, mass: float, drag: float,
                  water_speed: float = 0.0) -> float:
    """Return the speed over ground (m/s) after dt.

    Semi-implicit Euler on the speed through the water, the drag term taken implicitly:
    stable for any step.
    """
    through = velocity + water_speed
    return (through + force * dt / mass) / (1.0 + drag * abs(through) * dt / mass) - water_speed


@dataclass
class BodyPose:
    """Planar pose in the world frame (m, rad) and the body-frame speeds (m/s, rad/s)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    speed: float = 0.0
    yaw_rate: float = 0.0


class SwimmingBody:
    """Integrates the pose from the flipper forces, step by step (plain floats, no numpy)."""

    def __init__(self, geometry: Geometry) -> None:
        body = geometry.body
        self.mass = moving_mass(geometry)
        self.drag = body_drag_coefficient(geometry)
        self.arm = body.flipper_lateral_offset_m
        self.yaw_damping = body.yaw_damping_nms_per_rad
        self.pose = BodyPose()

    def step(self, dt: float, left_net_force: float, right_net_force: float,
             water_speed: float = 0.0) -> BodyPose:
        """Advance dt seconds under the two flippers' net forward forces (N) in a current Va."""
        pose = self.pose
        pose.speed = velocity_step(pose.speed, left_net_force + right_net_force, dt,
                                   self.mass, self.drag, water_speed)
        pose.yaw_rate = (right_net_force - left_net_force) * self.arm / self.yaw_damping
        pose.yaw += pose.yaw_rate * dt
        pose.x += pose.speed * math.cos(pose.yaw) * dt
        pose.y += pose.speed * math.sin(pose.yaw) * dt
        return pose
