"""Grasp types of the sampler (tmd_torque/grasps/grasp_types.py): pre-shapes within the joint
limits, the pinch geometry and the aim rule against independent geometry, the choice rule,
determinism and kept pinch grasps on a thin rod."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from tmd_torque.grasps import grasp_types as gt
from tmd_torque.grasps.sampler import SamplerConfig, sample_candidates
from tmd_torque.hand.description import Q_MAX_RAD, Q_MIN_RAD
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import load_object

ROD = "rod:0.011,0.19"  # 22 mm thick: no power grasp fits, a pinch does


@pytest.fixture(scope="module")
def kin():
    return HandKinematics()


@pytest.fixture(scope="module")
def pk(kin):
    return gt.PinchKinematics(kin, kin.hand)


@pytest.mark.parametrize("gtype", gt.PINCH_TYPES)
def test_preshapes_and_closing_targets_within_joint_limits(gtype):
    rng = np.random.default_rng(1)
    for _ in range(200):
        q0 = gt.sample_preshape(rng, gtype)
        assert q0.shape == (12,)
        assert np.all(q0 >= Q_MIN_RAD) and np.all(q0 <= Q_MAX_RAD)
        qc = gt.closing_target(q0, 1.45, 1.7)
        for s_w in (0.0, 0.3, 0.95):
            q = gt.pinch_closing_target(q0, qc, gtype, s_w)
            assert np.all(q >= Q_MIN_RAD - 1e-12) and np.all(q <= Q_MAX_RAD + 1e-12)
            # abduction never moves; the closing fingers close fully, the idle ones stop (T7)
            np.testing.assert_array_equal(q[0::3], q0[0::3])
            for fi in gt.PINCH[gtype].closing:
                np.testing.assert_array_equal(q[3 * fi:3 * fi + 3], qc[3 * fi:3 * fi + 3])
            idle = [fi for fi in range(4) if fi not in gt.PINCH[gtype].closing]
            s_idle = min(1.0, s_w + gt.IDLE_STOP_S)
            for fi in idle:
                sl = slice(3 * fi, 3 * fi + 3)
                np.testing.assert_allclose(q[sl], q0[sl] + s_idle * (qc[sl] - q0[sl]))


@pytest.mark.parametrize("width", [0.01, 0.03, 0.06])
def test_precision_pinch_gap_and_point_from_the_fingertips(kin, pk, width):
    """At q(s_w) the fingertip spheres of the thumb and f1 are w apart (surface to surface) and
    the pinch point is their midpoint (equal radii), from the forward kinematics directly."""
    rng = np.random.default_rng(2)
    found = 0
    for _ in range(10):
        q0 = gt.sample_preshape(rng, gt.PRECISION)
        p = pk.pinch(gt.PRECISION, q0, gt.closing_target(q0, 1.45, 1.7), width, 0.01)
        if p is None:
            continue
        found += 1
        lp = kin.link_poses(p.q_contact_rad)
        t, o = lp["f4_tip"][1], lp["f1_tip"][1]
        r = kin.hand.finger("f4").fingertip_radius_m
        # linear interpolation of the gap on a 41-point grid of s: within 1 mm
        assert abs(np.linalg.norm(o - t) - 2 * r - width) < 1e-3
        np.testing.assert_allclose(p.p_pinch_hand_m, 0.5 * (t + o), atol=1e-3)
        np.testing.assert_allclose(p.u_hand, (o - t) / np.linalg.norm(o - t), atol=1e-9)
        assert 0.0 <= p.s_open <= p.s_contact <= 1.0
    assert found >= 5


def test_line_contacts_on_a_ball_match_the_closed_form():
    """Fingertip spheres (r) sliding along a line at distance h from a ball's centre (radius R)
    touch it where |centre distance| = R + r: x = sqrt((R + r)^2 - h^2) on both sides."""
    R, r = 0.02, 0.014
    ball = trimesh.creation.icosphere(subdivisions=6, radius=R)
    pts = gt.surface_points(ball, 0.002)
    d = np.array([1.0, 0.0, 0.0])
    for h in (0.0, 0.01, 0.02, 0.03):
        x_p, x_m = gt.line_contacts(pts, np.array([0.0, 0.0, h]), d, r)
        x = math.sqrt((R + r) ** 2 - h * h)
        assert abs(x_p - x) < 1e-3 and abs(x_m - x) < 1e-3
    assert gt.line_contacts(pts, np.array([0.0, 0.0, R + r + 0.001]), d, r) is None


def test_aim_on_a_flat_box_from_above_is_across_its_narrow_side():
    """A box lying flat (3 x 20 x 5 cm), approached from above, anchored away from its ends:
    the pinch axis is near the narrow x side (narrow directions preferred, exp(-dW / 5 mm),
    plus the jitter); the width is
    where fingertip spheres sliding along d touch the x faces (a sphere touches a plane whose
    normal makes the angle phi with d at r / cos phi before the crossing): with the chord
    0.03 / cos phi, w = 0.03 / cos phi + 2 r / cos phi - 2 r; the aim lies on the box's
    mid-line, between 0.5 and 1.2 fingertip radii below its top."""
    box = trimesh.creation.box([0.03, 0.2, 0.05])
    box.apply_translation([0.0, 0.0, 0.025])
    pts = gt.surface_points(box)
    a = np.array([0.0, 0.0, -1.0])
    rng = np.random.default_rng(3)
    r = 0.014
    checked = 0
    for _ in range(30):
        aim = gt.aim_point(pts, a, 0.11, r, rng)
        assert aim is not None
        assert abs(aim.d @ a) < 1e-12
        assert 0.05 - 1.2 * r - 1e-9 <= aim.p_aim_m[2] <= 0.05 - 0.5 * r + 1e-9
        if abs(aim.p_aim_m[1]) > 0.06:
            continue  # anchored near an end: a corner may be the narrowest run
        checked += 1
        cos_phi = abs(aim.d[0])
        assert cos_phi >= math.cos(math.radians(45.0))
        expected = 0.03 / cos_phi + 2 * r / cos_phi - 2 * r
        assert abs(aim.width_m - expected) < 2e-3
        assert abs(aim.p_aim_m[0]) < 2e-3
    assert checked >= 10


def test_pinch_pose_puts_the_axis_along_d_and_the_pinch_point_on_the_aim(pk):
    box = trimesh.creation.box([0.03, 0.2, 0.05])
    box.apply_translation([0.0, 0.0, 0.025])
    pts = gt.surface_points(box)
    a = np.array([0.1, -0.2, -0.97])
    a /= np.linalg.norm(a)
    rng = np.random.default_rng(4)
    q0 = gt.sample_preshape(rng, gt.PRECISION)
    placed = gt.place_pinch(pk, pts, a, gt.PRECISION, q0, gt.closing_target(q0, 1.45, 1.7),
                            0.01, False, 0.002, rng)
    assert isinstance(placed, gt.PinchPlacement)
    R, p = placed.R_object_hand, placed.p_object_hand_m
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0
    np.testing.assert_allclose(R @ placed.pinch.u_hand, placed.aim.d, atol=1e-9)
    np.testing.assert_allclose(p + R @ placed.pinch.p_pinch_hand_m, placed.aim.p_aim_m,
                               atol=1e-9)
    # the fingertips of the pinch stay above the table by a fingertip radius + clearance
    z = (p[None, :] + placed.pinch.tip_path_hand_m @ R.T)[:, 2]
    assert z.min() >= pk.r_tip + 0.002 - 1e-9


def test_choice_rule_and_assignment():
    pen = gt.type_weights([0.12, 0.009, 0.009])
    box = gt.type_weights([0.07, 0.14, 0.065])
    small = gt.type_weights([0.03, 0.028, 0.022])
    plate = gt.type_weights([0.16, 0.21, 0.006])
    for w in (pen, box, small, plate):
        assert set(w) == set(gt.GRASP_TYPES) and abs(sum(w.values()) - 1) < 1e-12
    assert pen[gt.POWER] == 0 and box[gt.POWER] > 0.5 and small[gt.TRIPOD] > 0
    assert plate[gt.LATERAL] > 0 and box[gt.LATERAL] == 0 and box[gt.TRIPOD] == 0
    types = gt.assign_types(np.random.default_rng(0), 10,
                            {"power": 0.5, "precision": 0.3, "tripod": 0.2})
    assert sorted(types) == sorted(["power"] * 5 + ["precision"] * 3 + ["tripod"] * 2)
    with pytest.raises(ValueError):
        gt.assign_types(np.random.default_rng(0), 4, {"grip": 1.0})
    with pytest.raises(ValueError):
        gt.type_weights([0.1, 0.0, 0.1])


def test_config_validates_grasp_types():
    for bad in ("all", ("power", "power"), ("pinch",), ()):
        with pytest.raises(ValueError):
            SamplerConfig(grasp_types=bad)
    assert SamplerConfig(grasp_types="auto").grasp_types == "auto"
    shares = SamplerConfig(grasp_types=("power", "tripod")).type_shares([0.1, 0.1, 0.1])
    assert shares == {"power": 0.5, "tripod": 0.5}


def test_thin_rod_gets_kept_pinch_grasps_deterministically(kin):
    obj = load_object(ROD)
    cfg = SamplerConfig(n_candidates=32, grasp_types="auto")
    a = sample_candidates(obj, np.random.default_rng(0), cfg, kin=kin)
    b = sample_candidates(obj, np.random.default_rng(0), cfg, kin=kin)
    assert len(a) >= 1
    assert [c.grasp.meta for c in a] == [c.grasp.meta for c in b]
    for ca, cb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ca.grasp.q_rad, cb.grasp.q_rad)
        np.testing.assert_array_equal(ca.grasp.p_object_hand_m, cb.grasp.p_object_hand_m)
    for c in a:
        assert c.grasp.meta["grasp_type"] in gt.PINCH_TYPES  # no power share for a 22 mm rod
        assert "f4" in c.grasp.meta["fingers_in_contact"]
        assert np.all(c.grasp.q_rad >= Q_MIN_RAD) and np.all(c.grasp.q_rad <= Q_MAX_RAD)


def test_power_only_candidates_carry_their_type(kin):
    obj = load_object("box:0.06,0.08,0.16")
    cands = sample_candidates(obj, np.random.default_rng(0), SamplerConfig(n_candidates=6),
                              kin=kin)
    assert cands and all(c.grasp.meta["grasp_type"] == gt.POWER for c in cands)
    assert all("psi_rad" in c.grasp.meta for c in cands)


def test_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(5)
    s = np.linspace(0.0, 1.0, 401)
    for _ in range(20):
        p0, p1, q0, q1 = rng.normal(size=(4, 3)) * 0.05
        if _ % 5 == 0:
            q1 = q0 + 0.5 * (p1 - p0)  # parallel segments
        a = p0 + s[:, None] * (p1 - p0)
        b = q0 + s[:, None] * (q1 - q0)
        brute = np.min(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2))
        d = gt.segment_distance(p0, p1, q0, q1)
        assert d <= brute + 1e-12 and brute - d < 3e-4
