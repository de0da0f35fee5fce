# Ground truth of the fault injected by the simulator (for evaluation only).
# Motor indices are 1-based.

uint8 MODE_NONE=0               # no fault injected
uint8 MODE_PARTIAL_LOSS=1       # motor delivers (1 - loss_fraction) of its commanded thrust
uint8 MODE_COMPLETE_FAILURE=2   # motor delivers no thrust (loss_fraction = 1)
uint8 MODE_BIAS=3               # motor thrust is offset by bias_n

std_msgs/Header header             # simulation time of this sample
uint8 mode                         # one of the MODE_* constants above
bool active                        # true while the fault is in effect (after start_time)
int32 motor                        # 1-based index of the faulty motor, 0 when none
float64 loss_fraction              # lost fraction of the commanded thrust [0..1] (partial loss / complete failure)
float64 bias_n                     # additive thrust bias for MODE_BIAS, N (negative = thrust loss)
builtin_interfaces/Time start_time # simulation time at which the fault starts (zero when none)
