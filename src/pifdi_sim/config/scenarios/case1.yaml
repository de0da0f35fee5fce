# Case 1 of the paper: dynamic disturbance decoupling, four phases.
name: case1
description: >
  10 m/s mean wind with light Dryden turbulence; a 1-cosine gust (eq. 8) from 5 s to 15 s
  peaking at 10 s; 20 % thrust loss of motor 1 at 10 s, at the gust peak.
duration_s: 20.0
seed: 1                        # evaluation seed (calibration uses seeds >= 1000)
altitude_m: 10.0               # hover altitude above ground [m] (also the Dryden altitude)
wind:
  mean_speed_m_s: 10.0         # mean wind speed [m/s]
  mean_direction_deg: 45.0     # direction the wind blows toward, from north, positive east [deg]
  turbulence:
    enabled: true
    w20_m_s: light             # wind at 20 ft: light | moderate | severe or a number [m/s]
    variant: mil_f_8785c
  gusts:
    - t_start_s: 5.0           # gust start [s]
      duration_s: 10.0         # gust duration d_g [s]: peak at t_start + d_g/2 = 10 s
      magnitude_m_s: 8.0       # V_m [m/s]: about 0.8 N m of extra wind moment at the peak
      direction_deg: 45.0      # toward [deg]
fault:
  mode: partial_loss           # none | partial_loss | complete_failure | thrust_bias
  motor: 1                     # 1-based motor index
  fraction: 0.2                # lost fraction of the commanded thrust
  t_start_s: 10.0              # injection time [s]
phases:
  P1: [0.0, 5.0]
  P2: [5.0, 10.0]
  P3: [10.0, 15.0]
  P4: [15.0, 20.0]
