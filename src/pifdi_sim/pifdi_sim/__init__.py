"""pifdi_sim: the truth side of pifdi (numpy core, no rclpy outside ``nodes``/``graph``).

    plant/        the simulated vehicle and its world: dynamics, wind, control, faults,
                  sensors, noise, the batched closed-loop simulation
    experiments/  the paper's experiments in process: scenarios, Case 1, the Monte Carlo
                  (Case 2), threshold calibration, figures, the report
    graph/        the ROS 2 node graph: orchestrator, recording, bags, replay
    nodes/        the simulator and bag-player nodes (rclpy)
    cli_common    command-line helpers of every command (params files, overrides, logging)
"""

__version__ = "0.1.0"
