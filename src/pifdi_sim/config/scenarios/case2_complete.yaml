# Complete-failure variant of Case 2 (robust preset, closing the loop): each trial draws its
# own values from these ranges with its own random stream, so results do not depend on how
# trials are batched or on the number of cores.
name: case2_complete
description: >
  Complete motor failures (the "closing the loop" check of the robust preset): 10 m/s mean
  wind in any direction with Dryden turbulence, a 1-cosine gust of random size, direction,
  duration and timing, and a complete failure of a random motor at a random time.
seed: 2                        # evaluation master seed (trial i uses seed*1e6 + i)
calibration_seed: 9            # master seed of the calibration runs (distinct trials)
n_trials: 60                   # faulty trials
fault_free_trials: 20          # fault-free trials (false alarms)
duration_s: 10.0               # per trial [s]
altitude_m: 10.0               # hover altitude / Dryden altitude [m]
ranges:
  mean_speed_m_s: [10.0, 10.0]       # fixed 10 m/s [m/s]
  mean_direction_deg: [0.0, 360.0]   # uniform, toward [deg]
  turbulence_w20: mean_wind          # W20 of the Dryden model: mean_wind (W20 = mean speed) or a number [m/s]
  gust_magnitude_m_s: [0.0, 8.0]     # uniform [m/s]
  gust_direction_deg: [0.0, 360.0]   # uniform [deg]
  gust_duration_s: [2.0, 8.0]        # uniform [s]
  gust_peak_at_fault_fraction: 0.3   # share of trials whose gust peaks at the fault time
  gust_peak_s: [1.5, 9.0]            # otherwise the peak time is uniform in this window [s]
  fault_time_s: [4.0, 7.0]           # uniform [s]
  fault_fraction: [0.05, 0.40]       # uniform loss fraction of the motor's thrust
  fault_mode: complete_failure       # fault_fraction is not used
severity_bands: [0.05, 0.10, 0.20, 0.30, 0.40]   # band edges for the metrics
wind_bands_m_s: [0.0, 5.0, 10.0, 15.0]           # band edges for the metrics [m/s]
threshold_n_m: 0.3996            # detector threshold for this envelope [N m]; set by `pifdi-calibrate --scenario case2 --write`
