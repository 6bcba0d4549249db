"""The one ``main()`` of every tmd_torque node (the Jazzy demo_nodes_py pattern)."""

from __future__ import annotations

import rclpy
from rclpy.executors import ExternalShutdownException


def run_node(node_class, args=None) -> None:
    """rclpy.init, construct ``node_class()``, spin until Ctrl-C or an external shutdown, then
    ``node.close()`` if the node has one (e.g. to finish a file), ``destroy_node`` and
    ``rclpy.try_shutdown``. A node whose constructor raises (bad parameters) ends the process
    with that error."""
    rclpy.init(args=args)
    node = None
    try:
        node = node_class()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
