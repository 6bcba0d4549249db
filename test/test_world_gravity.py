"""The load along world -z at closing (``gravity="world"``): ``ClosedGrasp.gravity_dir_hand``,
``close_and_bound(gravity=)``, ``OptimizerTorques(gravity=)`` / source ``optimizer_gw`` and
``EvalConfig.gravity``, checked against independent computations (MuJoCo's palm orientation;
the composition R_world_hand = R_world_object R_object_hand; the force balance of the plan)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import load_object
from tmd_torque.sim.examples import BOX_SPEC, box_pinch_grasp
from tmd_torque.sim.protocol import GraspSimulation, close_and_bound
from tmd_torque.sim.settings import SimSettings

F_G_N = 1.0


@pytest.fixture(scope="module")
def closed_box():
    obj = load_object(BOX_SPEC)
    sim = GraspSimulation(box_pinch_grasp(obj), obj, seed=0, settings=SimSettings())
    return sim, sim.close()


def _tilted(closed, angle_deg: float, axis=(1.0, 0.0, 0.0)):
    """The closed grasp with object and hand turned together about a world axis through the
    origin (the relative pose, q and contacts unchanged): a grasp of a tilted object."""
    R_t = Rotation.from_rotvec(np.radians(angle_deg) * np.asarray(axis) / np.linalg.norm(axis))
    return replace(
        closed,
        quat_xyzw_world_object=(R_t * Rotation.from_quat(closed.quat_xyzw_world_object)).as_quat(),
        quat_xyzw_world_hand=(R_t * Rotation.from_quat(closed.quat_xyzw_world_hand)).as_quat())


def _world_gravity_in_hand(closed) -> np.ndarray:
    """World -z in the hand frame through the object frame: R_oh^T R_wo^T (0, 0, -1)."""
    R_wo = Rotation.from_quat(closed.quat_xyzw_world_object).as_matrix()
    R_oh = Rotation.from_quat(closed.quat_xyzw_object_hand).as_matrix()
    return R_oh.T @ R_wo.T @ np.array([0.0, 0.0, -1.0])


def test_gravity_dir_hand_is_world_minus_z_of_mujocos_palm(closed_box):
    sim, closed = closed_box
    sim._set_state(sim._state_closed)
    R_palm = np.asarray(sim.data.xmat[sim.scene.palm_body_id]).reshape(3, 3)  # world <- palm
    np.testing.assert_allclose(closed.gravity_dir_hand, R_palm.T @ [0.0, 0.0, -1.0], atol=1e-9)
    # the box stands: world -z and object -z agree
    assert closed.gravity_tilt_deg < 0.5


@pytest.mark.parametrize("angle_deg, axis", [(15.0, (1, 0, 0)), (40.0, (0.3, 1.0, 0.0))])
def test_tilted_object_gravity_through_the_object_frame(closed_box, angle_deg, axis):
    _, closed = closed_box
    t = _tilted(closed, angle_deg, axis)
    np.testing.assert_allclose(t.gravity_dir_hand, _world_gravity_in_hand(t), atol=1e-9)
    assert t.gravity_tilt_deg == pytest.approx(angle_deg, abs=0.5)
    R_oh = Rotation.from_quat(t.quat_xyzw_object_hand).as_matrix()
    g_obj = R_oh.T @ [0.0, 0.0, -1.0]
    ang = np.degrees(np.arccos(np.clip(g_obj @ t.gravity_dir_hand, -1, 1)))
    assert ang == pytest.approx(angle_deg, abs=0.5)


def test_world_gravity_plan_balances_the_world_load(closed_box):
    from tmd_torque.torques.optimizer import OptimizerTorques
    from tmd_torque.torques.registry import get_torque_source

    _, closed = closed_box
    t = _tilted(closed, 15.0)
    R_oh = Rotation.from_quat(t.quat_xyzw_object_hand).as_matrix()
    g_world = _world_gravity_in_hand(t)
    g_obj = R_oh.T @ np.array([0.0, 0.0, -1.0])
    plans = {}
    for name, src in (("object", OptimizerTorques()), ("world", get_torque_source("optimizer_gw"))):
        tau = np.asarray(src(t, F_G_N))
        sol = src.last_solution
        assert sol.status == "optimal" and tau.shape == (12,)
        plans[name] = (tau, np.asarray(sol.f_contacts).reshape(-1, 3).sum(axis=0))
    # hand forces on the object carry the weight: sum f_i = -F_g g
    np.testing.assert_allclose(plans["world"][1], -F_G_N * g_world, atol=2e-3)
    np.testing.assert_allclose(plans["object"][1], -F_G_N * g_obj, atol=2e-3)
    assert np.linalg.norm(plans["world"][0] - plans["object"][0]) > 1e-3
    # untilted: both modes plan the same load (object -z = world -z to the settling's noise)
    tw = np.asarray(get_torque_source("optimizer_gw")(closed, F_G_N))
    to = np.asarray(OptimizerTorques()(closed, F_G_N))
    np.testing.assert_allclose(tw, to, atol=0.02)


def test_close_and_bound_world_gravity_and_bad_values():
    from tmd_torque.sim.evaluate import EvalConfig
    from tmd_torque.torques.optimizer import OptimizerTorques

    obj = load_object(BOX_SPEC)
    kw = dict(seed=0, settings=SimSettings(), kin=HandKinematics(),
              fg_max_rng=np.random.default_rng(0), f_g_rng=None, f_g_min_n=0.1,
              f_g_cap_n=20.0, fg_max_solves=2)
    b = close_and_bound(box_pinch_grasp(obj), obj, gravity="world", **kw)
    np.testing.assert_allclose(b.g_dir_hand, b.closed.gravity_dir_hand)
    with pytest.raises(ValueError, match="gravity"):
        close_and_bound(box_pinch_grasp(obj), obj, gravity="up", **kw)
    with pytest.raises(ValueError, match="gravity"):
        OptimizerTorques(gravity="down")
    with pytest.raises(ValueError, match="gravity"):
        EvalConfig(gravity="sideways")
    assert "gravity" not in EvalConfig().to_dict()
    assert EvalConfig(gravity="world").to_dict()["gravity"] == "world"


def test_sampler_check_and_label_config_take_the_option():
    from tmd_torque.data.labels import LabelConfig
    from tmd_torque.grasps.sampler import SamplerConfig, protocol_check

    obj = load_object(BOX_SPEC)
    kin = HandKinematics()
    for gravity in ("object", "world"):
        b = protocol_check(obj, box_pinch_grasp(obj), 0, SamplerConfig(gravity=gravity),
                           np.random.default_rng(0), kin=kin)
        R_oh = Rotation.from_quat(b.closed.quat_xyzw_object_hand).as_matrix()
        want = (b.closed.gravity_dir_hand if gravity == "world"
                else R_oh.T @ np.array([0.0, 0.0, -1.0]))
        np.testing.assert_allclose(b.g_dir_hand, want, atol=1e-12)
    with pytest.raises(ValueError, match="gravity"):
        SamplerConfig(gravity="up")
    with pytest.raises(ValueError, match="gravity"):
        LabelConfig(gravity="up")
    assert "gravity" not in LabelConfig().to_dict()  # manifests as before the option
    cfg = LabelConfig(gravity="world")
    assert LabelConfig.from_dict(cfg.to_dict()) == cfg
