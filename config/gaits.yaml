# Gait presets (flipperctl set-gait --preset NAME, SetGait with params.preset, Swim goals).
# Angles: a number is radians; a string with a unit ("155 deg", "1.2 rad") is converted.
# Spreads are TOTAL flipper spreads (0..180 deg). Rates in rad/s, times in s.
# From the paper's experiments (section 6); the swing rates above the servo speed are
# clipped by gait_phase to the calibrated max_velocity_rad_s, with a warning.
defaults:
  closed_spread: 0 deg
  swing_amplitude: 0.8
  recover_velocity: 2.0
  glide_duration: 0.3
presets:
  forward_35:   {left_spread: 35 deg, right_spread: 35 deg, push_velocity: 13.0}
  forward_35_16: {left_spread: 35 deg, right_spread: 35 deg, push_velocity: 16.0}
  forward_35_20: {left_spread: 35 deg, right_spread: 35 deg, push_velocity: 20.0}
  forward_85:   {left_spread: 85 deg, right_spread: 85 deg, push_velocity: 16.0}
  forward_155:  {left_spread: 155 deg, right_spread: 155 deg, push_velocity: 20.0}
  turn_left_155: {left_spread: 20 deg, right_spread: 155 deg, push_velocity: 20.0}
  turn_left_85:  {left_spread: 20 deg, right_spread: 85 deg, push_velocity: 20.0}
  turn_left_65:  {left_spread: 20 deg, right_spread: 65 deg, push_velocity: 20.0}
  turn_right_155: {left_spread: 155 deg, right_spread: 20 deg, push_velocity: 20.0}
  flow_45:      {left_spread: 45 deg, right_spread: 45 deg, push_velocity: 15.0}
  flow_145:     {left_spread: 145 deg, right_spread: 145 deg, push_velocity: 15.0}
  # fig. 20(v): the swing raised above the current (UM = 1.2 x a current of 1.2 x the
  # 15 rad/s swing's UM; model/experiments.py)
  flow_45_fast: {left_spread: 45 deg, right_spread: 45 deg, push_velocity: 21.6}
  # fig. 21(ii): the recovery with the spread kept open at 145 deg (it drags backward)
  kept_open_145: {left_spread: 145 deg, right_spread: 145 deg, push_velocity: 15.0,
                  closed_spread: 145 deg}
