"""pifdi_estimators: the PI-FDI core (plain numpy, no rclpy) and its ROS 2 nodes.

Core modules (importable without ROS):
    params      -- read ROS 2 params files into flat dicts, validate values
    airframe    -- airframe model, motor geometry, mixer (eq. 5) and allocation matrix
    frames      -- quaternions, rotations, FRD/NED <-> FLU/ENU conversions
    rotor       -- nominal first-order rotor-lag model (commanded -> produced thrust)
    wind_ekf    -- wind-velocity EKF of eq. (1) (filterpy, and a batched twin)
    wind_moment -- wind-moment laws of eq. (2)
    dob         -- disturbance observer of eq. (3)
    isolation   -- isolation scores (eq. 6) and severity (eq. 7)
    detection   -- threshold + debounce detector
    pipeline    -- one IMU sample in, residual and fault status out (eq. 1-7 chained)
    moment_rls  -- online RLS estimate of the wind-moment coefficients C_moment
The ROS 2 nodes live in pifdi_estimators.nodes and are thin adapters over these; what
they share (QoS, conversions, input pairing, diagnostics, parameters, main) is in
pifdi_estimators.ros.
"""

__version__ = "0.1.0"
