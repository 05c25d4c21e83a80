"""What the live graph needs beyond the method, ROS-free: cutting the accelerometer streams into tests,
the judging loop with its worker process, watchdogs and schedulers driven by a clock passed in."""
