# Closing the loop (robust preset): complete failure of motor 3 in Case 1's wind, no gust.
# Run it with the allocation reconfigured on the reported failure (failure strategy drift,
# the default; --set controller.failure_strategy=weathervane holds the position instead):
#   pifdi-orchestrator --scenario complete_failure --params config/presets/robust.yaml \
#       --set controller.reconfigure_on_failure=true
name: complete_failure
description: >
  10 m/s mean wind toward 45 deg with light Dryden turbulence, no gust; complete failure of
  motor 3 at 10 s. Holding the position (controller.failure_strategy weathervane), motors 2,
  3 and 5 can be held in this wind by the five left, 1, 4 and 6 cannot; giving up the
  position (drift, the default) holds the altitude for the other three too: measured
  in-process, motors 1, 4, 6 lose 0.24, 0.22, 0.08 m with drift, 6.64, 5.08, 1.28 m with
  weathervane (see README, "Beyond the paper").
duration_s: 18.0
seed: 1                        # evaluation seed
altitude_m: 10.0               # hover altitude above ground [m] (also the Dryden altitude)
wind:
  mean_speed_m_s: 10.0         # mean wind speed [m/s]
  mean_direction_deg: 45.0     # direction the wind blows toward, from north, positive east [deg]
  turbulence:
    enabled: true
    w20_m_s: light             # wind at 20 ft: light | moderate | severe or a number [m/s]
    variant: mil_f_8785c
  gusts: []
fault:
  mode: complete_failure       # none | partial_loss | complete_failure | thrust_bias
  motor: 3                     # 1-based motor index
  t_start_s: 10.0              # injection time [s]
phases:
  P1: [0.0, 5.0]
  P2: [5.0, 10.0]
  P3: [10.0, 14.0]
  P4: [14.0, 18.0]
