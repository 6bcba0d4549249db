"""BridgeSim (tmd_torque.sim.bridge): the live simulation behind the sim_bridge node.

Checked against independent quantities: the impedance law evaluated by hand from the measured
state, the hand's torque limits, Newton's law for the held object, the object's own signed
distance (ObjectModel mesh) for the camera points, the protocol's own closed-grasp record, and
the coupling matrix of the hand description.
"""

import math

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tmd_torque.bounds import setpoint_clamp_range
from tmd_torque.control.impedance import setpoint_q_d
from tmd_torque.hand.description import (
    ACTUATED_JOINT_NAMES,
    JOINT_NAMES,
    TAU_MAX_NM,
    TAU_MIN_NM,
    coupling_matrix,
)
from tmd_torque.objects import load_object, signed_distance
from tmd_torque.sim.bridge import (
    CONTACT_BODIES,
    ArmLiftSettings,
    BridgeSim,
    camera_rays,
    with_mass,
)
from tmd_torque.sim.examples import BOX_SPEC, box_pinch_grasp
from tmd_torque.torques.baselines import baseline_scaled_nm

K_P, K_D = 5.0, 0.3  # SimSettings defaults (ARCHITECTURE.md)
CAMERA = dict(camera_pos_m=[0.45, 0.0, 0.3], look_at_m=[0.0, 0.0, 0.05], width=120,
              height=90, fov_deg=45.0)


@pytest.fixture(scope="module")
def box():
    return load_object(BOX_SPEC)


@pytest.fixture(scope="module")
def grasp(box):
    return box_pinch_grasp(box)


@pytest.fixture
def sim(box, grasp):
    b = BridgeSim()
    b.load(grasp, box, seed=0)
    return b


def _hold_with_torques(sim, f_g_n=4.0):
    """Eq. (8) set-points of the scaled baseline for F_g from the closed grasp."""
    q_d = setpoint_q_d(baseline_scaled_nm(f_g_n), sim.closed.q_closed_rad, K_P, TAU_MIN_NM,
                       TAU_MAX_NM)
    sim.set_position_setpoints(q_d)
    return q_d


def _object_points(sim, obj, pts_world):
    p, q = sim.object_pose_world()
    return Rotation.from_quat(q).inv().apply(pts_world - p)


def test_load_starts_at_the_closed_grasp(sim):
    c = sim.closed
    q16, qd16, eff16 = sim.joint_state()
    assert q16.shape == qd16.shape == eff16.shape == (16,)
    idx = [JOINT_NAMES.index(n) for n in ACTUATED_JOINT_NAMES]
    np.testing.assert_array_equal(q16[idx], c.q_closed_rad)
    np.testing.assert_array_equal(q16, c.q_closed_full_rad)
    # the hand holds the protocol's light-touch set-point until a command comes
    np.testing.assert_array_equal(sim.q_setpoint_rad, sim.q_hold_rad)
    assert sim.time_s == 0.0 and sim.lift_height_m == 0.0 and not sim.table_removed
    # the hand pose in the object frame is the protocol's own record of the closed grasp
    p, quat = sim.hand_pose_in_object()
    np.testing.assert_allclose(p, c.p_object_hand_m, atol=1e-12)
    assert abs(abs(np.dot(quat, c.quat_xyzw_object_hand)) - 1.0) < 1e-12


def test_hand_pose_in_object_composes_to_world_pose(sim, box):
    _hold_with_torques(sim)
    sim.step(0.3)
    p_o, q_o = sim.object_pose_world()
    p_h, q_h = sim.hand_pose_world()
    p_oh, q_oh = sim.hand_pose_in_object()
    T = lambda p, q: np.block([[Rotation.from_quat(q).as_matrix(), np.reshape(p, (3, 1))],  # noqa: E731
                               [np.zeros((1, 3)), np.ones((1, 1))]])
    np.testing.assert_allclose(T(p_o, q_o) @ T(p_oh, q_oh), T(p_h, q_h), atol=1e-12)
    # the palm pose is MuJoCo's own body pose (xpos) of the palm
    mujoco.mj_kinematics(sim.model, sim.data)
    np.testing.assert_allclose(sim.data.xpos[sim.scene.palm_body_id], p_h, atol=1e-12)


def test_actuator_torque_is_the_impedance_law(sim):
    """tau = clip(k_p (q_d - q) - k_d qdot) with q, qdot measured before the step."""
    rng = np.random.default_rng(1)
    q_d = sim.closed.q_closed_rad + rng.uniform(-0.1, 0.1, 12)
    sim.set_position_setpoints(q_d)
    for _ in range(5):
        q16, qd16, _ = sim.joint_state()
        idx = [JOINT_NAMES.index(n) for n in ACTUATED_JOINT_NAMES]
        expect = np.clip(K_P * (q_d - q16[idx]) - K_D * qd16[idx], TAU_MIN_NM, TAU_MAX_NM)
        assert sim.step(sim.control_period_s) == 1
        np.testing.assert_allclose(sim.actuator_torques_nm(), expect, atol=1e-10)


def test_setpoint_moves_a_free_joint_to_it(sim):
    """Open finger 1's coupled middle joint away from the object: the free joint pair settles at
    q_d (up to the joint friction, 2 x 0.02 N m / k_p = 8 mrad), j3 following j2."""
    q_d = sim.q_hold_rad.copy()
    j = ACTUATED_JOINT_NAMES.index("f1_j2")
    q0 = sim.joint_state()[0][JOINT_NAMES.index("f1_j2")]
    q_d[j] = q0 - 0.3
    sim.set_position_setpoints(q_d)
    sim.step(0.6)
    q16 = sim.joint_state()[0]
    q = q16[JOINT_NAMES.index("f1_j2")]
    assert q0 - q > 0.28
    assert abs(q - q_d[j]) < 2 * 0.02 / K_P + 1e-3
    assert abs(q16[JOINT_NAMES.index("f1_j3")] - q) < 2e-3


def test_setpoint_beyond_the_range_is_clamped_and_torques_stay_within_limits(sim):
    q = sim.closed.q_closed_rad
    lo, hi = setpoint_clamp_range(sim.settings.k_p_nm_per_rad)
    for sign in (+1.0, -1.0):
        sim.set_position_setpoints(q + sign * 0.9)  # beyond the range, within the reject margin
        np.testing.assert_array_equal(sim.q_setpoint_rad, np.clip(q + sign * 0.9, lo, hi))
        sim.step(0.01)
        assert np.all(sim.actuator_torques_nm() <= TAU_MAX_NM + 1e-12)
        assert np.all(sim.actuator_torques_nm() >= TAU_MIN_NM - 1e-12)
        _, _, eff = sim.joint_state()
        assert np.all(np.abs(eff) <= np.max(TAU_MAX_NM) + 1e-12)


@pytest.mark.parametrize("offset", [100.0, -100.0, 1e11])
def test_absurd_setpoint_is_rejected_and_changes_nothing(sim, offset):
    before = sim.q_setpoint_rad
    with pytest.raises(ValueError, match="outside the joint range"):
        sim.set_position_setpoints(sim.closed.q_closed_rad + offset)
    np.testing.assert_array_equal(sim.q_setpoint_rad, before)
    sim.step(0.01)
    assert np.all(np.isfinite(sim.data.ctrl)) and np.all(np.abs(sim.data.ctrl) < 10.0)


def test_effort_of_coupled_joints(sim):
    """effort16: actuator torque at the actuated joints, 0 at f{i}_j3: C^T effort16 = tau_act."""
    _hold_with_torques(sim)
    sim.step(0.1)
    _, _, eff = sim.joint_state()
    for f in ("f1", "f2", "f3", "f4"):
        assert eff[JOINT_NAMES.index(f"{f}_j3")] == 0.0
    np.testing.assert_allclose(coupling_matrix().T @ eff, sim.actuator_torques_nm(), atol=0)


@pytest.mark.parametrize("bad", [[np.nan] * 12, [0.0] * 11, [0.0] * 13, [np.inf] + [0.0] * 11,
                                 "twelve", [[0.0] * 12]])
def test_bad_setpoints_raise_and_change_nothing(sim, bad):
    before = sim.q_setpoint_rad
    ctrl = sim.data.ctrl.copy()
    with pytest.raises(ValueError):
        sim.set_position_setpoints(bad)
    np.testing.assert_array_equal(sim.q_setpoint_rad, before)
    np.testing.assert_array_equal(sim.data.ctrl, ctrl)


def test_bad_arguments_raise(sim, box, grasp):
    for call in (lambda: sim.step(-0.1), lambda: sim.step(math.nan), lambda: sim.step_periods(-1),
                 lambda: sim.set_lift_force(-1.0), lambda: sim.set_lift_force(math.inf),
                 lambda: sim.point_cloud_world([0, 0, 0], [0, 0, 0], 4, 4, 45.0),
                 lambda: sim.point_cloud_world([1, 0, 0], [0, 0, 0], 0, 4, 45.0),
                 lambda: sim.point_cloud_world([1, 0, 0], [0, 0, 0], 4, 4, 180.0)):
        with pytest.raises(ValueError):
            call()
    with pytest.raises(ValueError, match="load"):
        BridgeSim().joint_state()
    with pytest.raises(ValueError):
        ArmLiftSettings(lift_speed_m_s=0.0)
    with pytest.raises(ValueError):
        with_mass(box, -1.0)


def test_failed_load_keeps_the_scenario(sim, box, grasp):
    sim.step(0.05)
    t, q = sim.time_s, sim.joint_state()[0]
    bad = box_pinch_grasp(box)
    bad.p_object_hand_m = np.array([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError):
        sim.load(bad, box, seed=0)
    assert sim.time_s == t and sim.grasp is grasp
    np.testing.assert_array_equal(sim.joint_state()[0], q)


def test_step_carries_the_remainder(sim):
    T = sim.control_period_s
    assert sim.step(1.5 * T) == 1
    assert sim.step(1.5 * T) == 2  # 3 periods in total
    assert sim.time_s == pytest.approx(3 * T, abs=1e-12)
    assert sim.step(0.0) == 0


def test_lift_needs_force_above_the_weight_and_a_holding_grasp(sim):
    lift = sim.lift
    _hold_with_torques(sim, 4.0)
    sim.step(0.2)
    w = sim.object_weight_n
    assert w == pytest.approx(0.2 * 9.81)
    z0 = sim.object_pose_world()[0][2]
    zh0 = sim.hand_pose_world()[0][2]
    sim.set_lift_force(0.95 * w)  # below the weight: the arm holds still
    sim.step(0.5)
    assert sim.lift_height_m == 0.0
    assert abs(sim.object_pose_world()[0][2] - z0) < 1e-3
    sim.set_lift_force(1.05 * w)  # above: the hand rises at the lift speed, the object with it
    sim.step(1.0)
    h = sim.lift_height_m
    assert h == pytest.approx(lift.lift_speed_m_s * 1.0, abs=1e-9)
    assert sim.hand_pose_world()[0][2] - zh0 == pytest.approx(h, abs=1e-12)
    assert sim.object_pose_world()[0][2] - z0 > 0.8 * h
    sim.step(5.0)  # up to the maximum lift height, not beyond
    assert sim.lift_height_m == pytest.approx(lift.max_lift_height_m, abs=1e-12)
    assert sim.object_pose_world()[0][2] - z0 > 0.8 * lift.max_lift_height_m


def test_lift_leaves_an_object_the_grasp_does_not_hold(sim):
    z0 = sim.object_pose_world()[0][2]  # light-touch set-point only: no holding torque
    sim.set_lift_force(10.0)
    sim.step(1.0)
    assert sim.lift_height_m == pytest.approx(sim.lift.lift_speed_m_s, abs=1e-9)
    assert sim.object_pose_world()[0][2] - z0 < 0.2 * sim.lift_height_m


def test_point_cloud_lies_on_the_object_only(sim, box):
    pts = sim.point_cloud_world(**CAMERA)
    assert pts.shape[1] == 3 and len(pts) > 200
    d = signed_distance(box, _object_points(sim, box, pts), surface="mesh")
    assert np.max(np.abs(d)) < 1e-6
    # the same rays also hit the table and the hand: those hits were left out
    rays = camera_rays(CAMERA["camera_pos_m"], CAMERA["look_at_m"], CAMERA["width"],
                       CAMERA["height"], CAMERA["fov_deg"])
    geom = np.zeros(len(rays), dtype=np.int32)
    dist = np.zeros(len(rays))
    mujoco.mj_multiRay(sim.model, sim.data, np.array(CAMERA["camera_pos_m"], float),
                       rays.ravel(), None, True, -1, geom, dist, None, len(rays), 5.0)
    body = sim.model.geom_bodyid[geom[geom >= 0]]
    assert np.sum(geom == sim.scene.table_geom_id) > 100
    obj_hits = np.isin(geom, sim.scene.object_geom_ids)
    assert obj_hits.sum() == len(pts)
    assert np.any(~np.isin(body, [0, sim.scene.object_body_id,
                                  sim.model.geom_bodyid[sim.scene.table_geom_id]]))  # hand


def test_point_cloud_with_the_table(sim, box):
    obj_only = sim.point_cloud_world(**CAMERA)
    both = sim.point_cloud_world(**CAMERA, include_table=True)
    assert len(both) > len(obj_only) + 100
    d = signed_distance(box, _object_points(sim, box, both), surface="mesh")
    on_object = np.abs(d) < 1e-6
    assert on_object.sum() == len(obj_only)
    np.testing.assert_allclose(both[~on_object, 2], 0.0, atol=1e-9)  # the table top, world z 0


def test_point_cloud_from_above_excludes_the_hand_and_follows_the_lift(sim, box):
    _hold_with_torques(sim, 4.0)
    sim.step(0.2)
    sim.set_lift_force(5.0)
    sim.step(1.0)
    assert sim.lift_height_m > 0.02
    cam = dict(camera_pos_m=[0.25, 0.2, 0.45], look_at_m=[0.0, 0.0, 0.08], width=80, height=60,
               fov_deg=50.0)
    pts = sim.point_cloud_world(**cam)
    assert len(pts) > 50
    d = signed_distance(box, _object_points(sim, box, pts), surface="mesh")
    assert np.max(np.abs(d)) < 1e-6


def test_contact_forces_carry_the_weight(sim):
    """Newton: a held, resting object gets m g up from the hand, in total."""
    _hold_with_torques(sim, 4.0)
    sim.step(0.1)
    assert sim.remove_table() and not sim.remove_table()
    sim.step(1.0)
    a = sim.scene.object_dof_adr
    assert np.linalg.norm(sim.data.qvel[a:a + 3]) < 5e-3  # at rest in the hand
    cf = sim.contact_forces_hand()
    assert cf.names == CONTACT_BODIES and cf.f_object_world_n.shape == (5, 3)
    total = cf.f_object_world_n.sum(axis=0)
    np.testing.assert_allclose(total, [0.0, 0.0, sim.object_weight_n],
                               atol=0.03 * sim.object_weight_n)
    assert np.all(cf.n_contacts[:4] > 0)
    ok = cf.n_contacts > 0
    assert np.all(np.isfinite(cf.p_world_m[ok])) and np.all(np.isnan(cf.p_world_m[~ok]))
    # the thumb pushes against the three fingers: opposite x components
    assert cf.f_object_world_n[3, 0] * cf.f_object_world_n[:3, 0].sum() < 0


def test_deterministic_for_a_seed(box, grasp):
    def run(seed, look=False):
        b = BridgeSim()
        b.load(grasp, box, seed=seed)
        _hold_with_torques(b, 3.0)
        b.step(0.2)
        if look:  # sensing in between must not change the simulation
            b.point_cloud_world(**CAMERA)
            b.contact_forces_hand()
            b.hand_pose_in_object()
        b.set_lift_force(3.0)
        b.step(0.3)
        return np.concatenate([*b.joint_state(), *b.object_pose_world(),
                               b.point_cloud_world(**CAMERA).ravel()])

    a = run(3)
    np.testing.assert_array_equal(a, run(3))
    np.testing.assert_array_equal(a, run(3, look=True))
    c = run(4)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_with_mass_scales_the_inertia(box, grasp):
    heavy = with_mass(box, 0.5)
    assert heavy.mass_kg == 0.5 and box.mass_kg == pytest.approx(0.2)
    np.testing.assert_allclose(heavy.inertia_object, box.inertia_object * 0.5 / box.mass_kg)
    np.testing.assert_array_equal(heavy.com_object_m, box.com_object_m)
    b = BridgeSim()
    b.load(grasp, heavy, seed=0)
    assert b.object_weight_n == pytest.approx(0.5 * 9.81)
