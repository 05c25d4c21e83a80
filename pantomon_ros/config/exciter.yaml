# Parameters of the exciter node (ros2 run pantomon_ros exciter --ros-args --params-file exciter.yaml)
/**:
  ros__parameters:
    excitation.kind: release          # release | impulse | step | chirp | sine
    excitation.amplitude_m: 0.02      # release: preload of the frame, m
    excitation.hold_s: 2.0            # release: hold at the preload before the release, s
    excitation.approach_s: 3.0        # release: smooth approach from rest to the preload, s
    excitation.options: [""]          # other profile options NAME=VALUE, e.g. ["peak_force_n=40", "width_s=0.02"]
    duration_s: 75.0                  # test length after the release (release) / the start (others), s
    limits.stroke_m: 0.05
    limits.force_n: 200.0
    limits.velocity_mps: 1.0
    limits.frequency_hz: 50.0
    command_rate_hz: 200.0
    watchdog_timeout_s: 1.0           # accelerometers silent this long during a test -> abort; 0 disables
    params_file: ""                   # model parameters for the motion prediction; "" = the paper's
    test_id_prefix: test
