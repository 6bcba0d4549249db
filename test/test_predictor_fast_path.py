"""The per-step fast path of the torque predictor against independent computations: the sparse
head kernel (``head_kernels``) against a dense product that would read every weight, the sparse
``SplitHead`` against the dense one and the torch model on the shipped weights with real
contact features, and ``pose_features_one`` against scipy's ``pose_features``."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tmd_torque.network import head_kernels
from tmd_torque.network.model import CONFIGS, TorqueNet, make_x, pose_features, pose_features_one


def test_accumulate_rows_reads_only_the_rows_of_nonzero_entries():
    """out + W v over the nonzero v_k; the rows of the zero entries are NaN here, so a kernel
    that read them would return NaN (0 * NaN = NaN)."""
    rng = np.random.default_rng(0)
    wt = rng.normal(size=(40, 17)).astype(np.float32)
    v = rng.normal(size=40).astype(np.float32)
    v[rng.random(40) < 0.5] = 0.0
    b = rng.normal(size=17).astype(np.float32)
    ref = b.astype(np.float64) + wt.astype(np.float64).T @ v.astype(np.float64)
    wt_nan = wt.copy()
    wt_nan[v == 0.0] = np.nan
    out = head_kernels.affine_sparse(wt_nan, b, v)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(out, ref, rtol=1e-5, atol=1e-5)
    assert out.dtype == np.float32
    np.testing.assert_array_equal(head_kernels.affine_sparse(wt, b, np.zeros(40, np.float32)), b)


def _contact_inputs(n: int, seed: int):
    """(x (19,), phi) of n real contact-feature evaluations: spheres near the palm, joint
    angles from open to closed."""
    from tmd_torque.network.contact_features import ContactFeaturizer
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID

    rng = np.random.default_rng(seed)
    feat = ContactFeaturizer()
    c = DEFAULT_GRID.voxel_centres_m()
    out = []
    for _ in range(n):
        d = np.linalg.norm(c - (np.array([0.01, 0.0, 0.14]) + rng.uniform(-0.01, 0.01, 3)),
                           axis=-1) - rng.uniform(0.03, 0.045)
        g = np.clip(d / DEFAULT_GRID.truncation_m, -1, 1).astype(np.float32)
        q = rng.uniform(0.0, 0.8, 12)
        x = make_x(rng.normal(size=6), q, [rng.uniform(0.5, 15.0)])[0]
        out.append((g, x, feat(g, q)))
    return out


def test_sparse_split_head_equals_the_dense_one_and_torch_on_the_shipped_weights():
    from tmd_torque.network.runtime import SplitHead
    from tmd_torque.network.weights import load_weights

    m, _ = load_weights(None)
    sparse, dense = SplitHead(m), SplitHead(m, sparse=False)
    assert sparse.sparse and not dense.sparse
    for g, x, phi in _contact_inputs(6, 1):
        pp = phi[:5 * 1027].reshape(-1, 5)
        assert 0 < np.count_nonzero(pp[:, 0] < 1.0) < len(pp)   # sparse, not empty
        with torch.no_grad():
            z = m.encoder(torch.from_numpy(g[None, None])).numpy()
            ref = m.head(torch.from_numpy(z), torch.from_numpy(x[None]),
                         torch.from_numpy(phi[None])).numpy()[0]
        sparse.bind(z)
        dense.bind(z)
        a, b = sparse.run(x, phi), dense.run(x, phi)
        assert np.abs(ref).max() > 1e-3
        np.testing.assert_allclose(a, b, atol=1e-5)
        np.testing.assert_allclose(a, ref, atol=1e-5)
    with pytest.raises(ValueError, match="contact features"):
        sparse.run(x)


def test_sparse_split_head_without_contact_features():
    from tmd_torque.network.runtime import SplitHead

    torch.manual_seed(2)
    m = TorqueNet(CONFIGS["cpu"]).eval()
    m.set_normalisation(np.zeros(19), np.full(19, 0.5))
    rng = np.random.default_rng(3)
    sparse, dense = SplitHead(m), SplitHead(m, sparse=False)
    z = np.maximum(rng.normal(size=(1, m.cfg.feature_dim)), 0).astype(np.float32)
    sparse.bind(z)
    dense.bind(z)
    for _ in range(5):
        x = make_x(rng.normal(size=6), rng.normal(size=12), [rng.uniform(0.1, 20)])[0]
        with torch.no_grad():
            ref = m.head(torch.from_numpy(z), torch.from_numpy(x[None])).numpy()[0]
        np.testing.assert_allclose(sparse.run(x), ref, atol=1e-5)
        np.testing.assert_allclose(sparse.run(x), dense.run(x), atol=1e-5)


def test_pose_features_one_equals_scipy():
    rng = np.random.default_rng(4)
    for _ in range(50):
        p = rng.normal(size=3) * 0.2
        quat = rng.normal(size=4) * rng.uniform(0.5, 2.0)   # normalised inside, as scipy
        np.testing.assert_allclose(pose_features_one(p, quat), pose_features(p, quat),
                                   rtol=0, atol=1e-14)
    with pytest.raises(ValueError, match="quaternion"):
        pose_features_one(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="quaternion"):
        pose_features_one(np.zeros(3), [np.nan, 0, 0, 1])


def test_node_converts_each_grid_once_and_publishes_the_networks_torques(ros, monkeypatch):
    """torque_predictor in-process, its callbacks called directly: a grid message is converted
    (and checked) once, whether or not a step follows; a bad grid is refused and the last good
    one stays; the published torques equal the network computed here with the runtime's own
    head graph (not the sparse numpy head), clamped to the limits."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from tmd_torque.hand import description as hand
    from tmd_torque.network.runtime import NetworkPredictor, dummy_grid_m
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID
    from tmd_torque.ros import conversions as conv
    from tmd_torque.ros.torque_predictor_node import TorquePredictorNode

    node = TorquePredictorNode(parameter_overrides=[
        Parameter("predictor", value="network"), Parameter("f_g_source", value="parameter"),
        Parameter("f_g_n", value=6.0), Parameter("pin_publishers", value=False),
        Parameter("network_warm_up_rounds", value=1)])
    try:
        assert node.is_active
        calls = []
        real = conv.sdf_grid_array
        monkeypatch.setattr(conv, "sdf_grid_array", lambda msg: calls.append(1) or real(msg))
        grid = dummy_grid_m()
        stamp = node.get_clock().now().to_msg()
        node._on_grid(conv.make_sdf_grid(grid, DEFAULT_GRID, stamp=stamp, frame_id="palm"))
        assert len(calls) == 1 and node.grid_latency.count == 1
        bad = conv.make_sdf_grid(grid, DEFAULT_GRID, stamp=stamp, frame_id="palm")
        bad.data[5] = float("nan")
        version = node._grid_version
        node._on_grid(bad)
        assert node._grid_version == version and node.rejections["sdf_grid"] == 1
        calls.clear()

        q = np.full(12, 0.45)
        js = JointState()
        js.header.stamp = node.get_clock().now().to_msg()
        js.name = list(hand.ACTUATED_JOINT_NAMES)
        js.position = [float(v) for v in q]
        pose = PoseStamped()
        pose.header.stamp = js.header.stamp
        pose.header.frame_id = node.object_frame
        pose.pose.position.z = -0.12
        pose.pose.orientation.x, pose.pose.orientation.w = 0.1, 0.995
        sent = []
        monkeypatch.setattr(node.torque_pub, "publish", sent.append)
        for _ in range(2):
            node._on_joint_state(js)
            node._on_hand_pose(pose)
            node._on_timer()
        assert not calls   # the cached conversion served both steps
        assert len(sent) == 2, node.waiting_for

        ref_net = NetworkPredictor(split_head=False, warm_up=0)
        p, quat = conv.pose_to_arrays(pose.pose)
        pf = pose_features(p, quat)
        ref = ref_net.predict(grid, pf, q, 6.0).tau_nm
        ref = np.clip(ref, hand.TAU_MIN_NM, hand.TAU_MAX_NM)
        assert np.abs(ref).max() > 1e-3
        for msg in sent:
            np.testing.assert_allclose(np.asarray(msg.effort_nm), ref, atol=1e-4)
    finally:
        node.destroy_node()


def test_demo_latency_summary_over_every_message_with_the_goals():
    from tmd_torque.ros.grasp_lift_demo import LATENCY_GOALS_MS, latency_summary

    times_s = [0.0003] * 98 + [0.0004, 0.004]   # one slow message among 100
    s = latency_summary({"n": 3, "p50_ms": 1.5, "p99_ms": 2.5}, times_s)
    assert s["torque_messages"] == 100 and s["new_grids"] == 3
    assert s["cached_grid_p50_ms"] == 0.3 and s["cached_grid_max_ms"] == 4.0
    expected_p99 = float(np.percentile(np.asarray(times_s) * 1e3, 99))
    assert s["cached_grid_p99_ms"] == round(expected_p99, 3)
    assert s["goals_ms"] == LATENCY_GOALS_MS
    assert s["goals_met"] == {"new_grid_p99_ms": False,
                              "cached_grid_p99_ms": expected_p99 < 0.5}
    empty = latency_summary(None, [])
    assert empty["cached_grid_p99_ms"] is None and empty["goals_met"]["new_grid_p99_ms"] is None
