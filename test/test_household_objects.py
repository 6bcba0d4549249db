"""Household object families, their convex decomposition and the family-held-out split.

Independent checks: closed-form volumes of the revolved / prismatic families, the original
object sequence and splits against hashes computed with the code before the household families
existed (commit 2b5f7a2), CoACD's determinism, and signed distances in a concave corner.
"""

from __future__ import annotations

import hashlib
import math

import mujoco
import numpy as np
import pytest

from tmd_torque import bounds
from tmd_torque.data import split as sp
from tmd_torque.objects import decomposition as dec
from tmd_torque.objects import load_object, signed_distance
from tmd_torque.objects.household import HOUSEHOLD_FAMILIES, build_household_mesh, draw_household
from tmd_torque.objects.procedural import FAMILIES

# sha256 of the original sequence (procedural_entry) and meshes, from commit 2b5f7a2
_KS = (list(range(0, 40)) + list(range(1_000_000, 1_000_010)) + list(range(2_000_000, 2_000_010))
       + [500_123, 2_345_678])
_GOLD_ENTRIES = "c9001fd7896c8cf7ffea2000d7e77c40da9669b5d664048a409ba0955fa80c19"
_GOLD_MESHES = "96217c51d1a6635556a8e0efe9efcc99823171a6aa44df066371d5922e921f67"
_GOLD_DATASET = "d538218d11175433bf49e859db7c26e176f596ba2daa42aaa58705ac301e5685"
_GOLD_YCB_MUG = "917a5f637fd3b4edb53c5f9bec3f54d6499c9c0696596ebba5c2ba9234f87410"


def _obj_hash(objs) -> str:
    hm = hashlib.sha256()
    for o in objs:
        for m in [o.mesh, *o.collision_meshes]:
            hm.update(np.ascontiguousarray(m.vertices, dtype=np.float64).tobytes())
            hm.update(np.ascontiguousarray(m.faces, dtype=np.int64).tobytes())
        hm.update(np.asarray([o.mass_kg, *o.com_object_m, *o.inertia_object.ravel()]).tobytes())
    return hm.hexdigest()


@pytest.fixture(autouse=True)
def _coacd_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TMD_COACD_CACHE", str(tmp_path / "coacd"))


def _params(body: str) -> list[float]:
    return [float(t) for t in body.split(":", 1)[1].split(",")]


def test_original_sequence_and_split_unchanged():
    h = hashlib.sha256()
    for k in _KS:
        h.update(repr(sp.procedural_entry(k).to_dict()).encode())
    assert h.hexdigest() == _GOLD_ENTRIES
    assert _obj_hash(load_object(sp.procedural_entry(k).spec) for k in _KS[:30]) == _GOLD_MESHES
    h = hashlib.sha256()
    for e in sp.dataset_objects(160, 3, include_ycb=True):
        h.update(repr(e.to_dict()).encode())
    assert h.hexdigest() == _GOLD_DATASET
    mug = load_object("ycb:025_mug")
    assert _obj_hash([mug]) == _GOLD_YCB_MUG and len(mug.collision_meshes) == 1
    assert set(FAMILIES).isdisjoint(HOUSEHOLD_FAMILIES)


@pytest.mark.parametrize("family", list(HOUSEHOLD_FAMILIES))
def test_family_draws_are_valid_and_deterministic(family):
    fams = list(HOUSEHOLD_FAMILIES)
    for i in range(3):
        b1, rho1 = draw_household(np.random.default_rng([11, fams.index(family), i]), family)
        b2, rho2 = draw_household(np.random.default_rng([11, fams.index(family), i]), family)
        assert (b1, rho1) == (b2, rho2)
        m1, _ = build_household_mesh(family, _params(b1))
        m2, _ = build_household_mesh(family, _params(b1))
        assert np.array_equal(m1.vertices, m2.vertices) and np.array_equal(m1.faces, m2.faces)
        assert m1.is_watertight and m1.volume > 0
        ext = m1.extents
        assert bounds.OBJECT_EXTENT_M.lo <= ext.min() and ext.max() <= bounds.OBJECT_EXTENT_M.hi
        np.testing.assert_allclose(m1.bounds[0, 2], 0.0, atol=1e-12)  # rests on z = 0
        mass = rho1 * m1.volume
        assert 0.002 <= mass <= 2.0, (b1, mass)  # F_g <= 20 N (paper)
        inertia = m1.moment_inertia
        assert np.linalg.eigvalsh(inertia).min() > 0


def test_closed_form_volumes():
    # tumbler: outer frustum minus the cavity frustum (above the base)
    rb, rt, h, w = 0.03, 0.04, 0.10, 0.004
    m, _ = build_household_mesh("tumbler", [rb, rt, h, w])

    def frustum(r0, r1, hh):
        return math.pi * hh / 3 * (r0 * r0 + r0 * r1 + r1 * r1)

    ri_b = rb - w + ((rt - w) - (rb - w)) * w / h
    v = frustum(rb, rt, h) - frustum(ri_b, rt - w, h - w)
    assert m.volume == pytest.approx(v, rel=5e-3)  # 64-gon vs circle
    # plate: superellipse area 4ab Gamma(1+1/n)^2 / Gamma(1+2/n) times the thickness
    a, b, t, n = 0.08, 0.05, 0.01, 4.0
    m, _ = build_household_mesh("plate", [a, b, t, n])
    area = 4 * a * b * math.gamma(1 + 1 / n) ** 2 / math.gamma(1 + 2 / n)
    assert m.volume == pytest.approx(area * t, rel=5e-3)
    # rod: pi r^2 L lying along x
    m, _ = build_household_mesh("rod", [0.008, 0.2])
    assert m.volume == pytest.approx(math.pi * 0.008**2 * 0.2, rel=5e-3)
    assert np.argmax(m.extents) == 0
    # tshape: two bars overlapping in a w x w x t square
    l1, l2, w, t = 0.15, 0.12, 0.03, 0.02
    for kind in (0.0, 1.0):
        m, _ = build_household_mesh("tshape", [l1, l2, w, t, kind])
        assert m.volume == pytest.approx((l1 * w + l2 * w - w * w) * t, rel=1e-6)
    # mug: a cavity open at the top (a point on the axis just below the rim is outside)
    r, h, w, hr, ht = 0.04, 0.1, 0.005, 0.03, 0.006
    m, _ = build_household_mesh("mug", [r, h, w, hr, ht])
    x_axis = m.bounds[0, 0] + r  # the cylinder's far side is the leftmost point
    assert not m.contains([[x_axis, 0.0, 0.09], [x_axis, 0.0, 0.03]]).any()  # cavity
    assert m.contains([[x_axis, 0.0, 0.5 * w], [x_axis + r - 0.5 * w, 0.0, 0.05]]).all()
    shell = math.pi * r * r * h - math.pi * (r - w) ** 2 * (h - w)
    torus = 2 * math.pi**2 * hr * ht * ht
    assert shell * 0.99 < m.volume < (shell + 0.5 * torus) * 1.01


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="expected 2"):
        build_household_mesh("rod", [0.01])
    with pytest.raises(ValueError, match="outside"):
        build_household_mesh("rod", [0.5, 0.2])
    with pytest.raises(ValueError, match="kind"):
        build_household_mesh("tshape", [0.1, 0.1, 0.02, 0.01, 2.0])
    with pytest.raises(ValueError, match="decompose"):
        load_object("rod:0.01,0.2;decompose=2")


def test_decomposition_deterministic_and_cached(tmp_path):
    m, _ = build_household_mesh("tshape", [0.15, 0.12, 0.03, 0.02, 0.0])
    assert dec.needs_decomposition(m)
    a = dec.convex_decomposition(m, use_cache=False)
    b = dec.convex_decomposition(m, use_cache=False)
    assert len(a) == len(b) >= 2
    for pa, pb in zip(a, b, strict=True):
        assert np.array_equal(pa.vertices, pb.vertices) and np.array_equal(pa.faces, pb.faces)
        assert pa.is_convex
    c = dec.convex_decomposition(m)  # computes and writes the cache
    path = dec.cache_dir() / f"{dec.mesh_key(m)}.npz"
    assert path.is_file()
    d = dec.convex_decomposition(m)  # reads it
    for pa, pc, pd in zip(a, c, d, strict=True):
        assert np.array_equal(pa.vertices, pc.vertices) and np.array_equal(pc.vertices, pd.vertices)
    # the pieces cover the solid and little else
    total = sum(p.volume for p in a)
    assert m.volume * 0.99 <= total <= 1.3 * m.volume


def test_loader_collides_as_decomposition_and_mujoco_compiles():
    from tmd_torque.sim.scene import scene_xml

    obj = load_object("tshape:0.15,0.12,0.03,0.02,0;density=800")
    assert obj.meta["collision"] == "coacd" and len(obj.collision_meshes) >= 2
    # a point in the T's concave corner: inside the hull, 20 mm from the solid (the bar along x
    # spans y in [-60, -30] mm after centring the bounding box, the stem x in [-15, 15] mm)
    corner = np.array([[0.04, -0.01, 0.01]])
    assert signed_distance(obj, corner, surface="mesh")[0] == pytest.approx(0.02, abs=1e-6)
    assert signed_distance(obj, corner)[0] > 0.015
    hull = load_object("tshape:0.15,0.12,0.03,0.02,0;density=800;decompose=0")
    assert len(hull.collision_meshes) == 1 and signed_distance(hull, corner)[0] < 0
    model = mujoco.MjModel.from_xml_string(scene_xml(obj))
    names = [model.geom(i).name for i in range(model.ngeom)]
    assert sum(n.startswith("object") for n in names) >= len(obj.collision_meshes)
    # convex household objects keep one hull; book is the exact box primitive
    assert len(load_object("rod:0.008,0.2").collision_meshes) == 1
    assert load_object("book:0.2,0.15,0.02").primitive.kind == "box"


def test_family_held_out_split():
    assert len(sp.HELD_OUT_FAMILIES) >= 3
    assert set(sp.HELD_OUT_FAMILIES) <= set(HOUSEHOLD_FAMILIES)
    nonconvex = {"rock", "tool", "bowl", "blob", "mug", "tumbler", "tshape"}
    assert set(sp.HELD_OUT_FAMILIES) & nonconvex
    entries = sp.dataset_objects(300, 0, include_ycb=False, sequence="hh")
    by_split = {s: [e for e in entries if e.split == s] for s in sp.ALL_SPLITS}
    assert by_split[sp.FAMILY_TEST], "no held-out family object among 300"
    for s in ("train", "val"):
        assert by_split[s] and not {e.family for e in by_split[s]} & set(sp.HELD_OUT_FAMILIES)
    assert {e.family for e in by_split[sp.FAMILY_TEST]} <= set(sp.HELD_OUT_FAMILIES)
    assert all(e.family in sp.HELD_OUT_FAMILIES for e in entries if e.split == sp.FAMILY_TEST)
    assert all(e.family not in sp.HELD_OUT_FAMILIES for e in sp.training_objects(entries))
    # ids round-trip and the test range stays test for the other families
    e = sp.household_entry(2_000_001)
    assert sp.entry_from_id(e.object_id) == e
    assert e.split in ("test", sp.FAMILY_TEST)
    # the old sequence has no family_test object
    assert all(x.split in sp.SPLITS for x in sp.dataset_objects(60, 1, include_ycb=False))
