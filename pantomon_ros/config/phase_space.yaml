# Parameters of the phase-space node
/**:
  ros__parameters:
    auto_detect: true                 # cut tests from the data when no test events arrive
    auto.threshold_mps2: 0.05
    auto.quiet_s: 10.0
    pre_s: 2.0
    max_test_s: 900.0
    end_grace_s: 2.0
    vertical_axis: "+z"               # the accelerometers' up axis and sign (REP 103)
    max_points: 2000                  # trajectory points per DOF in a phase message
    heartbeat_s: 0.25                 # 'recording' heartbeat during a test (the judge watches it)
    accel_stream: imu
    input_poll_s: 0.01
    sensor_qos_depth: 5000
