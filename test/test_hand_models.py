"""Tests of the hand's URDF (Pinocchio) and MJCF (MuJoCo) models and the ``hand`` CLI."""

import argparse
import dataclasses
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from tmd_torque.hand import description as hd
from tmd_torque.hand.cli import add_parser
from tmd_torque.hand.mjcf import hand_mjcf, hand_mjcf_parts
from tmd_torque.hand.urdf import hand_urdf


def _warnings(data):
    return {mujoco.mjtWarning(i).name: w.number for i, w in enumerate(data.warning) if w.number}


def _qadr(model, name):
    return model.jnt_qposadr[model.joint(name).id]


# --- URDF ------------------------------------------------------------------------------------
def test_urdf_loads_in_pinocchio():
    hand = hd.default_hand()
    text = hand_urdf(hand)
    root = ET.fromstring(text)
    revolute = [j for j in root.findall("joint") if j.get("type") == "revolute"]
    assert [j.get("name") for j in revolute] == list(hd.JOINT_NAMES)
    assert sum(j.find("mimic") is not None for j in revolute) == 4
    model = pin.buildModelFromXML(text)
    assert model.nq == 16 and model.nv == 16
    # the palm is fixed to the universe, so its inertia sits in model.inertias[0]
    masses = [model.inertias[i].mass for i in range(model.njoints)]
    assert sum(masses) == pytest.approx(hand.total_mass_kg)
    for i, name in enumerate(hd.JOINT_NAMES):
        jid = model.getJointId(name)
        iq = model.joints[jid].idx_q
        assert model.lowerPositionLimit[iq] == pytest.approx(hd.Q_MIN_FULL_RAD[i])
        assert model.upperPositionLimit[iq] == pytest.approx(hd.Q_MAX_FULL_RAD[i])
    for f in hand.fingers:
        assert model.existFrame(f.tip_name)
    gmodel = pin.buildGeomFromUrdfString(model, text, pin.COLLISION)
    assert gmodel.ngeoms == 1 + 4 * 3 * 3  # palm box + (cylinder + 2 spheres) x 3 links x 4


def test_urdf_bad_input():
    with pytest.raises(ValueError):
        hand_urdf("not a hand")


# --- MJCF ------------------------------------------------------------------------------------
@pytest.mark.parametrize("mocap_base", [True, False])
def test_mjcf_compiles_and_steps_under_noise_without_warnings(mocap_base):
    model = mujoco.MjModel.from_xml_string(hand_mjcf(mocap_base=mocap_base))
    data = mujoco.MjData(model)
    assert model.nq == 16 and model.nu == 12 and model.neq == 4
    assert bool(model.body_mocapid[model.body("palm").id] >= 0) == mocap_base
    rng = np.random.default_rng(1)
    lo, hi = model.actuator_ctrlrange.T
    ctrl = 0.5 * (lo + hi)
    n_steps = int(round(1.0 / model.opt.timestep))
    coupling_err = 0.0
    q16 = hd.actuated_to_full(ctrl)
    for k, name in enumerate(hd.JOINT_NAMES):  # start at the set point (no saturated transient)
        data.qpos[_qadr(model, name)] = q16[k]
    for i in range(n_steps):
        # random walk of the set points, ~0.2 rad rms after 1 s, over the whole range
        ctrl = np.clip(ctrl + 0.007 * rng.standard_normal(model.nu), lo, hi)
        data.ctrl[:] = ctrl
        if mocap_base:  # wiggle the mocap palm as well
            data.mocap_pos[0] = 0.01 * np.sin(2 * np.pi * i * model.opt.timestep) * np.ones(3)
        mujoco.mj_step(model, data)
        for f in hd.FINGER_NAMES:
            err = data.qpos[_qadr(model, f"{f}_j3")] - data.qpos[_qadr(model, f"{f}_j2")]
            coupling_err = max(coupling_err, abs(err))
    assert _warnings(data) == {}
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    # the soft equality (4 ms) lets j3 lag j2 by some 10 mrad on finger-finger impacts ...
    assert coupling_err < 0.03
    for _ in range(100):  # ... and holds to 2 mrad once the set points rest (0.2 s)
        mujoco.mj_step(model, data)
    assert _warnings(data) == {}
    for f in hd.FINGER_NAMES:
        err = data.qpos[_qadr(model, f"{f}_j3")] - data.qpos[_qadr(model, f"{f}_j2")]
        assert abs(err) < 2e-3


def test_mjcf_names_ranges_and_classes():
    hand = hd.default_hand()
    model = mujoco.MjModel.from_xml_string(hand_mjcf(mocap_base=False, kp=4.0, kd=0.25))
    assert [model.actuator(i).name for i in range(model.nu)] == list(hd.ACTUATED_JOINT_NAMES)
    for a, name in enumerate(hd.ACTUATED_JOINT_NAMES):
        assert model.joint(model.actuator_trnid[a, 0]).name == name
        np.testing.assert_allclose(model.actuator_ctrlrange[a], [hd.Q_MIN_RAD[a], hd.Q_MAX_RAD[a]])
        np.testing.assert_allclose(
            model.actuator_forcerange[a], [hd.TAU_MIN_NM[a], hd.TAU_MAX_NM[a]]
        )
        j = model.joint(name).id
        np.testing.assert_allclose(model.jnt_range[j], [hd.Q_MIN_RAD[a], hd.Q_MAX_RAD[a]])
    for i, name in enumerate(hd.JOINT_NAMES):
        np.testing.assert_allclose(
            model.jnt_range[model.joint(name).id], [hd.Q_MIN_FULL_RAD[i], hd.Q_MAX_FULL_RAD[i]]
        )
    for f in hand.fingers:
        model.site(f.tip_name)
        for lk in f.links:
            model.body(lk.name)
        tip = model.geom(f"{f.name}_l3_col")
        assert tip.friction[0] == pytest.approx(0.9)
        assert model.geom(f"{f.name}_l1_col").friction[0] == pytest.approx(0.09)
        assert model.geom(f"{f.name}_l1_vis").contype[0] == 0
        assert model.geom(f"{f.name}_l1_vis").conaffinity[0] == 0
    assert model.geom("palm_col").friction[0] == pytest.approx(0.09)
    mass = model.body_subtreemass[model.body("palm").id]
    assert mass == pytest.approx(hand.total_mass_kg)
    # no self-contacts at the zero and at an opened configuration
    data = mujoco.MjData(model)
    for q12 in (np.zeros(12), np.tile([0.0, -0.3, -0.15], 4)):
        q16 = hd.actuated_to_full(q12)
        for i, name in enumerate(hd.JOINT_NAMES):
            data.qpos[_qadr(model, name)] = q16[i]
        mujoco.mj_forward(model, data)
        assert data.ncon == 0


def test_mjcf_actuator_is_the_joint_impedance_law():
    """actuator force = clip(kp (q_d - q) - kd qdot, tau limits) (Eq. 8)."""
    kp, kd = 5.0, 0.3
    model = mujoco.MjModel.from_xml_string(hand_mjcf(mocap_base=False, kp=kp, kd=kd))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    for _ in range(5):
        q12 = rng.uniform(hd.Q_MIN_RAD, hd.Q_MAX_RAD)
        qd12 = rng.normal(scale=0.5, size=12)
        ctrl = rng.uniform(hd.Q_MIN_RAD, hd.Q_MAX_RAD)
        q16, v16 = hd.actuated_to_full(q12), hd.actuated_to_full(qd12)
        for i, name in enumerate(hd.JOINT_NAMES):
            data.qpos[_qadr(model, name)] = q16[i]
            data.qvel[model.jnt_dofadr[model.joint(name).id]] = v16[i]
        data.ctrl[:] = ctrl
        mujoco.mj_forward(model, data)
        expected = np.clip(kp * (ctrl - q12) - kd * qd12, hd.TAU_MIN_NM, hd.TAU_MAX_NM)
        np.testing.assert_allclose(data.actuator_force, expected, atol=1e-9)


def test_coupled_actuator_carries_the_pair_torque():
    """Static: with external torques e2, e3 on j2, j3 the actuator balances e2 + e3."""
    hand = dataclasses.replace(hd.default_hand(), joint_friction_nm=0.0)
    model = mujoco.MjModel.from_xml_string(hand_mjcf(hand, mocap_base=False))
    model.opt.gravity[:] = 0.0
    data = mujoco.MjData(model)
    e2, e3 = -0.12, -0.2  # opening torques (N m) on f2_j2, f2_j3
    ctrl = np.zeros(12)
    ctrl[hd.ACTUATED_JOINT_NAMES.index("f2_j1")] = 0.3  # a free, contact-free pose
    ctrl[hd.ACTUATED_JOINT_NAMES.index("f2_j2")] = 0.6
    data.ctrl[:] = ctrl
    for i, name in enumerate(hd.JOINT_NAMES):
        data.qpos[_qadr(model, name)] = hd.actuated_to_full(ctrl)[i]
    dof = {n: model.jnt_dofadr[model.joint(n).id] for n in hd.JOINT_NAMES}
    data.qfrc_applied[dof["f2_j2"]] = e2
    data.qfrc_applied[dof["f2_j3"]] = e3
    for _ in range(1500):
        mujoco.mj_step(model, data)
    a = hd.ACTUATED_JOINT_NAMES.index("f2_j2")
    assert data.ncon == 0
    assert np.abs(data.qvel).max() < 1e-4
    assert data.actuator_force[a] == pytest.approx(-(e2 + e3), abs=2e-3)
    q2, q3 = data.qpos[_qadr(model, "f2_j2")], data.qpos[_qadr(model, "f2_j3")]
    assert q3 == pytest.approx(q2, abs=1e-3)
    assert data.ctrl[a] - q2 == pytest.approx(-(e2 + e3) / 5.0, abs=1e-3)  # kp = 5


def test_mjcf_parts_compose_into_a_scene():
    parts = hand_mjcf_parts(mocap_base=True)
    assert {"default", "asset", "worldbody", "equality", "actuator", "contact", "sensor"} <= set(
        parts
    )
    xml = f"""<mujoco model="scene">
{parts["compiler"]}
{parts["option"]}
<default>{parts["default"]}</default>
<asset>{parts["asset"]}</asset>
<worldbody>
  <geom name="table" type="box" size="0.3 0.3 0.02" pos="0 0 -0.02"/>
  <body name="obj" pos="0.0 0.0 0.05"><freejoint/>
    <geom type="box" size="0.03 0.03 0.05" mass="0.2"/></body>
  {parts["worldbody"]}
</worldbody>
<contact>{parts["contact"]}</contact>
<equality>{parts["equality"]}</equality>
<actuator>{parts["actuator"]}</actuator>
<sensor>{parts["sensor"]}</sensor>
</mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    # hand above the object, palm's inner face down (rotate 180 deg about x)
    data.mocap_pos[0] = [0.0, 0.0, 0.33]
    data.mocap_quat[0] = [0.0, 1.0, 0.0, 0.0]
    data.ctrl[:] = np.tile([0.0, 0.5, 0.5], 4)
    rng = np.random.default_rng(3)
    for _ in range(250):
        data.ctrl[:] = np.clip(
            data.ctrl + 0.02 * rng.standard_normal(12), hd.Q_MIN_RAD, hd.Q_MAX_RAD
        )
        mujoco.mj_step(model, data)
    assert _warnings(data) == {}
    assert len(data.sensordata) == 16 + 16 + 12


@pytest.mark.parametrize("kw", [{"kp": 0.0}, {"kp": float("nan")}, {"kd": -1.0}])
def test_mjcf_bad_gains_raise(kw):
    with pytest.raises(ValueError):
        hand_mjcf_parts(**kw)


# --- CLI -------------------------------------------------------------------------------------
def _parser():
    p = argparse.ArgumentParser()
    add_parser(p.add_subparsers(dest="command", required=True))
    return p


@pytest.mark.parametrize("fmt", ["urdf", "mjcf"])
def test_cli_export(tmp_path, fmt):
    out = tmp_path / f"hand.{fmt}"
    args = _parser().parse_args(["hand", "export", "--format", fmt, "-o", str(out)])
    assert args.func(args) == 0
    text = out.read_text()
    if fmt == "urdf":
        assert pin.buildModelFromXML(text).nq == 16
    else:
        assert mujoco.MjModel.from_xml_string(text).nu == 12
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary file left


def test_cli_export_missing_folder(tmp_path):
    args = _parser().parse_args(
        ["hand", "export", "--format", "urdf", "-o", str(tmp_path / "nope" / "h.urdf")]
    )
    with pytest.raises(FileNotFoundError):
        args.func(args)


def test_hand_friction_wins_against_the_object():
    """priority=1: a fingertip contact uses 0.9, a link contact 0.09, whatever the object has."""
    parts = hand_mjcf_parts(mocap_base=False)
    hand = hd.default_hand()
    f = hand.fingers[1]
    # probe spheres (object friction 1.5) touching f2's fingertip and f2's proximal link at q=0
    R, p = hd.rpy_to_matrix(f.base_rpy_rad), np.asarray(f.base_xyz_m)
    p_tip = p + R @ np.array([0.075 + 0.040 + 0.040 + 0.014 + 0.004, 0.0, 0.0])
    p_l1 = p + R @ np.array([0.050, 0.0, 0.012 + 0.004])
    probes = "".join(
        f'<body name="probe{i}" pos="{" ".join(repr(float(v)) for v in pos)}"><freejoint/>'
        f'<geom type="sphere" size="0.005" friction="1.5 0.01 0.001" mass="0.01"/></body>'
        for i, pos in enumerate((p_tip, p_l1))
    )
    xml = f"""<mujoco>{parts["compiler"]}{parts["option"]}
<default>{parts["default"]}</default><asset>{parts["asset"]}</asset>
<worldbody>{parts["worldbody"]}{probes}</worldbody>
<contact>{parts["contact"]}</contact><equality>{parts["equality"]}</equality>
<actuator>{parts["actuator"]}</actuator></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    got = {}
    for c in data.contact[: data.ncon]:
        names = {model.geom(c.geom1).name, model.geom(c.geom2).name}
        got[tuple(sorted(n for n in names if n))] = (c.friction[0], c.dim)
    assert got[("f2_l3_col",)] == (pytest.approx(0.9), 4)
    assert got[("f2_l1_col",)] == (pytest.approx(0.09), 3)
