"""torque_predictor with predictor: network over real DDS: the service serves the network's
torques (equal to the core computed independently, clamped), rejects a grid of another geometry,
and corrupt weights fail the configure: the node stays unconfigured (managed) or does not start
(autostart)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("rclpy")
from rclpy.parameter import Parameter  # noqa: E402
from ros_harness import NodeHarness  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.network.model import CONFIGS, TorqueNet, make_x, pose_features  # noqa: E402
from tmd_torque.network.weights import WeightsError, save_weights  # noqa: E402
from tmd_torque.perception.sdf_grid import DEFAULT_GRID, GridSpec  # noqa: E402
from tmd_torque.ros import conversions as conv  # noqa: E402
from tmd_torque.ros.torque_predictor_node import TorquePredictorNode  # noqa: E402
from tmd_torque_msgs.srv import PredictTorques  # noqa: E402

NAMES = list(hand.ACTUATED_JOINT_NAMES)


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    torch.manual_seed(3)
    m = TorqueNet(CONFIGS["cpu"])
    m.set_normalisation(np.zeros(19), np.full(19, 0.5))
    base = tmp_path_factory.mktemp("w") / "net"
    save_weights(m, base, {"note": "random test weights"})
    return base, m.eval()


class Harness(NodeHarness):
    SPIN_TIMEOUT_S = 5.0

    def __init__(self, ros, weights_base):
        self.node = TorquePredictorNode(parameter_overrides=[
            Parameter("predictor", value="network"),
            Parameter("network_weights", value=str(weights_base)),
            Parameter("f_g_source", value="parameter"), Parameter("f_g_n", value=3.0)])
        self._start(self.node, ros.create_node("network_tester"))
        self.client = self.tester.create_client(PredictTorques, "predict_torques")
        assert self.client.wait_for_service(timeout_sec=5.0)

    def call(self, request):
        future = self.client.call_async(request)
        assert self.spin_until(future.done)
        return future.result()


def _sphere_grid(spec: GridSpec) -> np.ndarray:
    c = spec.voxel_centres_m()
    d = np.linalg.norm(c - np.array([0.0, 0.0, 0.15]), axis=-1) - 0.035
    return np.clip(d, -spec.truncation_m, spec.truncation_m).astype(np.float32)


def _request(ros_node, grid, spec, q, p, quat, f_g):
    req = PredictTorques.Request()
    req.grasp_state.joint_names = NAMES
    req.grasp_state.position_rad = [float(v) for v in q]
    req.grasp_state.f_g_n = float(f_g)
    hp = req.grasp_state.hand_pose
    hp.position.x, hp.position.y, hp.position.z = (float(v) for v in p)
    hp.orientation.x, hp.orientation.y, hp.orientation.z, hp.orientation.w = (
        float(v) for v in quat)
    req.use_grid = True
    req.grid = conv.make_sdf_grid(grid, spec, stamp=ros_node.get_clock().now().to_msg(),
                                  frame_id="palm")
    return req


def test_service_serves_the_network(ros, weights):
    base, model = weights
    h = Harness(ros, base)
    try:
        grid = _sphere_grid(DEFAULT_GRID)
        q = np.linspace(0.1, 0.6, 12)
        p = np.array([0.02, -0.01, 0.2])
        quat = Rotation.from_euler("xyz", [2.9, 0.2, 0.4]).as_quat()
        res = h.call(_request(h.tester, grid, DEFAULT_GRID, q, p, quat, 4.0))
        assert res.success, res.message
        with torch.no_grad():  # the core, computed apart from the node
            x = make_x(pose_features(p, quat), q, [4.0])
            ref = model(torch.from_numpy(grid[None, None] / DEFAULT_GRID.truncation_m),
                        torch.from_numpy(x)).numpy()[0]
        ref = np.clip(ref, hand.TAU_MIN_NM, hand.TAU_MAX_NM)
        np.testing.assert_allclose(res.torques.effort_nm, ref, atol=1e-5)
        assert res.torques.predictor == "network"
        # a grid of another resolution is not what the network was trained on
        other = GridSpec(resolution_m=0.004)
        bad = h.call(_request(h.tester, _sphere_grid(other), other, q, p, quat, 4.0))
        assert not bad.success and "trained on" in bad.message
        # the node keeps serving afterwards
        assert h.call(_request(h.tester, grid, DEFAULT_GRID, q, p, quat, 2.0)).success
    finally:
        h.close()


def _corrupt_copy(base, tmp_path):
    import shutil

    bad = tmp_path / "bad"
    shutil.copyfile(base.with_suffix(".json"), bad.with_suffix(".json"))
    data = bytearray(base.with_suffix(".safetensors").read_bytes())
    data[-10] ^= 0xFF
    bad.with_suffix(".safetensors").write_bytes(bytes(data))
    return bad


def test_node_refuses_corrupt_weights(ros, weights, tmp_path):
    """With autostart (no lifecycle manager) the node does not start: the error is raised."""
    base, _ = weights
    bad = _corrupt_copy(base, tmp_path)
    with pytest.raises(WeightsError, match="SHA-256"):
        TorquePredictorNode(parameter_overrides=[
            Parameter("predictor", value="network"),
            Parameter("network_weights", value=str(bad))])


def test_corrupt_weights_fail_the_configure_and_leave_the_node_unconfigured(ros, weights,
                                                                             tmp_path):
    """Managed (autostart false): configure answers FAILURE over change_state, the node stays
    unconfigured without a torques publisher or predict_torques, and says why."""
    from tmd_torque.ros.lifecycle import LifecycleClient, LifecycleError

    base, _ = weights
    h = NodeHarness()
    h._start(TorquePredictorNode(parameter_overrides=[
        Parameter("autostart", value=False), Parameter("predictor", value="network"),
        Parameter("network_weights", value=str(_corrupt_copy(base, tmp_path)))]),
        ros.create_node("network_lifecycle_tester"))
    try:
        lifecycle = LifecycleClient(h.tester, lambda future, t: h.spin_until(future.done, t))
        with pytest.raises(LifecycleError, match="torque_predictor: configure failed"):
            lifecycle.transition("torque_predictor", "configure")
        assert lifecycle.get_state("torque_predictor") == "unconfigured"
        assert isinstance(h.node.configure_error, WeightsError)
        assert "SHA-256" in str(h.node.configure_error)
        assert h.tester.count_publishers("torques") == 0
        client = h.tester.create_client(PredictTorques, "predict_torques")
        assert not h.spin_until(client.service_is_ready, 0.5)
    finally:
        h.close()


def test_topic_path_runs_the_encoder_when_the_grid_arrives_and_checks_frames(ros, weights):
    """On the topics: the encoder runs once when an sdf_grid arrives (the per-grid work), the
    torques then equal the whole model on that grid (head on the cached features); a hand_pose
    or a grid in another frame than object_frame / hand_frame is ignored with the reason, over
    the service too."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from tmd_torque.ros.torque_predictor_node import LATCHED
    from tmd_torque_msgs.msg import JointTorques, SdfGrid

    base, model = weights
    h = Harness(ros, base)
    try:
        got = []
        h.tester.create_subscription(JointTorques, "torques", got.append, 10)
        grid_pub = h.tester.create_publisher(SdfGrid, "sdf_grid", LATCHED)
        pose_pub = h.tester.create_publisher(PoseStamped, "hand_pose", qos_profile_sensor_data)
        js_pub = h.tester.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        grid = _sphere_grid(DEFAULT_GRID)
        q = np.linspace(0.1, 0.6, 12)
        p, quat = np.array([0.02, -0.01, 0.2]), Rotation.from_euler("xyz", [2.9, 0.2, 0.4]
                                                                      ).as_quat()

        def feed(frame="object"):
            stamp = h.tester.get_clock().now().to_msg()
            js_pub.publish(conv.make_joint_state(NAMES, q, np.zeros(12), np.zeros(12),
                                                 stamp=stamp))
            pose_pub.publish(conv.make_pose_stamped(p, quat, frame_id=frame, stamp=stamp))

        stamp = h.tester.get_clock().now().to_msg()
        grid_pub.publish(conv.make_sdf_grid(grid, DEFAULT_GRID, stamp=stamp, frame_id="world"))
        assert h.spin_until(lambda: h.node.rejections["sdf_grid"] > 0)
        assert h.node.grid_msg is None and not h.node.prepare_times_s
        grid_pub.publish(conv.make_sdf_grid(grid, DEFAULT_GRID, stamp=stamp, frame_id="palm"))
        assert h.spin_until(lambda: len(h.node.prepare_times_s) == 1)  # the encoder ran once
        n_pose = h.node.rejections["hand_pose"]
        for _ in range(5):
            feed(frame="world")
            h.spin_for(0.02)
        assert h.node.rejections["hand_pose"] > n_pose and not got
        assert h.spin_until(lambda: (feed(), h.spin_for(0.02), len(got) >= 3)[-1], 10.0)
        assert len(h.node.prepare_times_s) == 1  # not again for the same grid
        assert h.node.predictor.fn.last_encoder_ran is False  # the torques ran the head only
        with torch.no_grad():
            x = make_x(pose_features(p, quat), q, [3.0])
            ref = model(torch.from_numpy(grid[None, None] / DEFAULT_GRID.truncation_m),
                        torch.from_numpy(x)).numpy()[0]
        np.testing.assert_allclose(got[-1].effort_nm, np.clip(ref, hand.TAU_MIN_NM,
                                                              hand.TAU_MAX_NM), atol=1e-5)
        req = _request(h.tester, grid, DEFAULT_GRID, q, p, quat, 4.0)
        req.grid.header.frame_id = "world"
        bad = h.call(req)
        assert not bad.success and "frame_id" in bad.message
    finally:
        h.close()


@pytest.mark.parametrize("rounds", [None, 0])
def test_configure_warms_the_network_up_before_the_node_activates(ros, weights, monkeypatch,
                                                                  rounds):
    """Managed: after configure (inactive, before any activation) the network has run its
    warm-up rounds on the dummy grid and kept nothing of it, and (in its own process)
    configure's objects are frozen out of the collector; the first real grid then runs the
    encoder once, and its first torque message is counted as a new grid's cost.
    network_warm_up_rounds 0 turns the warm-up off."""
    import gc

    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from tmd_torque.network.serving import WARM_UP_ROUNDS
    from tmd_torque.ros.lifecycle import LifecycleClient
    from tmd_torque.ros.torque_predictor_node import LATCHED
    from tmd_torque_msgs.msg import JointTorques, SdfGrid

    base, _ = weights
    rounds = WARM_UP_ROUNDS if rounds is None else rounds
    # as in its own process (main()): configure freezes the collector's objects
    monkeypatch.setattr(TorquePredictorNode, "own_process", True)
    h = NodeHarness()
    h._start(TorquePredictorNode(parameter_overrides=[
        Parameter("autostart", value=False), Parameter("predictor", value="network"),
        Parameter("network_weights", value=str(base)),
        Parameter("network_warm_up_rounds", value=rounds),
        Parameter("f_g_source", value="parameter"), Parameter("f_g_n", value=3.0)]),
        ros.create_node("network_warm_up_tester"))
    try:
        lifecycle = LifecycleClient(h.tester, lambda f, t: h.spin_until(f.done, t))
        lifecycle.transition("torque_predictor", "configure")
        assert lifecycle.get_state("torque_predictor") == "inactive"
        net = h.node.predictor.fn.net
        assert net.warm_up_runs == rounds
        assert net.encoder_runs == (rounds + 1 if rounds else 0)  # + the face's own call
        assert net._z is None  # no warm-up grid kept
        assert gc.get_freeze_count() > 0
        if rounds == 0:
            return
        lifecycle.transition("torque_predictor", "activate")
        got = []
        h.tester.create_subscription(JointTorques, "torques", got.append, 10)
        grid_pub = h.tester.create_publisher(SdfGrid, "sdf_grid", LATCHED)
        pose_pub = h.tester.create_publisher(PoseStamped, "hand_pose", qos_profile_sensor_data)
        js_pub = h.tester.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        grid_pub.publish(conv.make_sdf_grid(_sphere_grid(DEFAULT_GRID), DEFAULT_GRID,
                                            stamp=h.tester.get_clock().now().to_msg(),
                                            frame_id="palm"))
        assert h.spin_until(lambda: net.encoder_runs == rounds + 2)

        def feed():
            stamp = h.tester.get_clock().now().to_msg()
            js_pub.publish(conv.make_joint_state(NAMES, np.full(12, 0.3), np.zeros(12),
                                                 np.zeros(12), stamp=stamp))
            pose_pub.publish(conv.make_pose_stamped(np.array([0.0, 0.0, 0.2]),
                                                    np.array([0.0, 0.0, 0.0, 1.0]),
                                                    frame_id="object", stamp=stamp))

        assert h.spin_until(lambda: (feed(), h.spin_for(0.02), len(got) >= 2)[-1], 10.0)
        assert net.encoder_runs == rounds + 2  # the real grid's encoder ran once
        assert h.node.new_grid_latency.count == 1
        assert h.node.status()["new_grid_latency"]["n"] == 1
    finally:
        h.close()
        gc.unfreeze()


def test_a_bad_network_runtime_parameter_is_refused_in_one_line(ros):
    """network_runtime outside serving.RUNTIMES: the node does not start, and says why in one
    line naming the parameter and the choices."""
    from tmd_torque.ros.parameters import ParameterError

    with pytest.raises(ParameterError) as err:
        TorquePredictorNode(parameter_overrides=[
            Parameter("predictor", value="network"), Parameter("network_runtime",
                                                               value="tensorrt")])
    text = str(err.value)
    assert "\n" not in text and "network_runtime" in text and "'tensorrt'" in text
    assert "onnxruntime" in text and "openvino" in text
