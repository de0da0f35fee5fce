"""The simulated vehicle and its world (numpy, no rclpy).

    dynamics    6-DOF rigid body, rotor lag, RK4 (NED/FRD, quaternion attitude)
    wind/       Dryden turbulence (MIL-F-8785C), 1-cosine gust (eq. 8), wind field
    control     position/attitude controller and allocation within thrust limits
    faults      partial loss, complete failure, thrust bias
    sensors     gyro, accelerometer, velocity, attitude with noise and bias
    noise       per-trial random streams of the sensor and turbulence noise
    simulation  batched closed-loop run: plant + controller + sensors + the FDI pipeline
"""
