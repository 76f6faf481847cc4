# The flipper model evaluated for one side.
string frame_id                  # the flipper's frame, its toe pivot (urdf/flipper_robot.urdf)
float64 servo_angle              # rad, spread servo output angle, 0..pi/2
float64 spread_angle             # rad, total spread of the fan, 0..pi
float64[4] toe_angles            # rad, rotation of toes a, b, e, f from closed (signed)
float64[4] sub_areas             # m^2, sub-flippers S1 (a-b), S2 (b-c), S3 (c-e), S4 (e-f)
float64 area                     # m^2, total spread area SJ
float64[4] tip_gaps              # m, toe-tip gaps a-b, b-c, c-e, e-f
float64[4] membrane_tension      # N, Ogden membrane force per sub-flipper
float64 servo_torque_required    # N*m, torque needed to hold this spread
float64 servo_torque_margin      # 1 - required / rated; negative = servo overloaded
float64 swing_speed              # m/s, UM = omega * r_omega
float64 thrust                   # N, propulsion force FM
float64 drag                     # N, drag from the incident water Fd
float64 reynolds                 # Reynolds number of the flow on the flipper (dimensionless)
