# Realistic detector preset with the step test (issue 16; ROS 2 params file), merged after
# config/fdi.yaml:
#   pifdi-montecarlo --scenario case2_realistic --params config/presets/realistic_step.yaml
# config/presets/realistic_steady.yaml plus a test for an abrupt change along each motor's loss
# signature (isolator/step_test.py; docs/realistic.md#a-step-test): a rotor loses its thrust
# within its lag, a gust's unmodelled moment grows over a second, so the whitened residual's
# 50 ms mean less its 1 s mean tells a 5-10 % loss from a gust before the learners take it in.
# Chosen on tuning seeds 5 and 11 (case2_realistic, 300 + 1000 trials per variant); evaluated
# once on seeds 21 and 22.
/**:
  ros__parameters:
    wind_ekf:
      measurement: body_3d          # 3-D wind from all three accelerometer axes, thrust from the command (paper: horizontal only)
      publish_air_data: true        # the isolator node needs the airspeed and thrust deficit (air_data topic)
      vertical_bandwidth_rad_s: 10.0   # bandwidth of the vertical wind channel; frozen while a fault is declared [rad/s]
    detector:
      inhibit_on_saturation: true   # no new declaration while a motor command is at its limit (outside the calibrated envelope)
      saturation_exempt_complete: true   # ... except a residual with one motor's complete-failure signature (aligned with -m_i, 0.9-1.2 of its thrust, >= complete_failure_min_loss_n): a motor can fail while another is at its limit
      saturation_hold_s: 0.3        # a saturation lasts this long after a motor last touched its limit: chattering at the limit is one saturation, and the inhibit covers the recovery [s]
      threshold_mode: airspeed_schedule   # fixed | airspeed_schedule
      axis_weights: [1.00, 1.00, 0.25]   # weights of roll, pitch, yaw in the detector's residual norm [-]
      schedule_airspeed_m_s: [0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0, 22.5]   # estimated horizontal airspeed breakpoints [m/s]
      schedule_threshold_n_m: [0.0364, 0.0377, 0.0391, 0.0391, 0.0410, 0.0410, 0.0410, 0.0410, 0.0410, 0.0410]   # threshold at each breakpoint, linear in between [N m]
    isolation:
      method: weighted_projection  # paper (eq. 6, eq. 7 norm) | weighted_projection (axis-weighted scores, least-squares severity)
      sign_test: true              # loss or gain: decide mirror-pair ties with the thrust deficit (accelerometer z, yaw-corrected)
      complete_failure_fraction: 0.75  # a loss of at least this fraction is reported as a complete failure: a complete failure reads 0.75-1.0 in saturated flight (10 % inertia error), a 40 % loss at most 0.5 [-]
      complete_failure_lead: true       # complete failure also from the lead-compensated residual, which undoes the DOB and smoothing lags: reported ~20 ms after the failure instead of ~80-180 ms
      complete_failure_min_loss_n: 2.0  # ... and only with at least this much thrust lost: a 1.3 N bias (40 % of hover) on a lightly loaded motor is, for a moment, most of its thrust [N]
    online_trim:
      time_constant_s: 0.5          # residual baseline learnt while nothing is suspected, taken off d_fault [s]
      freeze_fraction: 0.5          # ... frozen while the statistic is above this fraction of the threshold [-]
      warmup_s: 1.0                 # the detector arms this much later (2 s after the start) [s]
    whitened_test:
      sigmas: 8.0                   # declare when the residual, each axis over its own online rms (floored at the schedule), has a norm above 8 [-]
      time_constant_s: 2.0          # time constant of the per-axis mean square [s]
      wind_moment_uncertainty: 0.3  # the wind-moment coefficient's prior 1-sigma error, relative to the nominal one [-]
      learn_on_noise_only: true     # the mean square and the regressor mean learn on the residual over its noise alone: a loss the widening hides in a gust is not learnt as noise
    calibration:
      online: true                  # RLS estimate of C_moment from fault-free flight, frozen while a fault is suspected
      learn_trim: true              # ... with a per-axis trim beside C_moment (one RLS per axis, regressor [phi, 1])
      warmup_s: 0.0                 # no extra arming delay: the online trim's warm-up (1 s) covers the start [s]
      min_airspeed_m_s: 3.0         # the RLS learns only above this estimated horizontal airspeed [m/s]
    direction_test:
      drift: 3.5                    # CUSUM drift, in noise standard deviations along the signature [-]
      limit_s: 0.1                  # declare when a motor's CUSUM exceeds 0.1 standard-deviation seconds [s]
      freeze_fraction: 0.1          # the learners freeze while a CUSUM is above 10 % of the limit [-]
      steady_drift: 2.75            # a second CUSUM with this drift, in steady air only [-]
      steady_limit_s: 0.1           # ... declares above 0.1 standard-deviation seconds [s]
      steady_noise_share: 0.95      # steady air: the noise is at least 95 % of the whitened variance on every axis [-]
      steady_freeze_fraction: 0.5   # ... and freezes the learners above half its limit (lower: a gust's slow drift adds up) [-]
      step_limit: 2.6               # step test: declare when a motor's 50 ms mean of z exceeds its 1 s mean by this many noise sds (2.4: 5 false alarms in 1000 on tuning seed 11, 3 with 2.6 as without the test) [-]
      step_fast_s: 0.05             # ... the fast mean's time constant (0.03: 9 false alarms in 1000 on tuning seed 5) [s]
      step_slow_s: 1.0              # ... the slow mean's (2.0: 3 in 1000) [s]
      step_freeze_fraction: 1.0     # ... the learners freeze only once it fires (0.7: 2 in 1000) [-]
    lag_calibration:
      online: true                  # learn each motor's time constant from fault-free flight, frozen while a fault is suspected
      prior_sd_s: 0.01              # prior 1-sigma of each motor's lag error [s]
      noise_n_m: 0.2                # what the regression takes the rest of the residual to be, per sample and axis [N m]
