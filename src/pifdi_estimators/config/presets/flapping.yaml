# World preset (ROS 2 params file): the physically consistent wind-moment law, for the truth
# plant and for the estimators' model alike. Merge it before a detector preset:
#   pifdi-montecarlo --params config/presets/flapping.yaml --params config/presets/robust_flapping.yaml
# The paper's eq. 2 (the default, paper_eq2) maps the NED air velocity onto body roll and
# pitch whatever the heading; with rotor flapping the moment turns with the vehicle, which
# is what lets a vehicle with a failed motor weathervane (controller.failure_strategy).
/**:
  ros__parameters:
    airframe:
      wind_moment_law: flapping     # wind-moment law assumed by the estimators and the controller: paper_eq2 | flapping
    truth:
      wind_moment_law: flapping     # wind-moment law of the truth plant: paper_eq2 | flapping
