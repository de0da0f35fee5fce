# PI-FDI estimator parameters (wind EKF, DOB, isolator). ROS 2 params file; every node
# declares the ones it uses. In-process runs read the same file.
/**:
  ros__parameters:
    fdi:
      rate_hz: 500.0                # nominal estimator rate (= IMU rate) [Hz]; dt itself comes from stamps
    wind_ekf:
      bandwidth_rad_s: 50.0         # closed-loop bandwidth of the wind EKF, matched to the DOB (1/dob.tau_s); sets the random-walk noise [rad/s]
      accel_noise_m_s2: 0.05        # measurement noise std of the horizontal acceleration [m/s^2]
      initial_std_m_s: 5.0          # initial wind uncertainty (1 sigma) [m/s]
      backend: filterpy             # filterpy (ExtendedKalmanFilter per vehicle) | vectorized (batched twin)
      measurement: body_xy          # body_xy: IMU a_x, a_y, thrust-free (default) | ned_command: NED accel with thrust from the command (eq. 1 literally)
    dob:
      tau_s: 0.02                   # Q-filter time constant of the DOB, Q(s) = 1/(tau s + 1) [s]
    detector:
      threshold_n_m: 0.2327           # residual-norm threshold [N m]; set by pifdi-calibrate
      debounce_samples: 5           # consecutive samples above threshold before a fault is declared [-]
      arm_time_s: 1.0               # detector disarmed this long after the first sample (filter start-up) [s]
      threshold_mode: fixed         # fixed (threshold_n_m) | airspeed_schedule (table below; see config/presets/robust.yaml)
      axis_weights: [1.0, 1.0, 1.0] # weights of roll, pitch, yaw residual in the detector's norm (paper: 1, 1, 1) [-]
      schedule_airspeed_m_s: [0.0]  # airspeed_schedule: estimated horizontal airspeed breakpoints [m/s]
      schedule_threshold_n_m: [0.2327]   # airspeed_schedule: threshold at each breakpoint, linear in between [N m]
    isolation:
      smoothing_s: 0.01             # low-pass time constant of the residual used for scores before a detection [s]
      severity_window_s: 1.0        # after a detection, severity uses the mean residual over this window [s]
      sign_test: false              # paper: loss-only hypothesis (eq. 6); true: loss vs gain decided by the thrust deficit
      complete_failure_fraction: 0.9   # a loss of at least this fraction is reported as a complete failure [-]
      severity_delay_s: 0.06        # ... starting this long after the detection, once the DOB has settled (~3 dob.tau_s) [s]
    calibration:
      online: false                 # RLS estimate of C_moment from fault-free flight (frozen while a fault is suspected)
      forgetting: 0.999             # RLS forgetting factor per sample (time constant dt/(1-lambda) = 2 s at 500 Hz) [-]
      warmup_s: 3.0                 # with online calibration the detector arms this much later [s]
      freeze_fraction: 0.5          # learn only while the detector statistic is below this fraction of the threshold [-]
    baseline:
      reference_window_s: [1.0, 3.0]   # standard-DOB baseline: window (from start) of its trim reference [s]
