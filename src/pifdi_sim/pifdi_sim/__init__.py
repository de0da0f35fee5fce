"""pifdi_sim: the truth side of pifdi (numpy core, no rclpy outside ``nodes``/``orchestrator``).

    dynamics    6-DOF rigid body, rotor lag, RK4 (NED/FRD, quaternion attitude)
    wind/       Dryden turbulence (MIL-F-8785C), 1-cosine gust (eq. 8), wind field
    control     position/attitude controller and allocation within thrust limits
    faults      partial loss, complete failure, thrust bias
    sensors     gyro, accelerometer, velocity, attitude with noise and bias
    scenario    scenario files (config/scenarios/*.yaml)
    simulation  batched closed-loop run: plant + controller + sensors + the FDI pipeline
    case1       the Case 1 command (table, JSON, figures)
"""

__version__ = "0.1.0"
