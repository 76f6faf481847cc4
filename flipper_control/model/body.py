"""The robot's body in the water: the stroke model's body, one time step at a time.

One body model for the prediction (model/stroke.predict_swim integrates a stroke's force
series) and for the mock's simulated pose (nodes/mock_hardware steps it from the simulated
servo shafts), so the two can only differ by what the servos really did:
  (m + m_added) dv/dt = F - c w|w|,  w = v + Va,  c = 1/2 rho CD A   (forward, body frame)
  I dr/dt = M - d r|r|,  I = (m + m_added)(L^2 + B^2)/12,  d = rho Cd T L^4 / 64  (+ left)
with the hull a box of length L, beam B and draft T = A / B (config/flipper_geometry.yaml);
d sums the cross-flow drag 1/2 rho Cd T |r x| (r x) of each slice over x in [-L/2, L/2].
v is the speed over ground and w the speed through the water: a current Va (toward -x, the
model's incident flow) drags the body backward as it does the flippers (water.current_acts_on
body_and_flippers; with flippers, w = v: section 6.3's other reading, docs/model.md H4).
Each flipper meets the flow Va + v -+ r * arm (flows): the body's own speed, so an open
flipper drags in the glide and a swing pushes less once the body moves (issue 27).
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


def yaw_inertia(geometry: Geometry) -> float:
    """I (kg m^2) about the vertical axis: the hull box's, with the water it carries."""
    body = geometry.body
    return moving_mass(geometry) * (body.hull_length_m**2 + body.hull_beam_m**2) / 12


def yaw_damping(geometry: Geometry) -> float:
    """D (N m s^2) of the hull's cross-flow moment d r|r|: rho Cd T L^4 / 64."""
    body = geometry.body
    draft = body.frontal_area_m2 / body.hull_beam_m
    return (geometry.water.density_kg_m3 * body.cross_flow_drag_coefficient * draft
            * body.hull_length_m**4 / 64)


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
        self.yaw_inertia = yaw_inertia(geometry)
        self.yaw_damping = yaw_damping(geometry)
        self.current_on_body = geometry.water.current_acts_on == 'body_and_flippers'
        self.pose = BodyPose()

    def flows(self, water_speed: float = 0.0) -> tuple[float, float]:
        """Return the flow (m/s, toward -x) each flipper meets: (left, right).

        The current plus the body's speed, less (left) or plus (right) the yaw rate times the
        arm: turning left, the left flipper moves slower through the water.
        """
        pose = self.pose
        through = pose.speed + water_speed
        turn = pose.yaw_rate * self.arm
        return through - turn, through + turn

    def step(self, dt: float, left_net_force: float, right_net_force: float,
             water_speed: float = 0.0) -> BodyPose:
        """Advance dt seconds under the two flippers' net forward forces (N) in a current Va."""
        pose = self.pose
        pose.speed = velocity_step(pose.speed, left_net_force + right_net_force, dt,
                                   self.mass, self.drag,
                                   water_speed if self.current_on_body else 0.0)
        moment = (right_net_force - left_net_force) * self.arm
        # Semi-implicit as velocity_step: the damping taken at the new rate, stable for any dt.
        pose.yaw_rate = (pose.yaw_rate + moment * dt / self.yaw_inertia) / (
            1.0 + self.yaw_damping * abs(pose.yaw_rate) * dt / self.yaw_inertia)
        pose.yaw += pose.yaw_rate * dt
        pose.x += pose.speed * math.cos(pose.yaw) * dt
        pose.y += pose.speed * math.sin(pose.yaw) * dt
        return pose
