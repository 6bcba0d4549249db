"""The QoS profiles several nodes share (one definition each; a node's own profiles stay with
the node, with the reason for their depth or policy).

``LATCHED``: reliable, transient local, depth 1: the latest message of a topic that changes
rarely (sdf_grid, the scenario, robot_description); a late subscriber still gets it.
``RELIABLE_1``: reliable, volatile, depth 1: state streams where only the latest sample counts
(torques, gravity_ramp, /diagnostics).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE_1 = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)

__all__ = ["LATCHED", "RELIABLE_1"]
