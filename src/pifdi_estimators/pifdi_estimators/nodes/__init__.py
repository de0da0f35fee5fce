"""ROS 2 nodes of pifdi_estimators: thin adapters around the pipeline stages.

One node class per module, one console script per node:

    pifdi-wind-ekf        wind_ekf_node.WindEkfNode       (WindStage)
    pifdi-dob             dob_node.DobNode                (DobStage)
    pifdi-fault-isolator  fault_isolator_node.FaultIsolatorNode (IsolatorStage)
    pifdi-fdi             fdi_node.FdiNode                (the three in one process: the
                                                           three nodes' estimators chained)

What every node shares (parameter declaration from the project's params files,
exact-stamp pairing of input topics, message <-> array conversions, QoS, /diagnostics
and the main() wrapper) is in :mod:`pifdi_estimators.ros`. See docs/ros_graph.md.
"""
