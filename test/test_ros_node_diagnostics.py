"""Every node of the suite publishes its status on /diagnostics (diagnostics.NodeDiagnostics,
sim_bridge its own): the idle suite, started in-process with the shipped configuration as
bringup starts it (sim_bridge's joint states and poses, impedance_setpoint's idle ramp), reports
OK from every node, with the content rqt_robot_monitor shows (lifecycle and ramp state, input
ages, latency p50/p99, rejections per reason); a burst of bad messages turns the receiving
node's report WARN for one report, naming the reason."""

import time

import pytest

pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from tmd_torque.ros import diagnostics as diag  # noqa: E402
from tmd_torque.ros.impedance_node import TORQUES_IN_QOS  # noqa: E402
from tmd_torque_msgs.msg import JointTorques  # noqa: E402

#: reliable like the publishers, but deep: six publishers share the topic
READER_QOS = diag.DIAGNOSTICS_READER_QOS
#: the status names, "<node>: <what>"
NAMES = {
    "sim_bridge": "sim_bridge: simulated hand",
    "impedance_setpoint": "impedance_setpoint: set-points and gravity ramp",
    "torque_predictor": "torque_predictor: torque prediction",
    "voxelizer": "voxelizer: object observation",
    "state_publisher": "state_publisher: robot state",
    "recorder": "recorder: episode recording",
}


def _nodes(tmp_path):
    from tmd_torque.ros.impedance_node import ImpedanceSetpointNode
    from tmd_torque.ros.recorder_node import RecorderNode
    from tmd_torque.ros.sim_bridge_node import SimBridgeNode
    from tmd_torque.ros.state_publisher_node import StatePublisherNode
    from tmd_torque.ros.torque_predictor_node import TorquePredictorNode
    from tmd_torque.ros.voxelizer_node import VoxelizerNode

    p = Parameter
    return [
        # a sim that lags on this shared CPU catches up instead of dropping (an overrun WARNs)
        SimBridgeNode(parameter_overrides=[p("point_cloud_rate_hz", value=0.0),
                                           p("max_lag_s", value=10.0)]),
        # (pinning off: the tester's bad torques below come from a second publisher beside the
        # predictor, which pinning would answer with its safe state instead of the checks)
        ImpedanceSetpointNode(parameter_overrides=[p("max_joint_state_age_s", value=2.0),
                                                   p("pin_publishers", value=False)]),
        # baseline_scaled: a predictor without a grid or weights; F_g from the (idle) ramp; the
        # input age generous: six nodes share one executor on a shared CPU here
        TorquePredictorNode(parameter_overrides=[p("predictor", value="baseline_scaled"),
                                                 p("max_input_age_s", value=2.0)]),
        VoxelizerNode(),
        StatePublisherNode(),
        RecorderNode(parameter_overrides=[p("output", value=str(tmp_path / "bag")),
                                          p("topics", value=["joint_states"])]),
    ]


def test_every_node_reports_ok_while_the_suite_is_idle(ros, tmp_path):
    nodes = _nodes(tmp_path)
    tester = ros.create_node("diagnostics_reader")
    latest: dict[str, object] = {}
    tester.create_subscription(
        DiagnosticArray, diag.DIAGNOSTICS_TOPIC,
        lambda a: latest.update({s.name: s for s in a.status}), READER_QOS)
    tau_pub = tester.create_publisher(JointTorques, "torques", TORQUES_IN_QOS)
    ex = SingleThreadedExecutor()
    for n in [*nodes, tester]:
        ex.add_node(n)

    def spin_until(cond, timeout_s=60.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)
            if cond():
                return True
        return False

    def fresh(after):
        """Spin until every node reported after ``after`` (the receive order); returns them."""
        seen = {}

        def cb(a):
            for s in a.status:
                seen[s.name] = s
        sub = tester.create_subscription(DiagnosticArray, diag.DIAGNOSTICS_TOPIC, cb,
                                         READER_QOS)
        try:
            assert spin_until(lambda: set(NAMES.values()) <= set(seen)), sorted(seen)
        finally:
            tester.destroy_subscription(sub)
        return seen

    try:
        # let the inputs flow (joint states at 100 Hz, the ramp at 50 Hz), then two reports
        spin_until(lambda: False, 3.0)
        fresh(None)
        got = fresh(None)
        for node, name in NAMES.items():
            s = got[name]
            assert s.level == diag.OK, (node, s.message, diag.diagnostic_to_dict(s))
        content = {node: diag.diagnostic_to_dict(got[name]) for node, name in NAMES.items()}
        imp = content["impedance_setpoint"]
        assert imp["state"] == "active" and imp["ramp_state"] == "IDLE"
        assert 0.0 <= imp["joint_state_age_s"] < 1.0  # fresh joint states from sim_bridge
        assert set(imp["setpoint_latency"]) == {"n", "p50_ms", "p99_ms"}
        pred = content["torque_predictor"]
        assert pred["state"] == "active" and pred["predictor"] == "baseline_scaled"
        assert pred["waiting_for"].startswith("gravity ramp is idle")
        assert "idle: waiting for the gravity ramp" in got[NAMES["torque_predictor"]].message
        assert 0.0 <= pred["gravity_ramp_age_s"] < 1.0
        assert set(pred["compute_latency"]) == {"n", "p50_ms", "p99_ms"}
        sim = content["sim_bridge"]
        assert sim["mode"] == "hold" and sim["ramp_state"] == "IDLE"
        assert sim["tick_latency"]["n"] > 0 and sim["tick_latency"]["p99_ms"] > 0
        assert content["voxelizer"]["hand_pose_age_s"] is not None
        assert content["state_publisher"]["published"]["links"] > 0
        assert content["recorder"]["messages"] > 0 and content["recorder"]["topics_seen"] == 1

        # a burst of torques of the wrong length: impedance_setpoint WARNs, naming the reason
        bad = JointTorques()
        bad.header.stamp = tester.get_clock().now().to_msg()
        bad.joint_names = ["f1_j0"]
        bad.effort_nm = [0.1]
        assert spin_until(lambda: tau_pub.get_subscription_count() > 0)
        for _ in range(5):
            tau_pub.publish(bad)
        name = NAMES["impedance_setpoint"]
        assert spin_until(lambda: latest[name].level == diag.WARN
                          and "rejected since the last report: torques +5" in latest[name].message
                          ), (latest[name].message, diag.diagnostic_to_dict(latest[name]))
        # and a later report, without new rejections, is OK again
        assert spin_until(lambda: latest[name].level == diag.OK)
        assert diag.diagnostic_to_dict(latest[name])["rejections"]["torques"] == 5
    finally:
        ex.shutdown()
        for n in nodes:
            close = getattr(n, "close", None)
            if callable(close):
                close()
            n.destroy_node()
        tester.destroy_node()
