# Case 2 in a world that is not the model (issue 16): case2's wind, gust and fault draws
# (the same per trial index) plus the imperfections of a real vehicle, drawn per trial from
# the ranges below (docs/realistic.md says where each comes from). Each parameter draws from
# its own stream, so the wind/gust/fault draws are case2's and a parameter's draw does not
# depend on which other groups are drawn (`pifdi-robustness` runs each group alone).
# A draw spec is a fixed value, {uniform: [lo, hi]} (each element alike) or
# {uniform: [[lo, hi], ...]} (one pair per element); per-motor parameters draw one per motor.
name: case2_realistic
description: >
  Case 2's envelope (0-15 m/s mean wind in any direction, Dryden turbulence, a random
  1-cosine gust, a 5-40 % loss on a random motor at 4-7 s) on a vehicle with IMU biases
  (constant and random walk), IMU noise, a vibration line at the rotor speed, scale-factor
  and misalignment errors, per-motor thrust-coefficient and rotor-lag spread, a
  centre-of-gravity offset, mass, drag and C_moment errors, motor-command latency and PWM
  quantisation.
seed: 21                       # evaluation master seed (trial i uses seed*1e6 + i); never used for tuning
calibration_seed: 9            # master seed of the calibration runs (distinct trials)
n_trials: 300                  # faulty trials
fault_free_trials: 300         # fault-free trials (false alarms)
duration_s: 10.0               # per trial [s]
altitude_m: 10.0               # hover altitude / Dryden altitude [m]
ranges:
  mean_speed_m_s: [0.0, 15.0]        # uniform [m/s]
  mean_direction_deg: [0.0, 360.0]   # uniform, toward [deg]
  turbulence_w20: mean_wind          # W20 of the Dryden model: mean_wind (W20 = mean speed) or a number [m/s]
  gust_magnitude_m_s: [0.0, 8.0]     # uniform [m/s]
  gust_direction_deg: [0.0, 360.0]   # uniform [deg]
  gust_duration_s: [2.0, 8.0]        # uniform [s]
  gust_peak_at_fault_fraction: 0.3   # share of trials whose gust peaks at the fault time
  gust_peak_s: [1.5, 9.0]            # otherwise the peak time is uniform in this window [s]
  fault_time_s: [4.0, 7.0]           # uniform [s]
  fault_fraction: [0.05, 0.40]       # uniform loss fraction of the motor's thrust
  fault_mode: partial_loss
imperfections:                       # group -> {parameter: draw}; uniform unless fixed
  accel_bias:
    sensors.accel_bias_m_s2: {uniform: [-0.2, 0.2]}              # each axis [m/s^2]
    sensors.accel_bias_walk_m_s2_sqrt_s: 0.002                   # random walk [m/s^2/sqrt(s)]
  gyro_bias:
    sensors.gyro_bias_rad_s: {uniform: [-0.005, 0.005]}          # each axis [rad/s]
    sensors.gyro_bias_walk_rad_s_sqrt_s: 0.0002                  # random walk [rad/s/sqrt(s)]
  imu_noise:
    sensors.accel_noise_m_s2: {uniform: [0.05, 0.3]}             # per sample at 500 Hz; nominal 0.05 [m/s^2]
    sensors.gyro_noise_rad_s: {uniform: [0.003, 0.015]}          # per sample; nominal 0.003 [rad/s]
  vibration:
    sensors.accel_vibration_m_s2: {uniform: [0.0, 0.5]}          # line at the rotor speed, each axis [m/s^2]
  scale_misalignment:
    sensors.accel_scale_error: {uniform: [-0.01, 0.01]}          # +-1 % each axis
    sensors.gyro_scale_error: {uniform: [-0.01, 0.01]}
    sensors.accel_misalignment_rad: {uniform: [-0.01745, 0.01745]}   # up to 1 deg about each axis [rad]
    sensors.gyro_misalignment_rad: {uniform: [-0.01745, 0.01745]}
  thrust_coefficients:
    truth.thrust_scale: {uniform: [0.95, 1.05]}                  # per motor, +-5 % of nominal
  rotor_lags:
    truth.rotor_time_constant_scale: {uniform: [0.75, 2.0]}      # per motor: 0.015-0.04 s (model 0.02 s)
  cog_offset:
    truth.cog_offset_m: {uniform: [-0.01, 0.01]}                 # x and y, up to 1 cm [m]
  mass:
    truth.mass_scale: {uniform: [0.95, 1.05]}                    # +-5 % against nominal
  drag:
    truth.c_drag_scale: {uniform: [0.7, 1.3]}                    # +-30 %
  c_moment:
    truth.c_moment_scale: {uniform: [0.7, 1.3]}                  # +-30 %
  latency:
    truth.motor_latency_s: {uniform: [0.0, 0.01]}                # 0-10 ms [s]
  pwm:
    truth.throttle_resolution: 0.001                             # 1 us steps of a 1000-2000 us PWM
severity_bands: [0.05, 0.10, 0.20, 0.30, 0.40]   # band edges for the metrics
wind_bands_m_s: [0.0, 5.0, 10.0, 15.0]           # band edges for the metrics [m/s]
threshold_n_m: 0.3996            # paper-faithful threshold: case2's (calibrated in today's world, seed 9)
