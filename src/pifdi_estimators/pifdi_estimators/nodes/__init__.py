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

import importlib



def run_entry(module: str, args=None) -> int:
    """``module``'s ``main(args)``, imported here: a SIGINT (Ctrl-C, or the orchestrator
    stopping the graph) while the node is still importing (numpy, scipy, rclpy: 0.3-0.8 s)
    ends it with one line and exit 0, as a stop once it runs does
    (:func:`pifdi_estimators.ros.runner.run_node`), instead of a KeyboardInterrupt traceback
    from deep inside an import."""
    try:
        mod = importlib.import_module(module)
    except KeyboardInterrupt:
        import os
        import sys
        name = os.path.basename(sys.argv[0] or "") or module.rsplit(".", 1)[-1]
        sys.stderr.write(f"{name}: interrupted while starting\n")
        return 0
    return mod.main(args)


def wind_ekf(args=None) -> int:
    """``pifdi-wind-ekf``."""
    return run_entry("pifdi_estimators.nodes.wind_ekf_node", args)


def dob(args=None) -> int:
    """``pifdi-dob``."""
    return run_entry("pifdi_estimators.nodes.dob_node", args)


def fault_isolator(args=None) -> int:
    """``pifdi-fault-isolator``."""
    return run_entry("pifdi_estimators.nodes.fault_isolator_node", args)


def fdi(args=None) -> int:
    """``pifdi-fdi``."""
    return run_entry("pifdi_estimators.nodes.fdi_node", args)
