"""Options for thin, flat and small objects: the pedestal support (sim.scene.support_box), the
pinch roll about its axis (grasps.sampler.roll_pinch), curled idle fingers (T9), the
proposal's opposition from MuJoCo's contacts, and the sampler's per-type funnel
(SamplingReport.candidates_by_type / checks_by_type, check_outcome)."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tmd_torque.grasps import grasp_types as gt
from tmd_torque.grasps import sampler as sm
from tmd_torque.hand.description import Q_MAX_RAD, Q_MIN_RAD
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import load_object
from tmd_torque.sim.scene import TABLE_GEOM, build_scene, scene_xml, support_box
from tmd_torque.sim.settings import SimSettings

PLATE = "book:0.16,0.2,0.008"  # a thin flat book lying on the table
ROD = "rod:0.011,0.19"


@pytest.fixture(scope="module")
def kin():
    return HandKinematics()


def test_support_box_of_table_and_pedestal():
    obj = load_object(PLATE)
    c, h = support_box(obj, SimSettings())
    np.testing.assert_array_equal(c, [0.0, 0.0])
    np.testing.assert_array_equal(h, SimSettings().table_half_extents_m[:2])
    st = SimSettings(pedestal_rim_m=0.03)
    c, h = support_box(obj, st)
    # independent: the book is centred on its centre of mass, 16 x 20 cm -> half 8, 10 cm;
    # h = max(h_min, min(f e, e - r)) with f = 0.5
    np.testing.assert_allclose(c, obj.com_object_m[:2], atol=1e-12)
    np.testing.assert_allclose(h, [0.04, 0.05], atol=1e-9)
    _, h = support_box(obj, SimSettings(pedestal_rim_m=0.07, pedestal_max_frac=0.9))
    np.testing.assert_allclose(h, [0.01, 0.03], atol=1e-9)
    # a narrow object keeps the smallest half extent
    rod = load_object(ROD)
    _, h = support_box(rod, SimSettings(pedestal_rim_m=0.03, pedestal_min_half_m=0.012))
    np.testing.assert_allclose(h, [0.0475, 0.012], atol=1e-9)
    with pytest.raises(ValueError):
        SimSettings(pedestal_rim_m=-0.01)
    with pytest.raises(ValueError):
        SimSettings(pedestal_min_half_m=0.0)


def test_pedestal_scene_geom_and_default_xml_unchanged():
    obj = load_object(PLATE)
    st = SimSettings(pedestal_rim_m=0.03)
    sc = build_scene(obj, st)
    g = sc.model.geom(TABLE_GEOM)
    np.testing.assert_allclose(g.size, [0.04, 0.05, st.table_half_extents_m[2]], atol=1e-9)
    d = mujoco.MjData(sc.model)
    mujoco.mj_forward(sc.model, d)
    top = d.geom_xpos[g.id][2] + g.size[2]
    assert abs(top) < 1e-9  # the pedestal's top is the table's plane z = 0
    # the default scene has no pedestal position attribute (bit for bit the table scene)
    assert 'class="tmd_table" type="box" size="0.4 0.4 0.02"/>' in scene_xml(obj, SimSettings())
    # the object rests on the pedestal: after settling it has not tipped or fallen
    from tmd_torque.grasps.format import Grasp
    from tmd_torque.sim.protocol import GraspSimulation

    R = sm.hand_rotation([0.0, 0.0, -1.0], 0.0)
    q = Rotation.from_matrix(R).as_quat()
    grasp = Grasp(object_spec=obj.spec, p_object_hand_m=np.array([0.0, 0.0, 0.4]),
                  quat_xyzw_object_hand=q, q_rad=np.zeros(12),
                  approach_dir_object=np.array([0.0, 0.0, -1.0]), group=0, score=0.0,
                  score_kind="test", meta={})
    closed = GraspSimulation(grasp, obj, seed=0, settings=st, scene=sc).close()
    assert closed.object_settle_drift_m < 1e-3
    assert closed.object_settle_tilt_deg < 0.5


def test_pinch_pose_on_a_pedestal_ignores_tips_beyond_its_top(kin):
    pk = gt.PinchKinematics(kin, kin.hand)
    q0 = np.zeros(12)
    qc = gt.closing_target(q0, 1.45, 1.7)
    pinch = pk.pinch(gt.PRECISION, q0, qc, 0.01, 0.01)
    assert pinch is not None
    a = np.array([0.0, 0.0, -1.0])
    aim = gt.Aim(np.array([1.0, 0.0, 0.0]), 0.0, np.array([0.0, 0.0, 0.003]), 0.01, np.zeros(4))
    _, _, lift_table = gt.pinch_pose(aim, a, pinch, False, pk.r_tip, 0.002)
    assert lift_table > 0.01  # the tips would be below the table top
    far = (np.array([0.5, 0.5]), np.array([0.02, 0.02]))  # a pedestal far from the tips
    _, _, lift_far = gt.pinch_pose(aim, a, pinch, False, pk.r_tip, 0.002, far)
    assert lift_far == 0.0
    under = (np.zeros(2), np.array([0.02, 0.02]))
    _, _, lift_under = gt.pinch_pose(aim, a, pinch, False, pk.r_tip, 0.002, under)
    assert lift_under == pytest.approx(lift_table)


def test_roll_pinch_keeps_pinch_point_and_axis_and_clears_the_table(kin):
    obj = load_object(ROD)
    cfg = sm.SamplerConfig(grasp_types=(gt.PRECISION,), pinch_roll_search=True)
    scene = sm.ClosingScene(obj, cfg, kin.hand)
    pk = gt.PinchKinematics(kin, kin.hand)
    pts = gt.surface_points(obj.mesh)
    n_rolled = 0
    for k in range(12):
        rng = np.random.default_rng([5, k])
        a = sm.sample_approach_dirs(rng, 1, gt.PINCH_MAX_APPROACH_Z)[0]
        q_ray = gt.sample_preshape(rng, gt.PRECISION)
        qc = gt.closing_target(q_ray, cfg.close_j1_rad, cfg.close_j2_rad)
        placed = gt.place_pinch(pk, pts, a, gt.PRECISION, q_ray, qc, 0.01, False, 0.002, rng)
        if isinstance(placed, str):
            continue
        q16 = sm._q16(placed.pinch.q_open_rad)
        out = sm.roll_pinch(scene, cfg, placed.p_object_hand_m, placed.R_object_hand, a,
                            placed.pinch.p_pinch_hand_m, placed.aim.d, q16)
        if out is None:
            continue
        n_rolled += 1
        p2, R2, a2, beta = out
        pin = placed.p_object_hand_m + placed.R_object_hand @ placed.pinch.p_pinch_hand_m
        np.testing.assert_allclose(p2 + R2 @ placed.pinch.p_pinch_hand_m, pin, atol=1e-12)
        # the pinch axis (hand u) still maps onto the same line d in the object frame
        u_obj = R2 @ placed.pinch.u_hand
        assert abs(abs(u_obj @ placed.aim.d) - 1.0) < 1e-9
        np.testing.assert_allclose(R2.T @ R2, np.eye(3), atol=1e-12)
        assert a2[2] <= cfg.max_approach_z + 1e-12
        assert abs(np.linalg.norm(a2) - 1.0) < 1e-12
        # independent: the rotation is about d by beta
        Q = R2 @ placed.R_object_hand.T
        rv = Rotation.from_matrix(Q).as_rotvec()
        assert abs(np.linalg.norm(rv) - abs(beta)) < 1e-9
        if abs(beta) > 1e-9:
            assert abs(abs(rv @ placed.aim.d) / np.linalg.norm(rv) - 1.0) < 1e-9
        # its clearance margin as roll_pinch defines it
        scene.set_state(p2, R2, q16)
        m = min(scene.min_distance(scene.hand_geoms, [scene.table_geom]) - 0.002,
                scene.min_distance(scene.finger_geoms, scene.obj_geoms) - 0.002,
                scene.min_distance(scene.palm_geoms, scene.obj_geoms) - cfg.pinch_palm_gap_m)
        assert m >= -sm.ROLL_TOL_M - 1e-9
    assert n_rolled >= 3


def test_curled_idle_fingers_hold_their_preshape():
    rng = np.random.default_rng(3)
    for gtype in (gt.PRECISION, gt.TRIPOD):
        idle = gt.idle_fingers(gtype)
        assert idle and not set(idle) & set(gt.PINCH[gtype].closing)
        for _ in range(50):
            q0 = gt.sample_preshape(rng, gtype, idle_curled=True)
            assert np.all(q0 >= Q_MIN_RAD) and np.all(q0 <= Q_MAX_RAD)
            qc = gt.closing_target(q0, 1.45, 1.7)
            q = gt.pinch_closing_target(q0, qc, gtype, 0.3, idle_curled=True)
            for fi in idle:
                assert 0.9 <= q0[3 * fi + 1] <= 1.2 and 0.9 <= q0[3 * fi + 2] <= 1.3
                np.testing.assert_array_equal(q[3 * fi:3 * fi + 3], q0[3 * fi:3 * fi + 3])
    assert gt.idle_fingers(gt.LATERAL) == ()
    # off: the draws are those of the default pre-shape, bit for bit
    np.testing.assert_array_equal(gt.sample_preshape(np.random.default_rng(4), gt.PRECISION),
                                  gt.sample_preshape(np.random.default_rng(4), gt.PRECISION,
                                                     idle_curled=False))


def _bounded(f, contacts=(), fingers=(), shift=0.0, n_planned=3):
    closed = SimpleNamespace(contacts=list(contacts), fingers_in_contact=tuple(fingers),
                             object_shift_closing_m=shift)
    return SimpleNamespace(f_g_max_n=f, closed=closed, problem=SimpleNamespace(
        n_contacts=n_planned))


def test_check_outcome_classification():
    ok = ["c"] * 3
    assert sm.check_outcome(None, 0.5) == "check_error"
    assert sm.check_outcome(_bounded(0.6, ok, ("f1", "f4")), 0.5) == "accepted"
    assert sm.check_outcome(_bounded(0.0), 0.5) == "closed_no_contact"
    assert sm.check_outcome(_bounded(0.0, ok, ("f1", "f2")), 0.5) == "closed_no_opposition"
    assert sm.check_outcome(_bounded(0.0, ok, ("f4",)), 0.5) == "closed_no_opposition"
    assert sm.check_outcome(_bounded(0.1, ok, ("f1", "f4"), shift=0.006), 0.5) == "closed_moved"
    assert sm.check_outcome(_bounded(0.0, ok, ("f1", "f4"), n_planned=0), 0.5) \
        == "closed_no_planned_contact"
    assert sm.check_outcome(_bounded(0.2, ok, ("f1", "f4")), 0.5) == "closed_weak"
    assert set(sm.CHECK_OUTCOMES) >= {"accepted", "closed_weak"}


def test_funnel_counts_add_up_and_options_stay_off_by_default(kin):
    cfg = sm.SamplerConfig()
    assert not (cfg.pinch_roll_search or cfg.pinch_idle_curled or cfg.opposition_from_sim)
    assert SimSettings().pedestal_rim_m == 0.0
    obj = load_object(ROD)
    cfg = sm.SamplerConfig(grasp_types="auto", pinch_roll_search=True, opposition_from_sim=True,
                           fg_max_time_s=None)
    grasps, rep = sm.sample_grasp_set(obj, np.random.default_rng(2), 16, config=cfg, kin=kin)
    assert sum(v["drawn"] for v in rep.candidates_by_type.values()) == 16
    for t, v in rep.candidates_by_type.items():
        rejected = sum(n for k, n in v.items() if k not in ("drawn", "kept"))
        assert v["drawn"] == v["kept"] + rejected
        c = rep.checks_by_type[t]
        assert sum(c.values()) == v["kept"]
    assert sum(c["accepted"] for c in rep.checks_by_type.values()) == len(grasps)
    assert sum(v["kept"] for v in rep.candidates_by_type.values()) == rep.n_kept_candidates
    for g in grasps:
        if g.meta["grasp_type"] != "power":
            assert "pinch_roll_rad" in g.meta


def test_bench_options_and_funnel():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))
    import bench_label_continuity as b

    assert b._options(["pinch_roll_search=True", "x=0.03", "t=[1, 2]"], "--s") == {
        "pinch_roll_search": True, "x": 0.03, "t": (1, 2)}
    with pytest.raises(ValueError):
        b._options(["novalue"], "--s")
    args = SimpleNamespace(sim=["pedestal_rim_m=0.03"], sampler=["opposition_from_sim=True"],
                           grasp_types="auto")
    st = b.sim_settings_arg(args)
    assert st.pedestal_rim_m == 0.03
    cfg = b.sampler_config_arg(args, 0.00025, st)
    assert cfg.opposition_from_sim and cfg.sim_settings == st and cfg.grasp_types == "auto"
    recs = [{"candidates_by_type": {"precision": {"drawn": 4, "kept": 1, "no_aim": 3}},
             "checks_by_type": {"precision": {"accepted": 1, "not_checked": 0}}},
            {"candidates_by_type": {"precision": {"drawn": 2, "kept": 2, "no_aim": 0}},
             "checks_by_type": {"precision": {"accepted": 1, "closed_weak": 1}}}]
    f = b.funnel(recs)
    assert f == {"precision": {"drawn": 6, "kept": 3, "no_aim": 3, "accepted": 2,
                               "not_checked": 0, "closed_weak": 1}}
    assert math.isfinite(len(b.funnel_markdown([{"family": "rod", "funnel": f}])))


def test_reachable_points_and_com_anchors():
    pts = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.002], [0.0, 0.0, 0.03], [0.003, 0.004, 0.02],
                    [0.1, 0.1, 0.03]])
    nrm = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0],
                    [0.0, 0.0, 1.0]])
    support = (np.zeros(2), np.array([0.01, 0.01]))
    out = gt.reachable_points(pts, nrm, support, 0.014, 0.002)
    # the bottom point's fingertip would sit inside the pedestal; the side point's tip centre
    # (x = 0.064) lies beyond 0.01 + 0.016; the top points' tips are high enough
    np.testing.assert_array_equal(out, pts[1:])
    com = np.array([0.0, 0.0, 0.015])
    a = gt.com_anchors(pts, com)
    np.testing.assert_array_equal(a, pts[[2, 3]])  # within 1 cm of the vertical, above c
    far = gt.com_anchors(pts[[1, 4]], com)  # none near: the nearest upper points
    np.testing.assert_array_equal(far, pts[[4]])


def test_pinch_through_com_puts_the_line_on_the_vertical_of_the_com(kin):
    pk = gt.PinchKinematics(kin, kin.hand)
    obj = load_object(ROD)
    pts = gt.surface_points(obj.mesh)
    com = np.asarray(obj.com_object_m)
    n_ok = 0
    for k in range(10):
        rng = np.random.default_rng([9, k])
        a = np.array([0.0, 0.0, -1.0])
        aim = gt.aim_point(pts, a, 0.11, pk.r_tip, rng, anchors_m=gt.com_anchors(pts, com),
                           com_m=com)
        if aim is None:
            continue
        n_ok += 1
        # the line p_aim + x d passes within ~1 cm (the anchor radius + the slab) of c's
        # vertical, at c's height (approach from straight above)
        d = aim.d
        v = com - aim.p_aim_m
        v_h = v - (v @ d) * d
        assert abs(v_h[2]) < 1e-9 + 1e-3
        assert np.linalg.norm(v_h[:2]) < gt.COM_ANCHOR_RADIUS_M + gt.SLAB_HALF_M + 1e-9
    assert n_ok >= 5


def test_pedestal_keys_recorded_only_when_set():
    from tmd_torque.sim.evaluate import EvalConfig
    from tmd_torque.sim.settings import PEDESTAL_KEYS

    assert not set(PEDESTAL_KEYS) & set(SimSettings().to_dict())
    assert not set(PEDESTAL_KEYS) & set(EvalConfig().to_dict()["settings"])
    d = SimSettings(pedestal_rim_m=0.03).to_dict()
    assert {k: d[k] for k in PEDESTAL_KEYS} == {"pedestal_rim_m": 0.03, "pedestal_max_frac": 0.5,
                                                "pedestal_min_half_m": 0.002}
    assert SimSettings(**d) == SimSettings(pedestal_rim_m=0.03)
    assert set(PEDESTAL_KEYS) <= set(EvalConfig(settings=SimSettings(
        pedestal_rim_m=0.03)).to_dict()["settings"])


def test_pedestal_grows_until_the_object_rests_on_it():
    from tmd_torque.sim import scene as sc

    # a square patch resting on a pedestal centred under c: rests; c off the patch: does not
    g = np.stack(np.meshgrid(np.linspace(-0.02, 0.02, 21), np.linspace(-0.02, 0.02, 21)),
                 -1).reshape(-1, 2)
    assert sc._rests_on(g, np.zeros(2), np.array([0.01, 0.01]))
    assert not sc._rests_on(g + [0.03, 0.0], np.zeros(2), np.array([0.01, 0.01]))
    # a line contact (a rod lying): on the line and inside its ends
    line = np.stack([np.linspace(-0.05, 0.05, 30), np.zeros(30)], 1)
    assert sc._rests_on(line, np.zeros(2), np.array([0.02, 0.002]))
    assert not sc._rests_on(line, np.array([0.0, 0.003]), np.array([0.02, 0.004]))
    st = SimSettings(pedestal_rim_m=0.016)
    # a T lying flat: the first pedestal (half the extents, 3.5 x 4.5 cm) tips it over (its
    # centre of mass lies near the bar's edge): the pedestal grows by 1.5 until it carries it
    t = load_object("tshape:0.1603,0.1873,0.0246,0.0196,1")
    c, h = support_box(t, st)
    lo, hi = np.asarray(t.bounds_object_m)[:, :2]
    e = np.minimum(c - lo, hi - c)
    h0 = np.maximum(np.minimum(0.5 * e, e - 0.016), 0.002)
    assert np.all(h > h0 + 1e-6)
    assert sc._rests_on(sc._bottom_points_xy(t), c, h)
    assert not sc._rests_on(sc._bottom_points_xy(t), c, h0)
    # the rod keeps its narrow line pedestal
    _, hr = support_box(load_object(ROD), st)
    np.testing.assert_allclose(hr, [0.0475, 0.002], atol=1e-9)


def test_rim_power_pose_levels_the_approach_and_sets_the_thumb_axis_vertical(kin):
    com = np.array([0.01, -0.02, 0.003])
    a, psi, aim = sm.rim_power_pose([0.6, 0.0, -0.8], 0.5, com, 0.004)
    np.testing.assert_allclose(a, [1.0, 0.0, 0.0], atol=1e-12)
    R = sm.hand_rotation(a, psi)
    # independent: the hand's x column (thumb side, +x) is world +z, its z the approach
    np.testing.assert_allclose(R[:, 0], [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(R[:, 2], a, atol=1e-12)
    np.testing.assert_allclose(aim, [0.01, -0.02, 0.004], atol=1e-12)
    # and the thumb tip lies above the fingers' tips at the open hand (q = 0)
    tips = {n: p for n, (_, p) in kin.link_poses(np.zeros(12)).items() if n.endswith("_tip")}
    assert (R @ tips["f4_tip"])[2] > max((R @ tips[f])[2] for f in ("f1_tip", "f2_tip",
                                                                   "f3_tip"))
    # the spread: u_psi = 1 tilts the axis by RIM_PSI_SPREAD_RAD from the vertical
    a, psi, _ = sm.rim_power_pose([0.0, 1.0, 0.1], 1.0, com, 0.004)
    R = sm.hand_rotation(a, psi)
    assert math.degrees(math.acos(R[2, 0])) == pytest.approx(
        math.degrees(sm.RIM_PSI_SPREAD_RAD), abs=1e-9)
    # a vertical draw falls back to +x
    a, _, _ = sm.rim_power_pose([0.0, 0.0, -1.0], 0.5, com, 0.004)
    np.testing.assert_allclose(a, [1.0, 0.0, 0.0])


def test_flat_objects_and_the_rim_power_share():
    assert sm.is_flat([0.006, 0.16, 0.21]) and not sm.is_flat([0.05, 0.06, 0.2])
    with pytest.raises(ValueError):
        sm.is_flat([0.0, 0.1, 0.2])
    with pytest.raises(ValueError):
        sm.is_flat([np.nan, 0.1, 0.2])
    cfg = sm.SamplerConfig(grasp_types="auto", power_rim=True)
    plate = [0.006, 0.16, 0.21]
    w0 = cfg.type_shares(plate)
    w = cfg.type_shares(plate, rim=True)
    assert w0["power"] == 0.0 and w["power"] == pytest.approx(sm.RIM_POWER_SHARE)
    assert sum(w.values()) == pytest.approx(1.0)
    # the others keep their ratios
    assert w["precision"] / w["lateral"] == pytest.approx(w0["precision"] / w0["lateral"])
    assert not sm.SamplerConfig().power_rim


def test_power_rim_on_a_pedestal_draws_level_rim_grasps(kin):
    obj = load_object(PLATE)
    st = SimSettings(pedestal_rim_m=0.016)
    cfg = sm.SamplerConfig(grasp_types=("power",), power_rim=True, sim_settings=st,
                           min_fg_max_n=0.0, n_candidates=16)
    cands = sm.sample_candidates(obj, np.random.default_rng(4), cfg, kin=kin)
    assert cands
    for c in cands:
        assert c.grasp.meta["power_rim"] is True
        a = np.asarray(c.grasp.approach_dir_object)
        assert abs(a[2]) < 1e-9
    # without a pedestal the option changes nothing (the table candidates bit for bit)
    c_off = sm.sample_candidates(obj, np.random.default_rng(4), sm.SamplerConfig(min_fg_max_n=0.0,
                                 n_candidates=8), kin=kin)
    c_on = sm.sample_candidates(obj, np.random.default_rng(4), sm.SamplerConfig(
        min_fg_max_n=0.0, n_candidates=8, power_rim=True), kin=kin)
    assert [c.grasp.to_dict() for c in c_off] == [c.grasp.to_dict() for c in c_on]
