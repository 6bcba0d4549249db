"""The hand's transform tree from its URDF (what /tf carries) against Pinocchio's forward
kinematics of the same URDF, and the tree maths on hand-built joints."""

import math

import numpy as np
import pytest

from tmd_torque.hand import tf_tree
from tmd_torque.hand.description import ACTUATED_JOINT_NAMES, JOINT_NAMES, actuated_to_full
from tmd_torque.hand.urdf import hand_urdf

JOINTS = tf_tree.parse_urdf_joints(hand_urdf())


def _q12(rng):
    from tmd_torque.hand.description import default_hand

    hand = default_hand()
    return rng.uniform(hand.q_min_rad, hand.q_max_rad)


def test_the_hand_tree_is_the_description():
    assert tf_tree.root_link(JOINTS) == "palm"
    assert tf_tree.independent_joints(JOINTS) == tuple(
        n for n in JOINT_NAMES if not n.endswith("_j3"))
    assert set(ACTUATED_JOINT_NAMES) == set(tf_tree.independent_joints(JOINTS))
    fixed = [j.child for j, _, _ in tf_tree.fixed_transforms(JOINTS)]
    assert sorted(fixed) == [f"f{i}_tip" for i in range(1, 5)]


@pytest.mark.parametrize("seed", range(5))
def test_link_poses_match_pinocchio(seed):
    kin = pytest.importorskip("tmd_torque.hand.kinematics")
    rng = np.random.default_rng(seed)
    q12 = _q12(rng)
    # what a joint_states message carries: all 16 joints (the coupled ones equal)
    given = dict(zip(JOINT_NAMES, actuated_to_full(q12), strict=True))
    ours = tf_tree.link_poses(JOINTS, given)
    ref = kin.HandKinematics().link_poses(q12)
    assert set(ref) <= set(ours)
    for name, (R_ref, p_ref) in ref.items():
        R, p = ours[name]
        np.testing.assert_allclose(p, p_ref, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(R, R_ref, atol=1e-12, err_msg=name)


def test_mimic_joints_follow_their_source_not_the_message():
    given = {n: 0.2 for n in tf_tree.independent_joints(JOINTS)}
    q = tf_tree.joint_positions(JOINTS, {**given, "f1_j3": 1.0})
    assert q["f1_j3"] == pytest.approx(0.2)
    with pytest.raises(ValueError, match="missing"):
        tf_tree.joint_positions(JOINTS, {"f1_j0": 0.0})
    with pytest.raises(ValueError, match="finite"):
        tf_tree.joint_positions(JOINTS, {**given, "f2_j1": math.nan})


def test_joint_types_on_a_hand_built_urdf():
    urdf = """<robot name="r"><link name="a"/><link name="b"/><link name="c"/><link name="d"/>
      <joint name="rev" type="revolute"><parent link="a"/><child link="b"/>
        <origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/><axis xyz="0 0 2"/></joint>
      <joint name="pri" type="prismatic"><parent link="b"/><child link="c"/>
        <axis xyz="1 0 0"/></joint>
      <joint name="mim" type="revolute"><parent link="c"/><child link="d"/>
        <axis xyz="0 0 1"/><mimic joint="rev" multiplier="-2" offset="0.5"/></joint>
    </robot>"""
    joints = tf_tree.parse_urdf_joints(urdf)
    assert tf_tree.independent_joints(joints) == ("rev", "pri")
    poses = tf_tree.link_poses(joints, {"rev": math.pi / 2, "pri": 0.3})
    R_b, p_b = poses["b"]  # yaw 90 deg from the origin, 90 deg more about z: 180 deg
    np.testing.assert_allclose(p_b, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(R_b, np.diag([-1.0, -1.0, 1.0]), atol=1e-12)
    _, p_c = poses["c"]  # 0.3 m along b's x = -x of a
    np.testing.assert_allclose(p_c, [0.7, 0, 0], atol=1e-12)
    R_d, _ = poses["d"]  # mimic: -2 * pi/2 + 0.5 about z after 180 deg: total 0.5 rad
    np.testing.assert_allclose(R_d, tf_tree.axis_rotation(np.array([0, 0, 1.0]), 0.5),
                               atol=1e-12)
    with pytest.raises(ValueError, match="unsupported"):
        tf_tree.parse_urdf_joints(urdf.replace('type="prismatic"', 'type="floating"'))
    with pytest.raises(ValueError, match="unknown joint"):
        tf_tree.parse_urdf_joints(urdf.replace('mimic joint="rev"', 'mimic joint="nope"'))


def test_quaternion_of_a_rotation():
    R = tf_tree.axis_rotation(np.array([0.0, 0.0, 1.0]), math.pi / 2)
    np.testing.assert_allclose(tf_tree.quat_xyzw(R), [0, 0, math.sqrt(0.5), math.sqrt(0.5)],
                               atol=1e-12)
    assert tf_tree.quat_xyzw(tf_tree.axis_rotation(np.array([1.0, 0, 0]), 3.0))[3] >= 0.0
