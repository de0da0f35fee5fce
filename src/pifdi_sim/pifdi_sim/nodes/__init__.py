"""ROS 2 nodes of pifdi_sim: ``pifdi-simulator`` (simulator_node.SimulatorNode) and
``pifdi-bag-player`` (bag_player_node). See docs/ros_graph.md. The console scripts enter
through the functions below (:func:`pifdi_estimators.nodes.run_entry`: no traceback when
stopped while still importing)."""
from pifdi_estimators.nodes import run_entry


def simulator(args=None) -> int:
    """``pifdi-simulator``."""
    return run_entry("pifdi_sim.nodes.simulator_node", args)


def bag_player(args=None) -> int:
    """``pifdi-bag-player``."""
    return run_entry("pifdi_sim.nodes.bag_player_node", args)
