"""rclpy QoS profiles of the DeDer topics, built from the plain-data descriptions in ``deder_msgs_py.topics``
(the one place a topic's QoS is decided)."""

from __future__ import annotations

from deder_msgs_py.topics import qos_for
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def qos_profile(topic: str) -> QoSProfile:
    """The rclpy ``QoSProfile`` for a DeDer topic."""
    spec = qos_for(topic)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=int(spec.depth),
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local else DurabilityPolicy.VOLATILE,
    )


def volatile(profile: QoSProfile) -> QoSProfile:
    """``profile`` with VOLATILE durability: a reader that also matches default-QoS (volatile) writers."""
    return QoSProfile(history=profile.history, depth=profile.depth, reliability=profile.reliability,
                      durability=DurabilityPolicy.VOLATILE)
