# The issue's own condition for closing the loop, "holds altitude within 1 m in 10 m/s
# wind": case2_complete's trials (same motors, failure times and wind directions: every
# draw is made as there) in a steady 10 m/s wind, without the turbulence and the gust.
name: case2_complete_steady
description: >
  Complete motor failures in a steady 10 m/s wind in any direction (no turbulence, no
  gust): a complete failure of a random motor at a random time; the same draws as
  case2_complete.
seed: 2                        # evaluation master seed (trial i uses seed*1e6 + i)
calibration_seed: 9            # master seed of the calibration runs (distinct trials)
n_trials: 60                   # faulty trials
fault_free_trials: 20          # fault-free trials (false alarms)
duration_s: 10.0               # per trial [s]
altitude_m: 10.0               # hover altitude [m]
ranges:
  mean_speed_m_s: [10.0, 10.0]       # fixed 10 m/s [m/s]
  mean_direction_deg: [0.0, 360.0]   # uniform, toward [deg]
  turbulence_w20: 0.0                # no Dryden turbulence (W20 = 0) [m/s]
  gust_magnitude_m_s: [0.0, 0.0]     # no gust [m/s] (its other draws are still made)
  gust_direction_deg: [0.0, 360.0]   # uniform [deg]
  gust_duration_s: [2.0, 8.0]        # uniform [s]
  gust_peak_at_fault_fraction: 0.3   # kept so the draws match case2_complete
  gust_peak_s: [1.5, 9.0]            # [s]
  fault_time_s: [4.0, 7.0]           # uniform [s]
  fault_fraction: [0.05, 0.40]       # drawn, not used by complete_failure
  fault_mode: complete_failure
severity_bands: [0.05, 0.10, 0.20, 0.30, 0.40]   # band edges for the metrics
wind_bands_m_s: [0.0, 5.0, 10.0, 15.0]           # band edges for the metrics [m/s]
threshold_n_m: 0.3996            # detector threshold (case2's, as case2_complete)
