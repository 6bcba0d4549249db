"""bringup's per-node ``-p`` overrides reach the node although config/shared.yaml (``/**``) and
the node's own file come first (a plain ``-p`` would be overridden by the node's file)."""

import time

import pytest

pytest.importorskip("rclpy")
import yaml  # noqa: E402

from tmd_torque.ros.bringup import (  # noqa: E402
    Suite,
    check_namespace,
    override_params_file,
    sim_clock_args,
    split_params,
)
from tmd_torque.ros.impedance_node import COMMANDS_QOS  # noqa: E402
from tmd_torque.ros.suite import SUITE  # noqa: E402
from tmd_torque_msgs.msg import GravityRamp  # noqa: E402


def test_params_go_to_the_override_file_and_other_arguments_stay(tmp_path):
    params, rest = split_params(["-p", "a:=1", "-p", "m:b:=2", "-r", "x:=y", "-p", "c:=left/",
                                 "-p", "d:=[1.0, 2.0]", "-p", "e:="])
    assert params == {"a": 1, "c": "left/", "d": [1.0, 2.0], "e": ""}
    assert rest == ["-p", "m:b:=2", "-r", "x:=y"]
    path = override_params_file(str(tmp_path), "n", params)
    assert yaml.safe_load(open(path)) == {"/**/n": {"ros__parameters": params}}


def test_the_suite_runs_on_the_simulations_clock():
    """bringup's default: sim_bridge publishes /clock, every other node of the suite runs on
    it; the parameters reach the nodes through the override file like any other -p."""
    for exe, _ in SUITE:
        params, rest = split_params(sim_clock_args(exe))
        assert rest == []
        assert params == ({"publish_clock": True} if exe == "sim_bridge"
                          else {"use_sim_time": True})
        # in a namespace, each hand's suite on its own simulation's clock
        params_ns, rest_ns = split_params(sim_clock_args(exe, "left"))
        assert params_ns == params and rest_ns == ["-r", "/clock:=/left/clock"]


def test_namespaces_are_checked():
    assert check_namespace("left") == check_namespace("/left") == "/left"
    assert check_namespace("robots/left") == "/robots/left" and check_namespace("") == ""
    for bad in ("1left", "le-ft", "a//b"):
        with pytest.raises(ValueError, match="namespace"):
            check_namespace(bad)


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
