"""bringup reports the suite up only once its plain nodes serve (``suite.READY_PUBLISHERS``).

A node is in the ROS graph as soon as its rclpy Node exists, before the rest of its constructor
ran (the voxelizer compiles its kernels there: tens of seconds on a cold numba cache under
load); ``Manager.wait_for_ready`` waits for the publisher each node makes after that work.
Here a stand-in node named like the voxelizer is in the graph without, then with, its
``sdf_grid`` publisher (in the root namespace and in ``/left``)."""

import time

import pytest

pytest.importorskip("rclpy")
from std_msgs.msg import String  # noqa: E402

from tmd_torque.ros.bringup import Manager, check_namespace  # noqa: E402
from tmd_torque.ros.suite import READY_PUBLISHERS, SUITE  # noqa: E402

pytestmark = [pytest.mark.ros]


def test_every_plain_node_of_the_suite_has_a_ready_publisher():
    from tmd_torque.ros.suite import MANAGED_NODES

    plain = {exe for exe, _ in SUITE} - set(MANAGED_NODES)
    assert set(READY_PUBLISHERS) == plain


@pytest.mark.parametrize("namespace", ["", "left"])
def test_wait_for_ready_waits_for_the_publisher_not_the_node(ros, namespace):
    node = ros.create_node("voxelizer", namespace=namespace or None)
    manager = Manager(check_namespace(namespace))  # as bringup makes it: "/left"
    said = []
    try:
        ready = {"voxelizer": READY_PUBLISHERS["voxelizer"]}
        # the node is (or soon is) in the graph, its publisher is not: not ready
        t0 = time.monotonic()
        assert manager.wait_for_ready(ready, timeout_s=1.5, say=said.append) == ["voxelizer"]
        assert time.monotonic() - t0 >= 1.5
        assert said and "waiting for voxelizer" in said[0] and "sdf_grid" in said[0]
        # another topic of the same name elsewhere does not count
        other = ros.create_node("not_the_voxelizer", namespace=namespace or None)
        other.create_publisher(String, "sdf_grid", 1)
        assert manager.wait_for_ready(ready, timeout_s=1.0) == ["voxelizer"]
        node.create_publisher(String, "sdf_grid", 1)
        assert manager.wait_for_ready(ready, timeout_s=30.0) == []
        other.destroy_node()
    finally:
        manager.close()
        node.destroy_node()
