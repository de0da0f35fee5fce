# PI-FDI estimator parameters (wind EKF, DOB, isolator). ROS 2 params file; every node
# declares the ones it uses. In-process runs read the same file.
/**:
  ros__parameters:
    fdi:
      rate_hz: 500.0                # nominal estimator rate (= IMU rate) [Hz]; dt itself comes from stamps
    # --- edge of the estimator nodes (wind_ekf, dob, fault_isolator): inputs from other stacks ---
    sync_mode: exact                # input pairing: exact stamps (pifdi graph, bags) | latest (autopilot topics with their own stamps)
    sync_max_age_s: 0.05            # latest pairing: largest stamp gap accepted between an IMU sample and the held odom/commands [s]
    input_frame: frd_ned            # wind_ekf, dob: frame of incoming imu/odom/cmd_wrench: frd_ned (paper, PX4) | flu_enu (REP-103); outputs stay FRD/NED
    command_source: wrench          # wind_ekf, dob: command from cmd_wrench | motors (motor_commands through the allocation matrix)
    motor_command_units: newton     # motor_commands: thrust_n in newtons | normalized (u in [0, 1] through thrust_curve.*)
    thrust_curve:
      max_thrust_n: 0.0             # thrust per motor at u = 1; <= 0 means the airframe's per-motor maximum [N]
      linear_fraction: 1.0          # a in f = f_max (a u + (1 - a) u^2) [-]
    input_qos:                      # per input: reliable | best_effort (PX4's uXRCE-DDS bridge and MAVROS publish best effort)
      imu: reliable
      odom: reliable
      cmd_wrench: reliable
      motor_commands: reliable
      disturbance: reliable
      wind_moment: reliable
      air_data: reliable
    stamp_reset_jump_s: 1.0         # a stamp jumping back by more than this resets the estimators (bag loop, sim restart) [s]
    rate_tolerance: 0.25            # relative difference between the input stamp rate and fdi.rate_hz before /diagnostics WARN [-]
    stale_timeout_s: 2.0            # an input silent this long turns its /diagnostics STALE and the status to "no data" [s, wall]
    diagnostic_period_s: 1.0        # period of /diagnostics [s, wall]
    wind_ekf:
      bandwidth_rad_s: 50.0         # closed-loop bandwidth of the wind EKF, matched to the DOB (1/dob.tau_s); sets the random-walk noise [rad/s]
      accel_noise_m_s2: 0.05        # measurement noise std of the horizontal acceleration [m/s^2]
      initial_std_m_s: 5.0          # initial wind uncertainty (1 sigma) [m/s]
      backend: filterpy             # filterpy (ExtendedKalmanFilter per vehicle) | vectorized (batched twin)
      measurement: body_xy          # body_xy: IMU a_x, a_y, thrust-free (default) | ned_command: NED accel with thrust from the command (eq. 1 literally) | body_3d: 3-D wind from a_x, a_y, a_z (robust preset)
      publish_air_data: false       # publish air_data (pifdi_msgs/AirData: airspeed, thrust deficit), needed by the isolator's airspeed schedule and sign test
      vertical_bandwidth_rad_s: 5.0 # body_3d: bandwidth of the vertical wind channel, frozen while a fault is declared [rad/s]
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
      inhibit_on_saturation: false  # no new declaration while a motor command is at its limit (the vehicle at the edge of its authority)
      saturation_hold_s: 0.0        # inhibit_on_saturation: a saturation lasts this long after a motor last touched its limit (bridges chattering) [s]
      saturation_inhibit_max_ratio: 0.0   # inhibit_on_saturation: a statistic above this multiple of the threshold is declared even while saturated (pifdi-calibrate keeps the blocked samples below it too); 0 = no cap [-]
      saturation_exempt_complete: false   # inhibit_on_saturation: true = a residual with one motor's complete-failure signature (aligned with -m_i, fraction 0.9-1.2 of its thrust, at least isolation.complete_failure_min_loss_n) is declared even while saturated
      sequential: none              # none | cusum: a one-sided CUSUM on statistic/threshold beside the threshold test (whichever fires first)
      cusum_drift: 0.6              # cusum: drift nu, the fraction of the threshold the statistic must exceed to accumulate [-]
      cusum_limit_s: 0.2            # cusum: decision limit h on g = sum max(0, stat/threshold - nu) dt [s]; set by pifdi-calibrate --write-preset
    isolation:
      smoothing_s: 0.01             # low-pass time constant of the residual used for scores before a detection [s]
      severity_window_s: 1.0        # after a detection, severity uses the mean residual over this window [s]
      method: paper                 # paper: eq. 6 scores, eq. 7 norm | weighted_projection: scores on the axis-weighted residual, least-squares severity
      sign_test: false              # paper: loss-only hypothesis (eq. 6); true: loss vs gain decided by the thrust deficit
      complete_failure_fraction: 0.9   # a loss of at least this fraction is reported as a complete failure [-]
      complete_failure_min_loss_n: 0.0   # a loss is reported as complete only with at least this much thrust lost (0 = any) [N]
      complete_failure_lead: false      # true: a second, faster complete-failure test on the lead-compensated residual r + (dob.tau_s + smoothing_s) dr/dt, from the detection until the severity settles (paper: off)
      severity_delay_s: 0.06        # ... starting this long after the detection, once the DOB has settled (~3 dob.tau_s) [s]
    calibration:
      online: false                 # RLS estimate of C_moment from fault-free flight (frozen while a fault is suspected)
      forgetting: 0.999             # RLS forgetting factor per sample (time constant dt/(1-lambda) = 2 s at 500 Hz) [-]
      warmup_s: 3.0                 # with online calibration the detector arms this much later [s]
      freeze_fraction: 0.5          # learn only while the detector statistic is below this fraction of the threshold [-]
      converged_std_fraction: 0.05  # /diagnostics: an excited axis is converged when its 1-sigma is below this fraction of its nominal C_moment [-]
    baseline:
      reference_window_s: [1.0, 3.0]   # standard-DOB baseline: window (from start) of its trim reference [s]
