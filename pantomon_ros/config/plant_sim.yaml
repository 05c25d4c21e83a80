# Parameters of the simulated plant node
/**:
  ros__parameters:
    rate_hz: 1000.0                   # accelerometer sample rate, Hz
    oversample: 4                     # plant steps per sample
    block_hz: 100.0                   # blocks per simulated second (command hold / publish period)
    publish_clock: true               # be the rig's clock (/clock); the other nodes then use_sim_time
    time_scale: 1.0                   # simulated seconds per real second (with publish_clock)
    command_timeout_s: 0.5            # no shaker command this long: the shaker is released
    params_file: ""                   # "" = the paper's operating point
    faults: [""]                      # e.g. ["dashpot_leak=0.9"]; nonlinear faults are refused live
    sensor.noise_std_mps2: 0.0
    sensor.bias_mps2: [0.0, 0.0, 0.0]
    sensor.range_g: 16.0
    sensor.resolution_mps2: 0.0
    seed: 0
    sensor_qos_depth: 200
