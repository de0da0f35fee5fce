# PI-FDI estimator parameters (wind EKF, DOB, isolator). ROS 2 params file; every node
# declares the ones it uses. In-process runs read the same file.
/**:
  ros__parameters:
    fdi:
      rate_hz: 500.0                # nominal estimator rate (= IMU rate) [Hz]; dt itself comes from stamps
    wind_ekf:
      bandwidth_rad_s: 15.0         # closed-loop bandwidth of the wind EKF; sets the random-walk noise [rad/s]
      accel_noise_m_s2: 0.05        # measurement noise std of the horizontal acceleration [m/s^2]
      initial_std_m_s: 5.0          # initial wind uncertainty (1 sigma) [m/s]
      backend: filterpy             # filterpy (ExtendedKalmanFilter per vehicle) | vectorized (batched twin)
    dob:
      tau_s: 0.02                   # Q-filter time constant of the DOB, Q(s) = 1/(tau s + 1) [s]
    detector:
      threshold_n_m: 0.08           # residual-norm threshold [N m]; set by pifdi-calibrate
      debounce_samples: 5           # consecutive samples above threshold before a fault is declared [-]
      arm_time_s: 1.0               # detector disarmed this long after the first sample (filter start-up) [s]
    isolation:
      smoothing_s: 0.01             # low-pass time constant of the residual used for scores/severity [s]
    baseline:
      reference_window_s: [1.0, 3.0]   # standard-DOB baseline: window (from start) of its trim reference [s]
