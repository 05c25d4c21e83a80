# Parameters of the health-judge node
/**:
  ros__parameters:
    baseline_file: ""                 # model parameter file; "" = the paper's operating point
    auto_detect: true
    auto.threshold_mps2: 0.05
    auto.quiet_s: 10.0
    pre_s: 2.0
    max_test_s: 900.0
    end_grace_s: 2.0
    stale_timeout_s: 1.0
    sensor_qos_depth: 1000
    vertical_axis: 2
