# Parameters of the health-judge node
/**:
  ros__parameters:
    baseline_file: ""                 # baseline from `pantomon baseline`; "" = the model's (see params_file)
    params_file: ""                   # healthy model parameters; "" = the paper's operating point
    auto_detect: true                 # cut tests from the data when no test events arrive
    auto.threshold_mps2: 0.05
    auto.quiet_s: 10.0
    pre_s: 2.0
    max_test_s: 900.0
    end_grace_s: 2.0
    stale_timeout_s: 1.0              # accelerometers silent this long: /diagnostics STALE
    phase_timeout_s: 1.5              # phase_space heartbeat silent this long during a test: STALE, test UNKNOWN
    phase_grace_s: 2.0                # ... unless the same phase_space process sends its final message this soon
    diagnostics_period_s: 0.5
    early_decision: true              # find when the verdict became firm (decided_after_s)
    firm_verdicts: true               # publish a "firm" verdict during the test, as soon as it is firm
    worker_process: true              # analyse in a worker process (the node keeps receiving)
    accel_stream: imu
    input_poll_s: 0.01
    sensor_qos_depth: 5000
    vertical_axis: "+z"               # the accelerometers' up axis and sign (REP 103)
