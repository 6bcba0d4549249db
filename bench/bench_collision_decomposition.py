"""What colliding as a convex decomposition (CoACD) instead of one convex hull changes, on the
non-convex household families.

Per object (household sequence, the first ``--objects-per-family`` of each family), once with
the single hull (``;decompose=0``) and once with the decomposition (the default):

1. CoACD: wall time of one uncached run, pieces, solidity V / V_hull, volume of the pieces /
   V, and whether a second uncached run gives identical pieces.
2. Cavity probes: ``--probes`` points p inside the hull but at least r = 8 mm (a fingertip)
   outside the solid (mesh signed distance >= r); a free sphere of radius r at p in MuJoCo
   (``mj_forward``): the share of probes with a contact against the object geoms. Hull: every
   such probe is a phantom contact; the decomposition should have (almost) none.
3. Resting on the table: the object dropped from 2 mm onto a plane, 1 s simulated; final
   height of the object frame above the table (mm; 0 = resting on its lowest point) and its
   tilt (deg).
4. Grasps through the label path (sampler ``--candidates``, the protocol's closing, planned
   contacts of ``problem_from_grasp``, F_g^max): kept grasps, share skipped (F_g^max < 0.1 N),
   planned contacts per grasp, and the share of planned contacts lying more than 1 mm off the
   real surface (mesh signed distance > 1 mm: touching filled-in space).

    OMP_NUM_THREADS=1 python bench/bench_collision_decomposition.py [--families mug bowl ...]
        [--objects-per-family 1] [--candidates 96] [--out bench/data/collision_decomposition.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from tmd_torque.atomic import atomic_write_text
from tmd_torque.data.labels import LabelConfig, object_seed
from tmd_torque.grasps.contacts import grasp_contacts
from tmd_torque.grasps.problem import problem_from_grasp
from tmd_torque.grasps.sampler import SamplerConfig, sample_grasps
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import decomposition as dec
from tmd_torque.objects import load_object, signed_distance
from tmd_torque.objects.mjcf import object_mjcf_parts
from tmd_torque.optimizer.fg_max import fg_max
from tmd_torque.sim.protocol import GraspSimulation
from tmd_torque.sim.scene import build_scene
from tmd_torque.sim.settings import SimSettings

sys_path_bench = Path(__file__).resolve().parent
PROBE_R_M = 0.008


def _model(obj, extra_body: str = "", free: bool = True, z0: float = 0.0) -> mujoco.MjModel:
    parts = object_mjcf_parts(obj, "object", pos_m=(0, 0, z0), free=free)
    xml = f"""<mujoco><option timestep="0.002"/><asset>{parts['asset']}</asset>
<worldbody><geom name="table" type="plane" size="1 1 0.01"/>{parts['body']}{extra_body}
</worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def probes(obj, n: int, rng) -> np.ndarray:
    """Points inside the hull, >= r inside it and >= r outside the solid (module docstring)."""
    hull = obj.mesh.convex_hull
    pts = np.empty((0, 3))
    for _ in range(40):
        cand = trimesh_volume_sample(hull, 20 * n, rng)
        d = signed_distance(obj, cand, surface="mesh")
        dh = signed_distance(load_hull_cache(obj), cand)
        keep = cand[(d >= PROBE_R_M) & (dh <= -PROBE_R_M)]
        pts = np.vstack([pts, keep])
        if len(pts) >= n:
            break
    return pts[:n]


def trimesh_volume_sample(hull, n, rng) -> np.ndarray:
    lo, hi = hull.bounds
    p = rng.uniform(lo, hi, size=(n, 3))
    return p[hull.contains(p)]


_HULLS: dict = {}


def load_hull_cache(obj):
    if obj.spec not in _HULLS:
        _HULLS[obj.spec] = load_object(obj.spec.split(";decompose")[0] + ";decompose=0")
    return _HULLS[obj.spec]


def probe_contact_share(obj, pts) -> float:
    if not len(pts):
        return float("nan")
    hits = 0
    for p in pts:
        body = (f'<body name="probe" pos="{p[0]} {p[1]} {p[2]}"><freejoint/>'
                f'<geom name="probe" type="sphere" size="{PROBE_R_M}" mass="0.01"/></body>')
        m = _model(obj, body, free=False)
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        pid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "probe")
        hits += any((c.geom1 == pid or c.geom2 == pid) and c.dist < 0
                    for c in d.contact[: d.ncon])
    return hits / len(pts)


def rest(obj) -> dict:
    m = _model(obj, z0=0.002)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for _ in range(int(1.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
    q = d.qpos[3:7]  # w x y z
    tilt = np.degrees(Rotation.from_quat([q[1], q[2], q[3], q[0]]).magnitude())
    return {"z_mm": round(1e3 * float(d.qpos[2]), 3), "tilt_deg": round(float(tilt), 3)}


def grasps(obj, oid, args, kin) -> dict:
    cfg = LabelConfig(seed=0, n_candidates=args.candidates)
    oseed = object_seed(oid)
    gs = sample_grasps(obj, np.random.default_rng([0, oseed, 0]), cfg.n_candidates, kin=kin,
                       config=SamplerConfig(contact_threshold_m=cfg.contact_threshold_m))
    settings = SimSettings()
    scene = build_scene(obj, settings) if gs else None
    n_c, off, skipped, n_closed = [], 0, 0, 0
    for j, g in enumerate(gs[: args.grasps_per_object]):
        try:
            gc = GraspSimulation(g, obj, seed=j, settings=settings, scene=scene).close() \
                .grasp_closed()
            problem, g_dir = problem_from_grasp(gc, obj, kin, threshold_m=cfg.contact_threshold_m)
            fm = fg_max(problem, g_dir, np.random.default_rng([0, oseed, 1, j]),
                        rtol=cfg.fg_max_rtol, max_solves=cfg.fg_max_solves)
        except (ValueError, RuntimeError):
            continue
        n_closed += 1
        skipped += not float(fm.f_g_max_n) >= cfg.f_g_min_n
        c = grasp_contacts(gc, obj, kin, threshold_m=cfg.contact_threshold_m)
        n_c.append(len(c.point_indices))
        if len(c.point_indices):
            r = Rotation.from_quat(gc.quat_xyzw_object_hand).as_matrix()
            p_obj = c.p_contact_hand_m @ r.T + gc.p_object_hand_m
            off += int(np.sum(signed_distance(obj, p_obj, surface="mesh") > 1e-3))
    total = int(sum(n_c))
    return {"kept": len(gs), "closed": n_closed, "skipped": skipped,
            "contacts_per_grasp": float(np.mean(n_c)) if n_c else float("nan"),
            "contacts_off_surface_share": off / total if total else float("nan")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", nargs="*",
                    default=["mug", "bowl", "tumbler", "tool", "tshape", "blob"])
    ap.add_argument("--objects-per-family", type=int, default=1)
    ap.add_argument("--candidates", type=int, default=96)
    ap.add_argument("--grasps-per-object", type=int, default=6)
    ap.add_argument("--probes", type=int, default=30)
    ap.add_argument("--out", type=Path, default=Path("bench/data/collision_decomposition.json"))
    args = ap.parse_args(argv)
    import sys

    sys.path.insert(0, str(sys_path_bench))
    from bench_label_continuity import family_objects

    kin = HandKinematics()
    rows = []
    for fam in args.families:
        for e in family_objects(fam, args.objects_per_family):
            dec_obj = load_object(e.spec)
            hull_obj = load_hull_cache(dec_obj)
            t = time.perf_counter()
            a = dec.convex_decomposition(dec_obj.mesh, use_cache=False)
            t_coacd = time.perf_counter() - t
            b = dec.convex_decomposition(dec_obj.mesh, use_cache=False)
            same = len(a) == len(b) and all(
                np.array_equal(x.vertices, y.vertices) and np.array_equal(x.faces, y.faces)
                for x, y in zip(a, b, strict=True))
            pts = probes(dec_obj, args.probes, np.random.default_rng(0))
            row = {"family": fam, "object_id": e.object_id, "spec": e.spec,
                   "solidity": round(dec.solidity(dec_obj.mesh), 3),
                   "pieces": len(dec_obj.collision_meshes), "coacd_s": round(t_coacd, 2),
                   "deterministic": bool(same),
                   "pieces_volume_ratio": round(sum(p.volume for p in a) / dec_obj.volume_m3, 3),
                   "n_probes": len(pts)}
            for name, o in (("hull", hull_obj), ("coacd", dec_obj)):
                row[name] = {"probe_contact_share": probe_contact_share(o, pts), "rest": rest(o),
                             "grasps": grasps(o, e.object_id, args, kin)}
            rows.append(row)
            print(json.dumps(row), flush=True)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(args.out, json.dumps({"settings": vars(args) | {
                "out": str(args.out)}, "objects": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
