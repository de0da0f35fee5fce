"""The ROS 2 side of pifdi_estimators (rclpy, imported lazily): what the nodes of both
packages and the graph tools share.

    qos          QoS of the data topics and of each input subscription
    conversions  messages <-> the core's arrays (frames, stamps, extractors, thrust curve)
    sync         exact-stamp pairing (StampSync) and the inputs' edge checks (InputFrontEnd)
    diagnostics  /diagnostics statuses, the outputs' matched subscriptions, throttled logs
    parameters   declaring and reading ROS parameters: model (config/*.yaml) and edge options
    runner       Estimator / EstimatorNodeBase, the executor, run_node (main) and --help
    cdr          fast CDR read of the high-rate inputs and packing of the outputs
"""
