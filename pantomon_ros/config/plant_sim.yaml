# Parameters of the simulated plant node
/**:
  ros__parameters:
    rate_hz: 1000.0                   # accelerometer sample rate, Hz
    oversample: 4                     # plant steps per sample
    block_hz: 100.0                   # blocks per simulated second (/clock and publish period)
    publish_clock: true               # be the rig's clock (/clock); the other nodes then use_sim_time
    time_scale: 1.0                   # simulated seconds per real second, at most (with publish_clock)
    lockstep: true                    # with publish_clock: wait for the exciter's commands while engaged
    lockstep_timeout_s: 3.0           # longest such wait (real time), s
    command_timeout_s: 0.5            # no shaker command this long: the shaker is released (safe state)
    accel_stream: imu                 # imu | batch | both
    params_file: ""                   # "" = the paper's operating point
    faults: [""]                      # e.g. ["dashpot_leak=0.9"]; settable at run time; nonlinear ones refused
    sensor.noise_std_mps2: 0.0
    sensor.bias_mps2: [0.0, 0.0, 0.0]
    sensor.range_g: 16.0
    sensor.resolution_mps2: 0.0
    seed: 0
    limits.stroke_m: 0.05             # commands beyond the shaker's limits are refused
    limits.force_n: 200.0
    limits.velocity_mps: 1.0
    limits.frequency_hz: 50.0
    sensor_qos_depth: 1000
