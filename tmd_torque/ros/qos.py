"""The QoS profiles several nodes share (one definition each; a node's own profiles stay with
the node, with the reason for their depth or policy).

``LATCHED``: reliable, transient local, depth 1: the latest message of a topic that changes
rarely (sdf_grid, the scenario, robot_description); a late subscriber still gets it.
``RELIABLE_1``: reliable, volatile, depth 1: state streams where only the latest sample counts
(torques, gravity_ramp, /diagnostics).
``deep_service_qos(depth)``: rclpy's service default (reliable, volatile) with a deeper request
and reply history: with the default depth 10, a burst of requests from many clients overwrote
the ones not yet taken, which were then never answered (500 concurrent predict_torques: 21
answered); a server that keeps ``SERVICE_DEPTH`` takes every request of such a burst and
answers each (success=false "busy" when it is over capacity).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE_1 = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
#: requests (and replies) a service of the suite keeps before it takes them
SERVICE_DEPTH = 1000


def deep_service_qos(depth: int = SERVICE_DEPTH) -> QoSProfile:
    """Reliable, volatile, keep-last ``depth``: a service's request and reply history."""
    return QoSProfile(depth=int(depth), reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


__all__ = ["LATCHED", "RELIABLE_1", "SERVICE_DEPTH", "deep_service_qos"]
