# Servo calibration per joint (units in the key names; angles in rad).
# spread joints: joint angle = the spread servo's output angle, 0 (closed) .. pi/2 (open).
# swing joints: limb paddling angle, 0 = neutral.
# speed / acceleration: Maestro units, (0.25 us)/(10 ms) and (0.25 us)/(10 ms)/(80 ms); 0 = unlimited.
# max_velocity_rad_s: what the servo really turns (the gait clips to it).
joints:
  left_spread_servo:
    channel: 0
    pulse_min_us: 1000.0
    pulse_max_us: 2000.0
    angle_min_rad: 0.0
    angle_max_rad: 1.5707963267948966
    neutral_rad: 0.0
    direction: 1
    speed: 0
    acceleration: 0
    max_velocity_rad_s: 5.5
  left_swing:
    channel: 1
    pulse_min_us: 1000.0
    pulse_max_us: 2000.0
    angle_min_rad: -0.8
    angle_max_rad: 0.8
    neutral_rad: 0.0
    direction: 1
    speed: 0
    acceleration: 0
    max_velocity_rad_s: 5.5
  right_spread_servo:
    channel: 2
    pulse_min_us: 1000.0
    pulse_max_us: 2000.0
    angle_min_rad: 0.0
    angle_max_rad: 1.5707963267948966
    neutral_rad: 0.0
    direction: -1
    speed: 0
    acceleration: 0
    max_velocity_rad_s: 5.5
  right_swing:
    channel: 3
    pulse_min_us: 1000.0
    pulse_max_us: 2000.0
    angle_min_rad: -0.8
    angle_max_rad: 0.8
    neutral_rad: 0.0
    direction: -1
    speed: 0
    acceleration: 0
    max_velocity_rad_s: 5.5
