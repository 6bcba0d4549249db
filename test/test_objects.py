"""Objects: spec parsing, frames, mass properties vs closed forms, YCB and mesh-file loading."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import trimesh
from scipy.special import beta

from tmd_torque.objects import (
    DEFAULT_DENSITY_KG_M3,
    load_object,
    parse_spec,
    procedural_family,
    ycb_names,
)
from tmd_torque.objects.mjcf import object_mjcf_parts

RHO = DEFAULT_DENSITY_KG_M3


# --- closed forms, written out here independently of tmd_torque.objects.model ------------------
def box_closed(a, b, c, rho):
    m = rho * a * b * c
    return m, np.diag([m * (b**2 + c**2), m * (a**2 + c**2), m * (a**2 + b**2)]) / 12


def cylinder_closed(r, h, rho):
    m = rho * math.pi * r**2 * h
    i_xx = m * (3 * r**2 + h**2) / 12
    return m, np.diag([i_xx, i_xx, m * r**2 / 2])


def sphere_closed(r, rho):
    m = rho * 4 / 3 * math.pi * r**3
    return m, np.eye(3) * 2 / 5 * m * r**2


def superquadric_volume(a, b, c, e1, e2):
    """Jaklic et al. (2000): V = 2 a b c e1 e2 B(e1/2 + 1, e1) B(e2/2, e2/2)."""
    return 2 * a * b * c * e1 * e2 * beta(e1 / 2 + 1, e1) * beta(e2 / 2, e2 / 2)


def test_box_mass_properties_closed_form():
    obj = load_object("box:0.06,0.10,0.18")
    m, inertia = box_closed(0.06, 0.10, 0.18, RHO)
    assert obj.mass_kg == pytest.approx(m, rel=1e-12)
    np.testing.assert_allclose(obj.inertia_object, inertia, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(obj.com_object_m, [0, 0, 0.09], atol=1e-15)
    # trimesh's divergence-theorem integration of the (exact) box mesh agrees
    props = obj.mesh.mass_properties
    np.testing.assert_allclose(props.inertia / props.density * RHO, inertia, rtol=1e-9, atol=1e-14)
    assert obj.mesh_status == "primitive" and obj.primitive.kind == "box"


def test_cylinder_and_sphere_mass_properties_closed_form():
    cyl = load_object("cylinder:0.03,0.12")
    m, inertia = cylinder_closed(0.03, 0.12, RHO)
    assert cyl.mass_kg == pytest.approx(m, rel=1e-12)
    np.testing.assert_allclose(cyl.inertia_object, inertia, rtol=1e-12)
    np.testing.assert_allclose(cyl.com_object_m, [0, 0, 0.06], atol=1e-15)
    # the 64-gon mesh is within its tessellation error (area ratio sin(2pi/n) n / (2 pi))
    props = cyl.mesh.mass_properties
    assert props.volume == pytest.approx(m / RHO, rel=2e-3)

    sph = load_object("sphere:0.04")
    m, inertia = sphere_closed(0.04, RHO)
    assert sph.mass_kg == pytest.approx(m, rel=1e-12)
    np.testing.assert_allclose(sph.inertia_object, inertia, rtol=1e-12)
    assert sph.mesh.volume == pytest.approx(m / RHO, rel=5e-3)


def test_given_mass_scales_inertia():
    obj = load_object("cylinder:0.03,0.12;mass=0.3")
    m, inertia = cylinder_closed(0.03, 0.12, RHO)
    assert obj.mass_kg == pytest.approx(0.3)
    np.testing.assert_allclose(obj.inertia_object, inertia * 0.3 / m, rtol=1e-12)
    assert obj.density_kg_m3 == pytest.approx(0.3 / (math.pi * 0.03**2 * 0.12))
    dens = load_object("box:0.05,0.05,0.05;density=1000")
    assert dens.mass_kg == pytest.approx(0.125)


@pytest.mark.parametrize(
    "spec, volume",
    [
        ("ellipsoid:0.03,0.04,0.06", 4 / 3 * math.pi * 0.03 * 0.04 * 0.06),
        ("superquadric:0.03,0.04,0.06,1.0,1.0", 4 / 3 * math.pi * 0.03 * 0.04 * 0.06),
        ("superquadric:0.03,0.04,0.06,0.5,0.7", superquadric_volume(0.03, 0.04, 0.06, 0.5, 0.7)),
        ("cup:0.03,0.04,0.1", math.pi * 0.1 / 3 * (0.03**2 + 0.03 * 0.04 + 0.04**2)),
    ],
)
def test_mesh_families_volume_closed_form(spec, volume):
    obj = load_object(spec)
    assert obj.mesh.is_watertight and obj.mesh_status == "watertight"
    # polygonal approximations: a few tenths of a percent (superquadric edges: 2 %)
    assert obj.volume_m3 == pytest.approx(volume, rel=0.02)
    assert obj.mass_kg == pytest.approx(RHO * obj.volume_m3)
    np.testing.assert_allclose(obj.com_object_m[:2], 0.0, atol=1e-4)
    # the inertia is symmetric positive definite and satisfies the triangle inequality
    ev = np.linalg.eigvalsh(obj.inertia_object)
    assert np.all(ev > 0) and ev[0] + ev[1] >= ev[2] * (1 - 1e-9)


def test_object_frame_bottom_centre():
    for spec in ["box:0.06,0.10,0.18", "bottle:0.035,0.12,0.015,0.03", "can:0.033,0.12",
                 "hull:7", "ycb:006_mustard_bottle", "ellipsoid:0.03,0.04,0.06"]:
        obj = load_object(spec)
        lo, hi = obj.bounds_object_m
        assert lo[2] == pytest.approx(0.0, abs=1e-9), spec
        np.testing.assert_allclose(lo[:2] + hi[:2], 0.0, atol=1e-9, err_msg=spec)
        for piece in obj.collision_meshes:
            assert piece.is_watertight and piece.is_convex, spec


def test_revolved_bottle_and_can_heights():
    bottle = load_object("bottle:0.035,0.12,0.015,0.03")
    np.testing.assert_allclose(bottle.extents_m, [0.07, 0.07, 0.12 + 0.02 + 0.03], atol=1e-6)
    can = load_object("can:0.033,0.12")
    np.testing.assert_allclose(can.extents_m, [0.066, 0.066, 0.12], atol=1e-6)
    # bevelled rims: less than the plain cylinder, more than the cylinder minus the bevel rings
    v_cyl = math.pi * 0.033**2 * 0.12
    assert 0.97 * v_cyl < can.volume_m3 < v_cyl


def test_hull_seed_deterministic_and_rng_draw():
    a, b = load_object("hull:11"), load_object("hull:11")
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)
    assert 0.06 - 1e-9 <= a.extents_m.max() <= 0.13 + 1e-9
    assert a.extents_m.min() >= 0.03 - 1e-9
    with pytest.raises(ValueError, match="rng"):
        load_object("hull")
    c = load_object("hull", rng=np.random.default_rng(3))
    d = load_object(c.spec)
    np.testing.assert_array_equal(c.mesh.vertices, d.mesh.vertices)


@pytest.mark.parametrize(
    "spec",
    [
        "", "   ", "box:", "box:0.1,0.2", "box:a,b,c", "box:0.1,0.2,nan", "box:1,1,1",
        "box:0.06,0.1,0.18;mass=-1", "box:0.06,0.1,0.18;mass=0", "sphere:0.04;mass=0.1;density=3",
        "sphere:0.04;mass=0.1;mass=0.2", "foo:1", "box:0.06,0.1,0.18;color=red",
        "box:0.06,0.1,0.18;mass", "bottle:0.03,0.1,0.04,0.02", "superquadric:0.03,0.04,0.05,3,1",
        "hull:1.5", "hull:-1", "sphere:0.04;scale=2", "ycb:", "can:0.2,0.03",
    ],
)
def test_bad_specs_raise_value_error(spec):
    with pytest.raises(ValueError):
        load_object(spec)


def test_missing_files_raise_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_object(str(tmp_path / "nope.stl"))
    with pytest.raises(FileNotFoundError):
        load_object("ycb:999_no_such_object")


def test_parse_spec_kinds():
    assert parse_spec("box:0.06,0.1,0.18;mass=0.3") == ("box", "0.06,0.1,0.18", {"mass": 0.3})
    assert parse_spec("ycb:025_mug")[:2] == ("ycb", "025_mug")
    assert parse_spec("some/dir/part.OBJ;scale=0.001") == (
        "mesh", "some/dir/part.OBJ", {"scale": 0.001})
    assert parse_spec("mesh:part.ply")[:2] == ("mesh", "part.ply")


def test_mesh_file_with_scale_and_repair(tmp_path):
    # a box in millimetres, one face (two triangles) removed: open, repaired by hole filling
    box_mm = trimesh.creation.box(extents=[60, 80, 100])
    box_mm.apply_translation([500, 0, 40])  # arbitrary placement: the loader normalises it
    path = tmp_path / "box_mm.stl"
    box_mm.export(path)
    obj = load_object(f"{path};scale=0.001")
    np.testing.assert_allclose(obj.extents_m, [0.06, 0.08, 0.10], atol=1e-9)
    assert obj.mass_kg == pytest.approx(RHO * 0.06 * 0.08 * 0.10, rel=1e-5)
    np.testing.assert_allclose(obj.com_object_m, [0, 0, 0.05], atol=1e-9)
    assert obj.mesh_status == "watertight"

    open_box = trimesh.Trimesh(box_mm.vertices * 0.001, box_mm.faces[:-2], process=True)
    p_open = tmp_path / "open_box.ply"
    open_box.export(p_open)
    rep = load_object(str(p_open))
    assert rep.mesh_status == "repaired"
    assert rep.volume_m3 == pytest.approx(0.06 * 0.08 * 0.10, rel=1e-5)  # float32 file

    tube = trimesh.creation.annulus(r_min=0.02, r_max=0.03, height=0.1, sections=32)
    keep = np.abs(tube.face_normals[:, 2]) < 0.5  # drop both annular caps: an open double wall
    p_tube = tmp_path / "tube.obj"
    trimesh.Trimesh(tube.vertices, tube.faces[keep]).export(p_tube)
    hull = load_object(str(p_tube))
    assert hull.mesh_status == "open-hull"
    assert hull.volume_m3 == pytest.approx(hull.collision_meshes[0].volume, rel=1e-9)

    with pytest.raises(ValueError, match="millimetres"):
        load_object(str(path))  # 0.5 m away and 100 mm tall without the scale: implausible


def test_ycb_objects_load_and_report_status():
    names = ycb_names()
    assert "006_mustard_bottle" in names and len(names) >= 70
    mustard = load_object("ycb:006_mustard_bottle")
    # the scan is closed but pinched at a few edges: every edge has an even face count
    assert mustard.mesh_status == "closed-nonmanifold"
    assert not mustard.mesh.is_watertight
    assert "CC BY 4.0" in mustard.licence
    assert mustard.mass_kg == pytest.approx(RHO * mustard.volume_m3)
    # the solid lies inside its convex hull and fills most of it
    hull_v = mustard.collision_meshes[0].volume
    assert 0.7 * hull_v < mustard.volume_m3 < hull_v
    np.testing.assert_allclose(mustard.extents_m, [0.097, 0.067, 0.191], atol=2e-3)
    cracker = load_object("ycb:003_cracker_box;mass=0.411")
    assert cracker.mesh_status == "watertight" and cracker.mass_kg == pytest.approx(0.411)


def test_procedural_family_deterministic_and_loadable():
    a = procedural_family(np.random.default_rng(5), 12)
    b = procedural_family(np.random.default_rng(5), 12)
    assert a == b and len(a) == 12
    assert procedural_family(np.random.default_rng(6), 12) != a
    for spec in a:
        obj = load_object(spec)
        assert 0.01 < obj.mass_kg < 2.0, spec
        assert obj.extents_m.max() <= 0.25, spec
    with pytest.raises(ValueError):
        procedural_family(np.random.default_rng(0), -1)
    with pytest.raises(ValueError):
        procedural_family(0, 3)


@pytest.mark.parametrize("spec", ["box:0.06,0.10,0.18", "cylinder:0.03,0.12", "sphere:0.04",
                                  "bottle:0.035,0.12,0.015,0.03"])
def test_object_mjcf_mass_matches_mujoco(spec):
    """MuJoCo's compiled body mass, com and inertia equal the ObjectModel's."""
    obj = load_object(spec)
    parts = object_mjcf_parts(obj, "obj", visual=True)
    xml = (f'<mujoco><asset>{parts["asset"]}</asset>'
           f'<worldbody>{parts["body"]}</worldbody></mujoco>')
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    b = m.body("obj")
    assert m.body_mass[b.id] == pytest.approx(obj.mass_kg, rel=1e-9)
    np.testing.assert_allclose(d.xipos[b.id], obj.com_object_m, atol=1e-9)
    R = d.ximat[b.id].reshape(3, 3)
    inertia_world = R @ np.diag(m.body_inertia[b.id]) @ R.T
    np.testing.assert_allclose(inertia_world, obj.inertia_object, rtol=1e-6, atol=1e-12)
