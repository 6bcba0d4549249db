"""bringup's per-node ``-p`` overrides reach the node although config/shared.yaml (``/**``) and
the node's own file come first (a plain ``-p`` would be overridden by the node's file)."""

import time

import pytest

pytest.importorskip("rclpy")
from tmd_torque.ros.bringup import Suite, node_qualified_params  # noqa: E402
from tmd_torque.ros.impedance_node import COMMANDS_QOS  # noqa: E402
from tmd_torque_msgs.msg import GravityRamp  # noqa: E402


def test_qualification_leaves_other_arguments_alone():
    assert node_qualified_params("n", ["-p", "a:=1", "-p", "m:b:=2", "-r", "x:=y"]) == \
        ["-p", "n:a:=1", "-p", "m:b:=2", "-r", "x:=y"]


def test_override_of_a_parameter_the_node_file_sets(ros):
    suite = Suite([("impedance_setpoint", "impedance_setpoint.yaml")],
                  {"impedance_setpoint": ["-p", "ramp.f_g_start_n:=3.25"]})
    node = ros.create_node("bringup_params_probe")
    got = []
    node.create_subscription(GravityRamp, "gravity_ramp", got.append, COMMANDS_QOS)
    try:
        deadline = time.monotonic() + 60.0
        while not got and time.monotonic() < deadline and not suite.dead():
            ros.spin_once(node, timeout_sec=0.1)
        assert got, f"no gravity_ramp; exited: {suite.dead()}"
        assert got[-1].f_g_start_n == 3.25  # config/impedance_setpoint.yaml says 0.5
    finally:
        node.destroy_node()
        suite.stop()
