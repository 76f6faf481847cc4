# ROS parameters of the flipper_control nodes (ros2 run ... --ros-args --params-file <this>).
# Units are in the names; angles in rad. Read-only parameters need a restart to change.
# The /**/ keys apply under any namespace (bringup --namespace robot1, launch namespace:=...).
/**/servo_driver:
  ros__parameters:
    port: ''                        # '' = the mock's symlink for the namespace; a real Maestro: /dev/ttyACM0
    baud: 115200
    device_number: -1               # -1 = compact protocol; 0-127 = Pololu protocol (daisy chain)
    crc: false
    multiple_targets: true          # false for a Micro Maestro 6 (no Set Multiple Targets)
    command_timeout_s: 0.25
    feedback_rate: 20.0
    estop_lock_timeout_s: 0.5
    reply_timeout_s: 0.05            # one feedback exchange (4 x Get Position + Get Errors)
    command_max_age_s: 1.0          # commands stamped further from the driver clock: rejected
    park_s: 0.5                     # deactivate/shutdown: hold the safe pose, then pulses off
    maestro_serial_timeout_s: 0.0   # as set on the Maestro (docs/hardware.md); 0 = not set
    realtime_priority: 50           # SCHED_FIFO for the driver's threads (root or CAP_SYS_NICE;
                                    # else a warning and normal scheduling); 0 = off
    autostart: false
/**/mock_hardware:
  ros__parameters:
    link_path: ''                   # '' = /tmp/flipper_maestro, or /tmp/flipper_maestro_<robot>
    channel_count: 12
    serial_timeout_s: 0.0
    crc: false
    device_number: 12
    publish_rate: 50.0
    reply_latency_s: 0.002          # a Mini Maestro over USB (docs/hardware.md)
    servo_time_constant_s: 0.05     # simulated shaft lag
    servo_load: false               # membrane torque slows opening (stall above rated)
/**/gait_phase:
  ros__parameters:
    rate: 50.0                      # flipper/command (Hz); PWM servos take a pulse every 20 ms
    realtime_priority: 50           # SCHED_FIFO for the tick and its DDS threads, as the driver
    state_rate: 10.0
    default_preset: forward_85
/**/estimator:
  ros__parameters:
    geometry_file: ''               # '' = config/flipper_geometry.yaml of the package
    exact_model: false              # true: the exact model per message (0.5 ms), not its table (11 us)

/**/state_publisher:
  ros__parameters:
    publish_frequency: 20.0         # /tf at most this often (Hz), as robot_state_publisher

/**/foxglove_server:
  ros__parameters:
    host: 127.0.0.1                 # 0.0.0.0 opens the view (and its e-stop and cmd_vel) to the network
    port: 8765                      # Foxglove's default; 0 = any free port
    client_publish_topics: [cmd_vel, estop_request]
    services: [estop, reset_estop, flipper/start, flipper/stop]
    scene_rate_hz: 20.0             # transforms and membrane updates per second, at most
    forward_period_s: 0.05          # forward what arrived every 50 ms (20 Hz, as /tf); 0.02 for less latency
