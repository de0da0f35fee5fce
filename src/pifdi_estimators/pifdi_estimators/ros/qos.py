"""QoS of the pifdi topics: the data topics' and each input subscription's."""
from __future__ import annotations

#: keep-last depth of the graph's data writers (the simulator's and the estimators' outputs):
#: 2 s of samples at 500 Hz. A reliable reader that loses a sample (a receive buffer full on a
#: loaded machine) gets it again only while the writer still holds it; with 100 (0.2 s) the
#: orchestrator's recorder lost one /imu sample and ten odometries of 1100 with three graphs
#: running side by side.
WRITER_DEPTH = 1000


def data_qos(depth: int = 100):
    """QoS of every pifdi data topic: reliable, volatile, keep-last ``depth``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def input_qos(kind: str, depth: int = 100):
    """QoS of one input subscription: ``reliable`` (the pifdi graph's data QoS) or
    ``best_effort`` (sensor-data QoS as PX4's uXRCE-DDS bridge and MAVROS publish; it
    also matches reliable publishers). Keep-last ``depth``, volatile."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    if kind == "reliable":
        return data_qos(depth)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def qos_param(key: str) -> str:
    return f"input_qos.{key}"
