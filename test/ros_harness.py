"""The shared part of the real-DDS node tests: the node under test and a tester node in one
single-threaded executor. Messages between them still travel through the rmw (Fast DDS)."""

from __future__ import annotations

import time

from rclpy.executors import SingleThreadedExecutor


class NodeHarness:
    """Subclasses call ``_start(node, tester)`` and may set the spin defaults."""

    #: default timeout of ``spin_until`` (s)
    SPIN_TIMEOUT_S = 5.0
    #: longest wait of one ``spin_once`` (s)
    SPIN_STEP_S = 0.01

    def _start(self, node, tester) -> None:
        self.node, self.tester = node, tester
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self.executor.add_node(tester)

    def spin_until(self, cond, timeout_s: float | None = None) -> bool:
        """Spin until ``cond()`` holds (True) or the timeout passes (False)."""
        deadline = time.monotonic() + (self.SPIN_TIMEOUT_S if timeout_s is None else timeout_s)
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=self.SPIN_STEP_S)
            if cond():
                return True
        return False

    def spin_for(self, duration_s: float) -> None:
        self.spin_until(lambda: False, duration_s)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.tester.destroy_node()
