"""Tests of the MuJoCo evaluation protocol (tmd_torque.sim, paper Sec. V-A / V-B).

The test grasp is ``tmd_torque.sim.examples.box_pinch_grasp``: a 4 x 10 x 10 cm box grasped from
above, the thumb (f4) on the +x face, the three fingers on the -x face.
"""

from __future__ import annotations

import json
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tmd_torque.grasps.format import Grasp, save_grasps
from tmd_torque.hand.description import ACTUATED_JOINT_NAMES, TAU_MAX_NM
from tmd_torque.objects.loader import load_object
from tmd_torque.sim import cli as sim_cli
from tmd_torque.sim.examples import BOX_SIZE_M, BOX_SPEC, box_pinch_grasp
from tmd_torque.sim.protocol import (
    GraspSimulation,
    check_torques,
    quat_wxyz_to_matrix,
    rotation_angle_deg,
    run_grasp,
    sweep,
    sweep_forces_n,
)
from tmd_torque.sim.scene import build_scene
from tmd_torque.sim.settings import SimSettings
from tmd_torque.torques import (
    BaselineConstant,
    BaselineScaled,
    FixedTorques,
    ZeroTorques,
    get_torque_source,
    register_torque_source,
    torque_source_names,
)
from tmd_torque.torques.baselines import baseline_constant_nm

BOX_X, BOX_Y, BOX_Z = BOX_SIZE_M


def _box():
    return load_object(BOX_SPEC)


def _box_grasp(obj, offset_hand_m=(0.0, 0.0, 0.0)) -> Grasp:
    return box_pinch_grasp(obj, offset_hand_m)


@pytest.fixture(scope="module")
def box():
    return _box()


@pytest.fixture(scope="module")
def box_grasp(box):
    return _box_grasp(box)


# --- scene ---------------------------------------------------------------------------------


@pytest.mark.parametrize("spec", ["box:0.05,0.06,0.12", "bottle:0.035,0.12,0.015,0.04"])
def test_scene_compiles_and_steps_one_second_under_noise_without_warnings(spec):
    obj = load_object(spec)
    sc = build_scene(obj)
    m = sc.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    # hand above the object, fingers pointing down; noisy set-points around mid-range
    d.mocap_pos[sc.palm_mocap_id] = [0.0, 0.0, obj.extents_m[2] + 0.45]
    d.mocap_quat[sc.palm_mocap_id] = [0.0, 1.0, 0.0, 0.0]
    mid = 0.5 * (sc.hand.q_min_rad + sc.hand.q_max_rad)
    n = round(1.0 / m.opt.timestep)
    for _ in range(n):
        d.ctrl[sc.actuator_ids] = mid + rng.normal(0.0, 0.3, 12)
        mujoco.mj_step(m, d)
    assert all(d.warning[i].number == 0 for i in range(len(d.warning)))
    assert np.all(np.isfinite(d.qpos))
    a = sc.object_qpos_adr
    # the object rests on the table: it sank at most a millimetre and did not slide
    assert abs(d.qpos[a + 2]) < 1e-3
    assert np.linalg.norm(d.qpos[a:a + 2]) < 1e-4


def test_scene_object_mass_properties_match_object_model(box):
    obj = load_object("bottle:0.035,0.12,0.015,0.04")
    for o in (box, obj):
        sc = build_scene(o)
        m, b = sc.model, sc.object_body_id
        assert m.body_mass[b] == pytest.approx(o.mass_kg, rel=1e-9)
        # MuJoCo diagonalises the full inertia: its principal moments are the eigenvalues
        np.testing.assert_allclose(np.sort(m.body_inertia[b]),
                                   np.linalg.eigvalsh(o.inertia_object), rtol=1e-6)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        # world com = body frame origin + R com_object (body starts unrotated)
        np.testing.assert_allclose(d.xipos[b], d.xpos[b] + o.com_object_m, atol=1e-9)


def test_table_never_collides_with_the_hand(box):
    sc = build_scene(box)
    m = sc.model
    t = sc.table_geom_id
    for g in np.flatnonzero(sc.hand_geom_mask):
        assert not (m.geom_contype[g] & m.geom_conaffinity[t]
                    or m.geom_contype[t] & m.geom_conaffinity[g])
    for g in sc.object_geom_ids:  # but the object does touch both
        assert m.geom_contype[g] & m.geom_conaffinity[t]


# --- the weight phase against closed forms ----------------------------------------------


def test_weight_phase_is_free_fall_with_the_tested_net_weight(box):
    """Hand far away: after the table is removed the object falls with a = F / m."""
    g = _box_grasp(box, offset_hand_m=(0.0, 0.0, 0.3))  # the palm stays 30 cm higher
    st = SimSettings(stop_at_break=False, hold_time_s=0.08, object_xy_noise_m=0.0,
                     object_yaw_noise_rad=0.0)
    sim = GraspSimulation(g, box, settings=st)
    closed = sim.close()
    assert closed.contacts == []
    sim.apply_torques(np.zeros(12))
    for f in (0.0, 1.0, 3.0):
        h = sim.hold(f)
        t = h.t_hold_s
        drop_mm = 1e3 * 0.5 * f / box.mass_kg * t**2
        assert h.max_drop_mm == pytest.approx(drop_mm, abs=0.05 + 0.03 * drop_mm)
        assert h.broke == (drop_mm > 6.0)
        assert h.rotation_deg < 0.1


# --- the protocol on the box grasp ------------------------------------------------------


def test_closing_touches_the_box_with_thumb_and_fingers(box, box_grasp):
    sim = GraspSimulation(box_grasp, box)
    closed = sim.close()
    assert set(closed.fingers_in_contact) == {"f1", "f2", "f3", "f4"}
    assert closed.start_penetration_m == 0.0
    assert closed.q_closed_rad.shape == (12,)
    R_oh = Rotation.from_quat(closed.quat_xyzw_object_hand).as_matrix()
    for c in closed.contacts:
        # MuJoCo's contacts at the fingertips take the hand's fingertip friction and condim
        assert c.body.endswith("_l3")
        # the point lies on the box surface and the normal is the face's outward normal
        p_obj = R_oh @ c.p_hand_m + closed.p_object_hand_m
        n_obj = R_oh @ c.n_hand
        assert abs(abs(p_obj[0]) - 0.5 * BOX_X) < 2e-3 or abs(abs(p_obj[1]) - 0.5 * BOX_Y) < 2e-3
        face = np.argmax(np.abs(n_obj))
        assert abs(n_obj[face]) > 0.95 and np.sign(n_obj[face]) == np.sign(p_obj[face])
        assert c.f_normal_n > 0.0
    thumb = [c for c in closed.contacts if c.finger == "f4"]
    assert thumb and all((R_oh @ c.n_hand)[0] > 0.95 for c in thumb)  # thumb on the +x face
    d = sim.data
    sim._set_state(sim._state_closed)
    idx, hg = sim._hand_object_contacts()
    assert len(idx) == len(closed.contacts)
    for i in idx:
        assert d.contact.friction[i][0] == pytest.approx(0.9)
        assert d.contact.dim[i] == 4
    g = closed.grasp_closed()
    np.testing.assert_array_equal(g.q_rad, closed.q_closed_rad)
    assert g.object_spec == box_grasp.object_spec


def test_eq8_setpoint_makes_mujoco_apply_the_torques(box, box_grasp):
    sim = GraspSimulation(box_grasp, box)
    sim.close()
    tau = baseline_constant_nm() * 0.5
    tau[0] = 5.0  # beyond the abduction limit (1 N m): clamped
    tau_cmd, q_d = sim.apply_torques(tau)
    assert tau_cmd[0] == pytest.approx(TAU_MAX_NM[0])
    sim._set_state(sim._state_closed)
    q_m = sim.q_measured_rad()
    np.testing.assert_allclose(q_d, q_m + tau_cmd / sim.settings.k_p_nm_per_rad, atol=1e-12)
    sim._set_ctrl(q_d)
    mujoco.mj_forward(sim.model, sim.data)
    qdot = sim.data.qvel[sim.scene.actuated_dof_adr]
    f_act = sim.data.actuator_force[sim.scene.actuator_ids]
    # MuJoCo's position actuator: k_p (q_d - q) - k_d qdot, clipped to the forcerange
    expected = np.clip(tau_cmd - sim.settings.k_d_nms_per_rad * qdot, -TAU_MAX_NM, TAU_MAX_NM)
    np.testing.assert_allclose(f_act, expected, atol=1e-9)
    np.testing.assert_allclose(f_act, tau_cmd, atol=0.02)  # the closed hand is at rest


def test_constant_baseline_holds_and_zero_torque_drops_the_box(box, box_grasp):
    f_g = box.weight_n
    held = run_grasp(box_grasp, box, BaselineConstant(), f_g)
    assert not held.broke
    assert held.max_drop_mm < 6.0
    assert held.n_contacts >= 2 and "f4" in held.fingers_in_contact
    np.testing.assert_allclose(held.tau_nm, baseline_constant_nm())
    assert held.warnings == []
    assert held.closed.object_shift_closing_m < 2e-3  # closing hardly nudged the box
    assert held.closed.object_settle_drift_m < 1e-3  # it rests on the table
    dropped = run_grasp(box_grasp, box, ZeroTorques(), f_g)
    assert dropped.broke and dropped.max_drop_mm > 6.0 and dropped.t_break_s is not None
    # F_g = 0: a weightless object does not fall, even without torques
    weightless = run_grasp(box_grasp, box, ZeroTorques(), 0.0)
    assert not weightless.broke and weightless.max_drop_mm < 6.0


def test_runs_are_deterministic_for_a_seed(box, box_grasp):
    a = run_grasp(box_grasp, box, BaselineScaled(), 4.0, seed=3).to_dict()
    b = run_grasp(box_grasp, box, BaselineScaled(), 4.0, seed=3).to_dict()
    c = run_grasp(box_grasp, box, BaselineScaled(), 4.0, seed=4).to_dict()
    for d in (a, b, c):
        d.pop("wall_time_s")
    assert a == b
    assert a["closed"]["q_closed_rad"] != c["closed"]["q_closed_rad"]


def test_sweep_breaking_force_grows_with_the_torques(box, box_grasp):
    src = BaselineScaled()
    low = sweep(box_grasp, box, src, 2.0, step_n=1.0)
    high = sweep(box_grasp, box, src, 6.0, step_n=1.0)
    assert low.forces_n == sweep_forces_n(2.0, 1.0) == [float(k) for k in range(13)]
    assert high.f_prime_n is not None
    assert low.f_prime_n is None or low.f_prime_n < high.f_prime_n
    # the sweep re-runs the same weight phase: its F = F_g entry equals a plain run
    run = run_grasp(box_grasp, box, src, 6.0)
    h = high.holds[high.forces_n.index(6.0)]
    assert h.broke == run.broke
    assert h.translation_mm == pytest.approx(run.translation_mm, abs=1e-9)
    assert h.max_drop_mm == pytest.approx(run.max_drop_mm, abs=1e-9)
    ok = [f for f, b in zip(high.forces_n, high.broke, strict=True) if not b]
    assert high.f_prime_n == max(ok)
    json.dumps(high.to_dict(), allow_nan=False)


# --- small pieces and validation -----------------------------------------------------------


def test_rotation_angle_against_axis_angle():
    rng = np.random.default_rng(1)
    for _ in range(5):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        ang = rng.uniform(0.0, np.pi)
        R0 = Rotation.random(random_state=2).as_matrix()
        R1 = R0 @ Rotation.from_rotvec(ang * axis).as_matrix()
        assert rotation_angle_deg(R0, R1) == pytest.approx(np.degrees(ang), abs=1e-6)


def test_quaternion_matrix_is_scipys_to_the_bit():
    """quat_wxyz_to_matrix (the weight phase's) against Rotation.from_quat(...).as_matrix()
    on random unit and non-unit quaternions: the same numbers, bit for bit."""
    rng = np.random.default_rng(5)
    q = rng.normal(size=(3000, 4))
    q[:1000] /= np.linalg.norm(q[:1000], axis=1, keepdims=True)
    q[1000:1010] = np.eye(4)[np.arange(10) % 4]   # the axes, incl. identity
    for wxyz in q:
        ref = Rotation.from_quat([wxyz[1], wxyz[2], wxyz[3], wxyz[0]]).as_matrix()
        np.testing.assert_array_equal(quat_wxyz_to_matrix(wxyz), ref)


def test_sweep_forces_follow_the_paper_grid():
    f = sweep_forces_n(3.2, 0.5)
    assert f[0] == 0.0 and f[-1] == 13.0 and len(f) == 27
    assert np.allclose(np.diff(f), 0.5)
    with pytest.raises(ValueError):
        sweep_forces_n(-1.0)
    with pytest.raises(ValueError):
        sweep_forces_n(1.0, 0.0)


def test_bad_inputs_raise_value_error(box, box_grasp):
    with pytest.raises(ValueError):
        check_torques(np.zeros(11))
    with pytest.raises(ValueError):
        check_torques([np.nan] + [0.0] * 11)
    with pytest.raises(ValueError):
        run_grasp(box_grasp, box, ZeroTorques(), -1.0)
    with pytest.raises(ValueError):
        run_grasp(box_grasp, box, ZeroTorques(), float("nan"))
    with pytest.raises(ValueError):
        run_grasp(box_grasp, box, lambda closed, f: np.zeros(3), 1.0)
    with pytest.raises(ValueError):
        SimSettings(timestep_s=-0.001)
    with pytest.raises(ValueError):
        SimSettings(timestep_s=0.003)  # 500 Hz control is not a whole number of steps
    with pytest.raises(ValueError):
        SimSettings(hold_time_s=float("inf"))
    with pytest.raises(ValueError):
        GraspSimulation(replace(box_grasp, q_rad=np.zeros(5)), box)
    sim = GraspSimulation(box_grasp, box)
    with pytest.raises(ValueError):
        sim.apply_torques(np.zeros(12))  # not closed yet
    with pytest.raises(ValueError):
        sim.hold(1.0)


def test_torque_source_registry():
    assert {"baseline_constant", "baseline_scaled", "zero"} <= set(torque_source_names())
    np.testing.assert_allclose(get_torque_source("baseline_scaled")(None, 5.0),
                               0.5 * baseline_constant_nm())
    with pytest.raises(ValueError):
        get_torque_source("no-such-source")
    with pytest.raises(ValueError):
        register_torque_source("zero", ZeroTorques)
    with pytest.raises(ValueError):
        register_torque_source("bad-lazy", "no_colon")
    register_torque_source("test-fixed", lambda: FixedTorques(np.full(12, 0.1)), overwrite=True)
    np.testing.assert_allclose(get_torque_source("test-fixed")(None, 1.0), np.full(12, 0.1))
    register_torque_source("test-lazy", "tmd_torque.torques.adapter:ZeroTorques",
                           overwrite=True)
    assert isinstance(get_torque_source("test-lazy"), ZeroTorques)
    register_torque_source("test-missing", "tmd_torque.no_such_module:X", overwrite=True)
    with pytest.raises(ValueError):
        get_torque_source("test-missing")


def test_cli_run_and_sweep_print_json(tmp_path, box, box_grasp, capsys):
    import argparse

    path = save_grasps(tmp_path / "grasps.json", [box_grasp])
    parser = argparse.ArgumentParser()
    sim_cli.add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["sim", "run", str(path), "--torques", "baseline-constant",
                              "--f-g", "2", "--json"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["broke"] is False and out["joint_names"] == list(ACTUATED_JOINT_NAMES)
    assert out["torques"] == "baseline_constant"  # old spelling accepted, printed in the new
    assert len(out["closed"]["q_closed_rad"]) == 12
    args = parser.parse_args(["sim", "sweep", str(path), "--torques", "baseline-scaled",
                              "--f-g", "2", "--step", "4", "--json"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["forces_n"] == [0.0, 4.0, 8.0, 12.0]
    args = parser.parse_args(["sim", "run", str(path), "--torques", "zero", "--f-g", "2",
                              "--index", "3"])
    with pytest.raises(ValueError):
        args.func(args)
    with pytest.raises(SystemExit):
        parser.parse_args(["sim", "run", str(path), "--torques", "zero", "--f-g", "-1"])


def test_guarded_closing_does_not_push_the_object():
    """Issue 8 item 6. Grasp 20 of bench/data/grasp_set_v1.json (a 4 x 6.6 x 11 cm box, 0.15 kg):
    finger f3 finds no object surface, closes on into the overshoot and, through f2's distal
    link, pushed the box 33 mm over the table. Guarded closing (a closing finger stops when it
    runs into a stopped finger) keeps the box within 3 mm, with the same fingers on it."""
    from pathlib import Path

    from tmd_torque.grasps.format import load_grasps

    g = load_grasps(Path(__file__).parent / "data" / "grasps_closing_regression.json")[0]
    obj = load_object(g.object_spec)
    old = GraspSimulation(g, obj, seed=20, settings=SimSettings(stop_on_finger_contact=False))
    c_old = old.close()
    assert c_old.object_shift_closing_m > 0.01        # the failure, still reproducible
    sim = GraspSimulation(g, obj, seed=20)
    c = sim.close()
    assert c.object_shift_closing_m <= 0.003
    assert "f4" in c.fingers_in_contact and len(c.fingers_in_contact) >= 2
    assert c.object_settle_drift_m < 0.002 and c.object_settle_time_s >= 0.2
    assert c.summary()["object_settle_tilt_deg"] < 1.0
