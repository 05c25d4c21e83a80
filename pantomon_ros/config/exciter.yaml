# Parameters of the exciter node (ros2 run pantomon_ros exciter --ros-args --params-file exciter.yaml)
/**:
  ros__parameters:
    excitation.kind: release          # release | impulse | step | chirp | sine
    excitation.amplitude_m: 0.02      # release: preload of the frame, m
    excitation.hold_s: 3.0            # release: hold at the preload before the release, s
    excitation.approach_s: 5.0        # release: smooth approach from rest to the preload (order-11 smoothstep), s
    excitation.options: [""]          # other profile options NAME=VALUE, e.g. ["peak_force_n=40", "width_s=0.02"]
    duration_s: 75.0                  # test length after the release (release) / the start (others), s
    limits.stroke_m: 0.05
    limits.force_n: 200.0
    limits.velocity_mps: 1.0
    limits.frequency_hz: 50.0
    command_rate_hz: 200.0            # the commands' grid, Hz
    command_lead_s: 0.0               # send commands this far ahead of their stamps: 0 for a controller applying
                                      # them on receipt; the simulated rig (launch file) uses 0.3
    start_margin_s: 0.0               # the motion starts this long after the start request (simulated rig: 1.0)
    watchdog_timeout_s: 1.0           # accelerometers silent this long during a test -> abort; 0 disables
    accel_stream: imu                 # imu: sensor_msgs/Imu per sample; batch: <topic>/batch (Float64MultiArray)
    input_poll_s: 0.05                # take the waiting accelerometer messages this often, s
    params_file: ""                   # model parameters for the motion prediction; "" = the paper's
    test_id_prefix: test
