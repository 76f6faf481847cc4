# Geometry and constants of the flipper model (paper-notes.md; SI units).
# Every number the model uses comes from here; docs/model.md explains each choice.
toe_lengths_m:          # toe bones a, b, c, e, f (c is fixed, the symmetry axis)
  a: 0.065
  b: 0.070
  c: 0.067
  e: 0.085
  f: 0.077
gear_ratio: 1.5625      # 2-stage / 1-stage teeth: toes b and e turn servo/1.5625
pivot_offset_m: 0.0     # L1 (O2B = O3B); not given by the paper; see docs/model.md
servo_range_rad: [0.0, 1.5707963267948966]   # servo output 0..90 deg
flipper_width_m: 0.14   # D, maximum flipper width (Reynolds number)
swing_radius_m: 0.09    # r_omega: UM = omega * r_omega, from the CFD of section 5.2 and
                        # appendix 4 (docs/model.md, "H2"); not fitted to the swims

membrane:
  # 3rd-order incompressible Ogden model (eqs. 16-19); mu in Pa (paper: 0.45, read as MPa)
  mu_pa: [450000.0, 450000.0, 450000.0]
  alpha: [2.0, 2.0, 2.0]
  thickness_m: 0.001            # K
  unit_width_m: 0.001           # dR, width of one research unit
  # End force per sub-flipper at full spread that the servo torque budget allows (N):
  # sub-flippers 1 (a-b), 2 (b-c), 3 (c-e), 4 (e-f) take the forces of toes a, b, e, f.
  design_end_force_n: [4.15, 6.0, 6.0, 4.15]

servo:
  rated_torque_nm: 1.3729       # 14 kg*cm
  speed_rad_s: 5.5              # typical IP67 12 kg*cm servo: about 0.19 s per 60 deg

water:
  density_kg_m3: 1000.0
  viscosity_pa_s: 0.00101      # zeta
  drag_coefficient: 1.0         # CD for Re < reynolds_limit
  drag_coefficient_above_limit: 1.0   # no data in the paper above the limit; kept at 1
  reynolds_limit: 200000.0
  force_form: paper             # paper: CD rho S U|U| (no 1/2); textbook: 1/2 CD rho S U|U|
  incidence_angle_rad: 1.5707963267948966   # gamma, flow normal to the flipper surface
  flow_form: relative           # relative: forces from UM - Va (the CFD's zero at Va = UM);
                                # literal: eqs. 21-23 as printed (thrust from UM alone)
  current_acts_on: body_and_flippers   # or flippers: section 6.3's "the same distance as
                                # still water while Va < UM" needs the current off the body

body:                            # simple body model of the stroke model (not in the paper)
  mass_kg: 1.5
  added_mass_kg: 0.5
  drag_coefficient: 0.9
  frontal_area_m2: 0.008
  flipper_lateral_offset_m: 0.07   # flipper force line from the body axis (yaw moment arm)
  # The hull, for yaw (the paper gives no size): a box of this length and beam whose
  # draft is frontal_area_m2 / hull_beam_m (0.08 m). Yaw inertia (m + m_added)(L^2 + B^2)/12;
  # cross-flow damping rho Cd T L^4 / 64 (N m s^2): the drag of each slice of the hull
  # swinging sideways at r x, summed (docs/model.md, "stroke model").
  hull_length_m: 0.30              # about three toe lengths
  hull_beam_m: 0.10                # between the flipper pivots (2 x 0.07 less the mounts)
  cross_flow_drag_coefficient: 1.0 # a flat-sided box broadside to the flow

flipper_types:                   # the paper's comparison flippers (section 6.2; docs/model.md "S2")
  passive_folding:               # folds in recovery when drag beats the folding force
    holding_force_n: 0.01
    open_time_constant_s: 0.02   # the water opens it in the push
    close_time_constant_s: 0.05  # drag folds it in the recovery
  passive_spring:                # a spring holds it open; drag must beat it to close it
    holding_force_n: 0.02
    open_time_constant_s: 0.02
    close_time_constant_s: 0.05
