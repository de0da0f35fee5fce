"""Running and replaying the pifdi ROS 2 node graph (rclpy).

    orchestrator  ``pifdi-orchestrator``: a scenario through the node graph, one process per node
    recording     the orchestrator's own node: records the topics, builds the Case 1 records
    bags          rosbag2 bags of a run: writing, reading, decoding (rosbags, no ros2cli)
    replay        ``pifdi-replay``: a recorded bag through the estimator nodes, or in process
"""
