# Per-motor thrust commands sent by the mixer to the rotors.
# Motor indices are 1-based; array index 0 is motor 1.

std_msgs/Header header   # stamp of the control step that produced the commands; frame_id = body frame
float64[] thrust_n       # commanded per-motor thrust after clipping to [0, max thrust], N
float64[] normalized     # the same commands normalised to [0, 1] of each motor's max thrust, dimensionless
