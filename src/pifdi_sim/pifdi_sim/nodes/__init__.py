"""ROS 2 node of pifdi_sim: ``pifdi-simulator`` (simulator_node.SimulatorNode). See docs/ros_graph.md."""
