"""QoS of the pifdi topics: the data topics' and each input subscription's."""
from __future__ import annotations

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
