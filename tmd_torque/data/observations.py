"""SDF observations of a labelled dataset (Sec. IV-A), regenerated from the label shards.

The labels are what is expensive; the observations are recomputed deterministically from the
object meshes and the closed grasps' poses, one shard per object::

    DIR/sdf/<object_id>.npz   exact    (G, 48, 48, 48) uint8  SDF of the mesh in each grasp's
                                                              hand frame
                              observed (G, 48, 48, 48) uint8  SDF of the voxelizer's completion
                                                              of one synthetic depth view
                              view_json                       camera, completion method, fallback
    DIR/sdf_manifest.json     sha256 of every SDF shard's grids (``--check`` compares)

Grids are built for the grasps that have labels; the others (F_g^max < 0.1 N, failed) stay
zero. Kinds (flag per sample): ``exact`` = ``sdf_for_object(mesh, T_hand_object)``;
``observed`` = the same for the completed shape of one depth view of the object resting
upright on the table, seeded by the object id (``perception.single_view.complete_object``).
Every grasp has both kinds.

Grid method (``sdf_method``, recorded in ``sdf_manifest.json``): ``exact`` (default, the grids
the shipped network was trained on) computes every grid with ``sdf_for_object``; ``fast``
builds one object-frame SDF per object (``perception.sdf_grid.ObjectSdf``) for the mesh and one
for the completed view, and resamples both per grasp (within ``ObjectSdf``'s stated tolerance
of ``exact``; docs/DATASET.md). A folder's grids are all of one method.

Quantisation: d in [-t, t] (t = truncation, 30 mm) -> round((d / t + 1) 127.5) in 0..255; the
error is at most half a step, t / 255 = 0.118 mm (``dequantise``; ``quantisation_error_mm``),
a fortieth of the 5 mm voxel.
"""

from __future__ import annotations

import hashlib
import json
import logging
import time
from pathlib import Path

import numpy as np

from tmd_torque import parallel
from tmd_torque.atomic import atomic_write, atomic_write_text
from tmd_torque.perception.single_view import complete_object

log = logging.getLogger(__name__)

SDF_MANIFEST = "sdf_manifest.json"


def quantise(sdf_m: np.ndarray, truncation_m: float) -> np.ndarray:
    """uint8 code of an SDF grid clipped to +-truncation (module docstring)."""
    x = np.clip(np.asarray(sdf_m, dtype=np.float64) / truncation_m, -1.0, 1.0)
    return np.round((x + 1.0) * 127.5).astype(np.uint8)


def dequantise(code: np.ndarray, truncation_m: float) -> np.ndarray:
    """float32 SDF (m) of a uint8 code."""
    return ((code.astype(np.float32) / 127.5) - 1.0) * np.float32(truncation_m)


def quantisation_error_mm(sdf_m: np.ndarray, truncation_m: float) -> float:
    """Largest |dequantise(quantise(d)) - clip(d)| (mm) over a grid."""
    d = np.clip(sdf_m, -truncation_m, truncation_m)
    return 1e3 * float(np.max(np.abs(dequantise(quantise(d, truncation_m), truncation_m) - d)))


SDF_METHODS = ("exact", "fast")


def object_observations(spec: str, object_id: str, p_object_hand_m: np.ndarray,
                        quat_xyzw_object_hand: np.ndarray, sdf_method: str = "exact") -> dict:
    """Both SDF kinds (uint8) for the G closed grasps of one object (module docstring)."""
    from scipy.spatial.transform import Rotation

    from tmd_torque.objects import load_object
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID, ObjectSdf, sdf_for_object

    if sdf_method not in SDF_METHODS:
        raise ValueError(f"sdf_method must be one of {SDF_METHODS}, got {sdf_method!r}")

    obj = load_object(spec)
    spec_grid = DEFAULT_GRID
    G = len(p_object_hand_m)
    exact = np.zeros((G, *spec_grid.shape), np.uint8)
    observed = np.zeros_like(exact)
    completed, info = (None, {"error": "no grasps"}) if G == 0 else (None, {})
    if G:
        try:
            completed, info = complete_object(obj.mesh, object_id)
        except ValueError as exc:  # too few visible points: the observed kind is absent
            info = {"error": str(exc)}
    has_obs = completed is not None
    if sdf_method == "fast" and G:
        fast_exact = ObjectSdf(obj.mesh, spec_grid)
        fast_obs = ObjectSdf(completed, spec_grid) if has_obs else None

        def grid_exact(T):
            return fast_exact.grid(T, spec_grid)

        def grid_obs(T):
            return fast_obs.grid(T, spec_grid)
    else:
        def grid_exact(T):
            return sdf_for_object(obj.mesh, T, spec_grid)

        def grid_obs(T):
            return sdf_for_object(completed, T, spec_grid)
    for j in range(G):
        if not np.all(np.isfinite(p_object_hand_m[j])):
            continue
        T_oh = np.eye(4)
        T_oh[:3, :3] = Rotation.from_quat(quat_xyzw_object_hand[j]).as_matrix()
        T_oh[:3, 3] = p_object_hand_m[j]
        T_ho = np.linalg.inv(T_oh)
        exact[j] = quantise(grid_exact(T_ho), spec_grid.truncation_m)
        if has_obs:
            observed[j] = quantise(grid_obs(T_ho), spec_grid.truncation_m)
    return {"exact": exact, "observed": observed, "has_observed": np.array(has_obs),
            "view_json": np.array(json.dumps(info)),
            "truncation_m": np.array(spec_grid.truncation_m)}


def grids_sha256(arrays: dict) -> str:
    h = hashlib.sha256()
    for k in ("exact", "observed"):
        h.update(np.ascontiguousarray(arrays[k]).tobytes())
    return h.hexdigest()


def _obs_task(spec: str, object_id: str, p, quat, sdf_method: str = "exact") -> dict:
    logging.getLogger("tmd_torque").setLevel(logging.ERROR)
    t0 = time.perf_counter()
    a = object_observations(spec, object_id, p, quat, sdf_method)
    from tmd_torque.data.generate import shard_bytes

    return {"object_id": object_id, "data": shard_bytes(a), "grids_sha256": grids_sha256(a),
            "wall_s": time.perf_counter() - t0}


def load_observations(path) -> dict:
    """The arrays of an SDF shard; ValueError naming the file if it is corrupt or incomplete."""
    from tmd_torque.data.generate import read_npz

    return read_npz(path, "SDF shard", ("exact", "observed", "has_observed"))


def build_observations(out_dir, *, workers: int | None = None, address: str | None = None,
                       check: bool = False, progress: bool = True,
                       sdf_method: str | None = None) -> dict:
    """Build the missing SDF shards of every done label shard (Ray, one task per object).

    With ``check``, every shard is rebuilt and its grid hash compared with the recorded one.
    ``sdf_method`` (module docstring): None keeps the folder's recorded method ("exact" for a
    new folder or one made before the method was recorded); another than the recorded one is
    refused (move ``sdf/`` and the SDF manifest away to rebuild with it)."""
    from tmd_torque.data.generate import load_shard, read_manifest

    out = Path(out_dir)
    doc = read_manifest(out)
    if doc is None:
        raise FileNotFoundError(f"{out}: no dataset manifest")
    (out / "sdf").mkdir(exist_ok=True)
    for tmp in (out / "sdf").glob(".*.tmp"):
        tmp.unlink()
    mp = out / SDF_MANIFEST
    sdf_doc = json.loads(mp.read_text()) if mp.is_file() else {"objects": {}}
    recorded = sdf_doc.get("sdf_method", "exact")
    if sdf_method is not None and sdf_method not in SDF_METHODS:
        raise ValueError(f"sdf_method must be one of {SDF_METHODS}, got {sdf_method!r}")
    if sdf_method is not None and sdf_doc["objects"] and sdf_method != recorded:
        raise ValueError(f"{mp}: its grids were built with sdf_method {recorded!r}, not "
                         f"{sdf_method!r}; move {out / 'sdf'} and {mp} away to rebuild")
    method = sdf_method or recorded
    sdf_doc["sdf_method"] = method
    todo = []
    for oid, rec in sorted(doc["objects"].items()):
        if rec["status"] != "done":
            continue
        shard = out / "sdf" / f"{oid}.npz"
        known = sdf_doc["objects"].get(oid)
        if not check and known and shard.is_file():
            continue
        a = load_shard(out / rec["shard"])
        # grids only for grasps with labels (the others have F_g^max < 0.1 N or failed)
        p = a["p_hand_object_m"].copy()
        p[~np.isin(np.arange(len(p)), a["label_grasp"])] = np.nan
        todo.append((rec["spec"], oid, p, a["quat_xyzw_object_hand"], method))
    mismatches: list[str] = []
    if todo:
        def on_result(res: dict) -> None:
            oid = res["object_id"]
            known = sdf_doc["objects"].get(oid)
            if check and known and known["grids_sha256"] != res["grids_sha256"]:
                mismatches.append(oid)
            atomic_write(out / "sdf" / f"{oid}.npz",
                         lambda tmp, d=res["data"]: Path(tmp).write_bytes(d))
            sdf_doc["objects"][oid] = {"grids_sha256": res["grids_sha256"],
                                       "wall_s": res["wall_s"]}
            atomic_write_text(mp, json.dumps(sdf_doc, indent=1, sort_keys=True))

        parallel.map_tasks(_obs_task, todo, on_result,
                           executor=parallel.RayExecutor(workers, address, object_store_mb=512),
                           progress=progress, desc="SDF", unit="obj")
    return {"built": len(todo), "objects": len(sdf_doc["objects"]), "sdf_method": method,
            "checked": check, "hash_mismatches": mismatches}
