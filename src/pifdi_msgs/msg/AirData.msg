# Air data from the pifdi wind EKF, one per estimator step (the wind_ekf node's air_data
# topic). The fault isolator uses it for the airspeed-scheduled threshold and the
# loss-versus-gain sign test (robust preset). World frame NED, body frame FRD, SI units.

std_msgs/Header header                 # stamp of the IMU sample it was computed from; frame_id = world frame (NED)
geometry_msgs/Vector3 wind_n_m_s       # estimated wind velocity, NED, m/s (z = 0 unless wind_ekf.measurement is body_3d)
float64 airspeed_m_s                   # estimated horizontal airspeed |(v_wind - v)_xy|, m/s
float64 thrust_deficit_n               # modelled thrust minus the thrust the accelerometer z axis shows, N (> 0: a loss)
bool vertical_frozen                   # body_3d: the vertical wind channel is frozen (a fault is declared and its size is not known, e.g. a complete failure)
