"""Property-based fuzzing (hypothesis) of every message converter (tmd_torque.ros.conversions)
and of the request and input handlers of the nodes, with finite extreme values (1e308,
subnormals, -0.0, huge and empty sizes): each either returns a valid, bounded result or raises
the module's clear error (ConversionError / BoundsError, both ValueError); never anything else.
The torques that leave the suite are always within the hand's limits: predict_torques'
answers, and the impedance torque k_p (q_d - q_m) of every set-point impedance_setpoint sends.
"""

import array
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("rclpy")
from builtin_interfaces.msg import Time as TimeMsg  # noqa: E402
from geometry_msgs.msg import Pose  # noqa: E402
from sensor_msgs.msg import JointState, PointCloud2, PointField  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tmd_torque import bounds  # noqa: E402
from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.ros import conversions as conv  # noqa: E402
from tmd_torque_msgs.msg import GraspState, HandEpoch, JointTorques, SdfGrid  # noqa: E402
from tmd_torque_msgs.srv import PredictTorques  # noqa: E402

NAMES = list(hand.ACTUATED_JOINT_NAMES)
FUZZ = settings(max_examples=80, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
#: finite floats of every magnitude: 1e308, subnormals, -0.0, and the sane ones
finite = st.floats(allow_nan=False, allow_infinity=False)
small = st.floats(-3.0, 3.0, allow_nan=False)
maybe_bad = st.one_of(finite, small, st.just(float("nan")), st.just(float("inf")))


def _rejects_clearly(fn, *args, **kwargs):
    """fn's result, or None if it raised the module's clear error (ValueError family)."""
    try:
        return fn(*args, **kwargs)
    except ValueError as err:  # ConversionError and BoundsError are ValueErrors
        assert str(err), "an error without a message"
        return None


@FUZZ
@given(st.lists(maybe_bad, min_size=0, max_size=20), st.booleans())
def test_joint_state_positions(values, extra):
    msg = JointState()
    names = NAMES[: len(values)] if len(values) <= 12 else NAMES + [f"x{i}" for i in
                                                                    range(len(values) - 12)]
    msg.name, msg.position = names, [float(v) for v in values]
    q = _rejects_clearly(conv.joint_state_positions, msg, NAMES)
    if q is not None:
        lo, hi = bounds.joint_range(NAMES)
        assert q.shape == (12,) and np.all(np.isfinite(q))
        assert np.all(q >= lo - bounds.JOINT_RANGE_MARGIN_RAD - 1e-12)
        assert np.all(q <= hi + bounds.JOINT_RANGE_MARGIN_RAD + 1e-12)


@FUZZ
@given(st.lists(maybe_bad, min_size=0, max_size=14), maybe_bad)
def test_joint_torques_array(values, f_g):
    msg = JointTorques()
    msg.joint_names = NAMES[: len(values)] if len(values) <= 12 else NAMES + ["a", "b"][
        : len(values) - 12]
    msg.effort_nm, msg.f_g_n = [float(v) for v in values], float(f_g)
    tau = _rejects_clearly(conv.joint_torques_array, msg, NAMES)
    if tau is not None:
        assert tau.shape == (12,) and np.all(np.isfinite(tau))
        assert bounds.FORCE_N.lo <= msg.f_g_n <= bounds.FORCE_N.hi


@FUZZ
@given(st.lists(maybe_bad, min_size=0, max_size=14))
def test_commands_and_position_commands(values):
    out = _rejects_clearly(conv.commands_array, Float64MultiArray(data=[float(v) for v in values]),
                           12)
    if out is not None:
        assert out.shape == (12,) and np.all(np.isfinite(out))
        q_d, _ = bounds.limit_setpoints(out, 5.0)  # what the bridge then applies
        lo, hi = bounds.setpoint_clamp_range(5.0)
        assert np.all(q_d >= lo) and np.all(q_d <= hi)
    msg = _rejects_clearly(conv.position_commands, values, NAMES)
    assert msg is None or len(msg.data) == 12


@FUZZ
@given(st.tuples(finite, finite, finite), st.tuples(maybe_bad, maybe_bad, maybe_bad, maybe_bad))
def test_pose_to_arrays_and_matrix(p, quat):
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = p
    (pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w) = quat
    out = _rejects_clearly(conv.pose_to_arrays, pose)
    if out is not None:
        pos, q = out
        assert np.linalg.norm(pos) <= bounds.WORKSPACE_RADIUS_M
        assert abs(np.linalg.norm(q) - 1.0) < 1e-9
        T = conv.pose_to_matrix(pose)
        assert np.all(np.isfinite(T)) and np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3))


@FUZZ
@given(st.lists(maybe_bad, min_size=12, max_size=12), maybe_bad,
       st.tuples(finite, finite, finite))
def test_grasp_state_arrays(q, f_g, p):
    msg = GraspState()
    msg.joint_names, msg.position_rad, msg.f_g_n = NAMES, [float(v) for v in q], float(f_g)
    msg.hand_pose.position.x, msg.hand_pose.position.y, msg.hand_pose.position.z = p
    msg.hand_pose.orientation.w = 1.0
    out = _rejects_clearly(conv.grasp_state_arrays, msg, NAMES)
    if out is not None:
        qa, fa, pa, _ = out
        assert bounds.FORCE_N.lo <= fa <= bounds.FORCE_N.hi
        assert np.linalg.norm(pa) <= bounds.WORKSPACE_RADIUS_M
        assert np.all(np.isfinite(qa))


@FUZZ
@given(st.integers(-3, 200), st.integers(-3, 200), st.integers(-3, 200), maybe_bad, maybe_bad,
       st.one_of(finite, st.floats(-0.04, 0.04)), st.booleans())
def test_sdf_grid_array(nx, ny, nz, res, trunc, value, right_length):
    msg = SdfGrid()
    msg.size_x, msg.size_y, msg.size_z = (max(0, n) for n in (nx, ny, nz))
    msg.resolution_m, msg.truncation_m = float(res), float(trunc)
    n = msg.size_x * msg.size_y * msg.size_z
    if n > bounds.GRID_VOXELS_MAX:  # the header alone is rejected: no need to build the data
        n_data = 1
    else:
        n_data = n if right_length else max(0, n - 1)
    msg.data = array.array("f", np.full(n_data, np.float32(value)).tobytes())
    out = _rejects_clearly(conv.sdf_grid_array, msg)
    if out is not None:
        grid, spec = out
        assert grid.shape == spec.shape and np.all(np.isfinite(grid))
        assert np.all(np.abs(grid) <= spec.truncation_m * (1 + bounds.SDF_TRUNCATION_SLACK))


@FUZZ
@given(st.integers(0, 40), st.integers(0, 3), st.sampled_from([12, 16, 3]), maybe_bad,
       st.booleans())
def test_point_cloud2_xyz(width, height, point_step, value, drop):
    msg = PointCloud2()
    msg.width, msg.height, msg.point_step = width, height, point_step
    msg.row_step = width * point_step
    msg.fields = [PointField(name=k, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, k in enumerate("xyz")]
    msg.data = np.full(width * height * point_step // 4, np.float32(value)).tobytes() \
        if point_step % 4 == 0 else bytes(width * height * point_step)
    xyz = _rejects_clearly(conv.point_cloud2_xyz, msg, drop)
    if xyz is not None:
        assert xyz.ndim == 2 and xyz.shape[1] == 3 and np.all(np.isfinite(xyz))


@FUZZ
@given(st.text(max_size=100), st.integers(1, 2**31 - 1))
def test_hand_epoch_and_stamps(text, sec):
    msg = HandEpoch(epoch=text)
    out = _rejects_clearly(conv.hand_epoch_text, msg)
    if out is not None:
        assert 0 < len(out) <= conv.EPOCH_MAX_CHARS and out.isascii() and out.isprintable()
    stamp = TimeMsg(sec=sec, nanosec=0)
    assert conv.stamp_to_s(stamp) == sec
    assert _rejects_clearly(conv.check_age, stamp, float(sec) + 0.05, 0.1, "x") is not None


@FUZZ
@given(finite)
def test_s_to_stamp(t):
    stamp = _rejects_clearly(conv.s_to_stamp, t)
    if stamp is not None:
        assert 0 <= stamp.nanosec < 1_000_000_000 and stamp.sec >= 0


# -- the nodes' handlers -------------------------------------------------------------------------
@pytest.fixture
def predictor(ros):
    from rclpy.parameter import Parameter

    from tmd_torque.ros.torque_predictor_node import TorquePredictorNode
    node = TorquePredictorNode(parameter_overrides=[
        Parameter("predictor", value="baseline_scaled"),
        Parameter("service_time_share", value=1.0)])
    yield node
    node.destroy_node()


@FUZZ
@given(st.lists(st.one_of(finite, small), min_size=12, max_size=12),
       st.one_of(finite, st.floats(0.0, 50.0)), st.tuples(finite, finite, finite),
       st.booleans())
def test_predict_torques_handler(predictor, q, f_g, p, use_grid):
    req = PredictTorques.Request()
    req.grasp_state.joint_names = NAMES
    req.grasp_state.position_rad = [float(v) for v in q]
    req.grasp_state.f_g_n = float(f_g)
    (req.grasp_state.hand_pose.position.x, req.grasp_state.hand_pose.position.y,
     req.grasp_state.hand_pose.position.z) = p
    req.grasp_state.hand_pose.orientation.w = 1.0
    req.use_grid = use_grid
    predictor.service_budget_s = 1.0  # the budget is not under test here
    res = predictor._on_predict(req, PredictTorques.Response())
    if res.success:
        tau = np.asarray(res.torques.effort_nm)
        assert tau.shape == (12,)
        assert np.all(tau >= hand.TAU_MIN_NM) and np.all(tau <= hand.TAU_MAX_NM)
        assert math.isfinite(f_g) and bounds.FORCE_N.lo <= f_g <= bounds.FORCE_N.hi
        assert np.linalg.norm(p) <= bounds.WORKSPACE_RADIUS_M
    else:
        assert res.message.startswith("rejected") and len(res.torques.effort_nm) == 0


@pytest.fixture
def impedance(ros):
    from tmd_torque.ros.impedance_node import ImpedanceSetpointNode
    node = ImpedanceSetpointNode()
    sent = []
    node.cmd_pub.publish = lambda msg: sent.append(np.asarray(msg.data))
    node.pins.enabled = False  # the handler itself is under test (no publisher here)
    yield node, sent
    node.destroy_node()


@FUZZ
@given(st.lists(st.one_of(finite, small), min_size=12, max_size=12),
       st.lists(st.floats(-1.0, 1.0), min_size=12, max_size=12),
       st.lists(st.floats(-1.0, 1.0), min_size=12, max_size=12))
def test_every_set_point_keeps_the_impedance_torque_within_the_limits(impedance, tau, u, v):
    node, sent = impedance
    lo, hi = bounds.joint_range(NAMES)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    q_latched = mid + half * np.asarray(u)  # anywhere in the range
    q_now = mid + half * np.asarray(v)      # where the fingers are now
    now = node.get_clock().now()
    node.q_m, node.q_m_stamp_s = q_now, now.nanoseconds * 1e-9
    node.q_m_latched = q_latched
    msg = JointTorques()
    msg.header.stamp = now.to_msg()
    msg.joint_names, msg.effort_nm, msg.f_g_n = NAMES, [float(x) for x in tau], 1.0
    n = len(sent)
    node._on_torques(msg)
    if len(sent) > n:
        tau_imp = node.k_p * (sent[-1] - q_now)
        assert np.all(tau_imp >= node.tau_min - 1e-9) and np.all(tau_imp <= node.tau_max + 1e-9)
    else:
        assert sum(node.rejections.values()) > 0
