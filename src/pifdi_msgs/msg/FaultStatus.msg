# Output of the PI-FDI fault detection and isolation stage, one per estimator step.
# Motor indices are 1-based; array index 0 is motor 1. Body frame is FRD.

uint8 STATE_NO_DATA=0   # no (or not enough) input yet: nothing is claimed
uint8 STATE_OK=1        # detector running, no fault detected
uint8 STATE_FAULT=2     # a thrust fault has been detected (and, if possible, isolated)

uint8 KIND_NONE=0                 # nothing declared
uint8 KIND_LOSS=1                 # partial thrust loss on faulty_motor
uint8 KIND_GAIN=2                 # thrust gain (bias) on faulty_motor: severity is negative (isolation.sign_test)
uint8 KIND_COMPLETE_FAILURE=3     # loss >= isolation.complete_failure_fraction: reported as complete, severity_fraction 1

std_msgs/Header header                 # stamp of the estimator step this status refers to; frame_id = body frame
uint8 state                            # one of the STATE_* constants above
bool detected                          # true once the detector has declared a fault
int32 faulty_motor                     # 1-based motor index of the isolated motor, 0 when none
uint8 fault_kind                       # one of the KIND_* constants above
float64 severity_fraction              # lost fraction of that motor's commanded thrust [0..1], 0 when none
float64 severity_n                     # lost thrust in newtons (paper eq. 7), N
float64[] isolation_scores             # eq. 6 score per motor, index 0 = motor 1, dimensionless in [-1, 1]
geometry_msgs/Vector3 residual_n_m     # decoupled fault residual (eq. 4), body FRD, N m
float64 residual_norm_n_m              # Euclidean norm of residual_n_m, N m
float64 threshold_n_m                  # detection threshold in force (compared with residual_norm_n_m), N m
builtin_interfaces/Time detection_time # stamp at which the fault was declared (zero when none)
string message                         # human-readable summary
