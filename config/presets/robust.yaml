# Robust detector preset (ROS 2 params file), merged after config/fdi.yaml:
#   pifdi-montecarlo --params config/presets/robust.yaml
# Written by `pifdi-calibrate --scenario case2 --params config/presets/robust.yaml --write-preset config/presets/robust.yaml` from fault-free
# Monte Carlo trials on the calibration seed: the threshold is margin x the largest detector
# statistic seen at each estimated airspeed (upper envelope, non-decreasing).
/**:
  ros__parameters:
    detector:
      threshold_mode: airspeed_schedule   # fixed | airspeed_schedule
      axis_weights: [1.00, 1.00, 0.25]   # weights of roll, pitch, yaw in the detector's residual norm [-]
      schedule_airspeed_m_s: [0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0]   # estimated horizontal airspeed breakpoints [m/s]
      schedule_threshold_n_m: [0.0481, 0.0690, 0.1215, 0.1759, 0.2165, 0.2165, 0.2460, 0.2914, 0.2914, 0.2914, 0.2914]   # threshold at each breakpoint, linear in between [N m]
    isolation:
      sign_test: true              # loss or gain: decide mirror-pair ties with the thrust deficit (accelerometer z)
      complete_failure_fraction: 0.9   # a loss of at least this fraction is reported as a complete failure [-]
