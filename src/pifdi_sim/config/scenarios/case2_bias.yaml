# Thrust-bias variant of Case 2 (robust preset, fault modes beyond partial loss): the same
# wind, gusts and fault times as case2 (the same draws per trial index; the fault-free
# trials are case2's), a thrust bias instead of a partial loss. Each trial draws its own
# values from its own random stream, so results do not depend on batching or core count.
name: case2_bias
description: >
  Case 2's envelope (0-15 m/s mean wind in any direction, Dryden turbulence, a random
  1-cosine gust) with a thrust bias of 5-40 % of the hover thrust per motor on a random
  motor at a random time, a gain or a loss with equal odds: on the Hexa-X a gain on one
  motor of a mirror pair makes the same moment as a loss on the other.
seed: 2                        # evaluation master seed (trial i uses seed*1e6 + i)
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
  fault_fraction: [0.05, 0.40]       # uniform size of the bias, fraction of the hover thrust per motor (m g / N)
  fault_mode: thrust_bias            # bias_n = +-fault_fraction x hover thrust
  fault_gain_share: 0.5              # probability that the bias is a gain (+) rather than a loss (-)
severity_bands: [0.05, 0.10, 0.20, 0.30, 0.40]   # band edges for the metrics
wind_bands_m_s: [0.0, 5.0, 10.0, 15.0]           # band edges for the metrics [m/s]
threshold_n_m: 0.3996            # detector threshold for this envelope [N m]: case2's (same fault-free trials)
