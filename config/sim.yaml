# Simulator (truth plant, sensors, controller) parameters. ROS 2 params file: the
# simulator node reads its section; in-process runs merge it after airframe.yaml.
/**:
  ros__parameters:
    truth:
      inertia_scale: 1.1            # J_true = inertia_scale * J_n (paper: 10 % model mismatch) [-]
      c_moment_scale: 1.0           # C_moment,true = scale * nominal C_moment [-]
      wind_moment_law: paper_eq2    # wind-moment law of the truth plant: paper_eq2 | flapping
      rotor_time_constant_s: 0.02   # true rotor lag time constant [s]
    sim:
      rate_hz: 1000.0               # RK4 integration rate [Hz]; an integer multiple of sensors.imu_rate_hz
    sensors:
      imu_rate_hz: 500.0            # IMU / estimator sample rate [Hz]
      gyro_noise_rad_s: 0.003       # gyro white noise, std per sample [rad/s]
      gyro_bias_rad_s: [0.0, 0.0, 0.0]     # constant gyro bias FRD [rad/s]
      accel_noise_m_s2: 0.05        # accelerometer white noise, std per sample [m/s^2]
      accel_bias_m_s2: [0.0, 0.0, 0.0]     # constant accelerometer bias FRD [m/s^2]
      velocity_noise_m_s: 0.02      # velocity (NED) white noise, std per sample [m/s]
      attitude_noise_rad: 0.001     # attitude white noise, std per axis per sample [rad]
    controller:
      kp_pos: [1.5, 1.5, 4.0]       # position gain N, E, D [1/s^2]
      kd_pos: [2.2, 2.2, 4.0]       # velocity gain N, E, D [1/s]
      ki_pos: [0.4, 0.4, 1.0]       # position integral gain N, E, D [1/s^3]
      kr_att: [4.0, 4.0, 3.0]       # attitude gain roll, pitch, yaw [N m/rad]
      kw_att: [0.5, 0.5, 0.6]       # body-rate damping roll, pitch, yaw [N m s/rad]
      ki_att: [8.0, 8.0, 4.0]       # attitude integral gain [N m/(rad s)]
      tilt_max_deg: 40.0            # tilt limit of the position loop [deg]
      att_integral_limit_n_m: 2.0   # anti-windup: limit of the attitude integral torque [N m]
      accel_filter_tau_s: 0.05      # low-pass on the position loop's acceleration demand (keeps sensor noise out of the attitude setpoint) [s]
      dob_feedforward: true         # subtract the controller's own DOB estimate from the torque command (DOB-based control)
      dob_tau_s: 0.02               # Q-filter time constant of the controller's DOB [s]
      reconfigure_on_failure: false # on a complete failure reported by the FDI, drop that motor from the allocation (yaw given up first)
      failure_strategy: drift       # after that reconfiguration: drift (altitude first: level, drift with the wind so the airspeed and wind moment decay, thrust holds the vertical force; heading as weathervane) | weathervane (hold position, turn so the wind moment is one the remaining motors balance with yaw held; needs the flapping law to have an effect) | yaw_last (hold position, yaw takes what is left)
      failure_trim_margin_n_m: 0.4  # margin, in every direction, of the torque the remaining motors trim at with yaw balanced [N m]
      failure_wind_tau_s: 0.5       # low-pass time constant of the wind-moment estimate (controller DOB) the failure strategy uses [s]
      failure_yaw_rate_max_rad_s: 1.5   # yaw-rate limit of the heading loop after a failure [rad/s]
