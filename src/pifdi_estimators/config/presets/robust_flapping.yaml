# Robust detector preset for the flapping world (ROS 2 params file): the same detector as
# robust.yaml, its airspeed schedule calibrated with the flapping wind-moment law. Merge it
# after the world preset:
#   pifdi-montecarlo --params config/presets/flapping.yaml --params config/presets/robust_flapping.yaml
# The schedule is written by `pifdi-calibrate --scenario case2 --params config/presets/flapping.yaml --params config/presets/robust_flapping.yaml --write-preset config/presets/robust_flapping.yaml`
# from fault-free Monte Carlo trials on the calibration seed: the threshold is margin x the
# largest detector statistic seen at each estimated airspeed (upper envelope, non-decreasing),
# not counting the samples the saturation inhibit blocks.
/**:
  ros__parameters:
    wind_ekf:
      measurement: body_3d          # 3-D wind from all three accelerometer axes, thrust from the command (paper: horizontal only)
      publish_air_data: true        # the isolator node needs the airspeed and thrust deficit (air_data topic)
      vertical_bandwidth_rad_s: 10.0   # bandwidth of the vertical wind channel; frozen while a fault is declared [rad/s]
    detector:
      inhibit_on_saturation: true   # no new declaration while a motor command is at its limit (outside the calibrated envelope)
      saturation_exempt_complete: false  # off here: in the flapping world it declared 3 / 1000 fault-free trials (seed 3)
      saturation_hold_s: 0.3        # a saturation lasts this long after a motor last touched its limit: chattering at the limit is one saturation, and the inhibit covers the recovery [s]
      threshold_mode: airspeed_schedule   # fixed | airspeed_schedule
      axis_weights: [1.00, 1.00, 0.25]   # weights of roll, pitch, yaw in the detector's residual norm [-]
      schedule_airspeed_m_s: [0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0, 22.5]   # estimated horizontal airspeed breakpoints [m/s]
      schedule_threshold_n_m: [0.0338, 0.0432, 0.0551, 0.0618, 0.0714, 0.1545, 0.1591, 0.1591, 0.1591, 0.1591]   # threshold at each breakpoint, linear in between [N m]
    isolation:
      method: weighted_projection  # paper (eq. 6, eq. 7 norm) | weighted_projection (axis-weighted scores, least-squares severity)
      sign_test: true              # loss or gain: decide mirror-pair ties with the thrust deficit (accelerometer z, yaw-corrected)
      complete_failure_fraction: 0.75  # a loss of at least this fraction is reported as a complete failure: a complete failure reads 0.75-1.0 in saturated flight (10 % inertia error), a 40 % loss at most 0.5 [-]
      complete_failure_lead: true       # complete failure also from the lead-compensated residual, which undoes the DOB and smoothing lags: reported ~20 ms after the failure instead of ~80-180 ms
      complete_failure_min_loss_n: 2.0  # ... and only with at least this much thrust lost: a 1.3 N bias (40 % of hover) on a lightly loaded motor is, for a moment, most of its thrust [N]
