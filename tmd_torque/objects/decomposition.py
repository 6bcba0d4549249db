"""Convex decomposition of non-convex objects for collision (CoACD), cached on disk by mesh hash.

MuJoCo collides every mesh geom as its convex hull, so a mug collides as a filled drum and a
bowl as a dome unless its solid is split into convex pieces P_1..P_K with union ~ the solid.
Criterion for decomposing (``needs_decomposition``): the solidity

    s = V(mesh) / V(hull(mesh))

below ``SOLIDITY_THRESHOLD`` = 0.95 (the hull adds more than ~5 % of the solid's volume). Above
it the object keeps its single convex hull (so every convex object collides exactly as before).

CoACD (Wei et al. 2022, "Approximate convex decomposition for 3D meshes with collision-aware
concavity and tree search") is run once per mesh with fixed parameters and seed (``COACD_PARAMS``:
concavity threshold 0.05 of the bounding-box diagonal, at most 16 pieces, no manifold remeshing
for watertight meshes, MCTS 10 nodes x 60 iterations, depth 2; 10-30 s per cavity object on
one core, under 1 s for unions of a few boxes). Its result is a function of the mesh and the
parameters; it is cached in ``cache_dir()`` (env ``TMD_COACD_CACHE``, default
``~/.cache/tmd_torque/coacd``) under sha256(vertices, faces, parameters) as an ``.npz``
written atomically, so concurrent workers at worst compute the same file twice.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import numpy as np
import trimesh

from tmd_torque.atomic import atomic_write

log = logging.getLogger(__name__)

#: Solidity V / V_hull below which an object collides as a convex decomposition.
SOLIDITY_THRESHOLD = 0.95
#: CoACD parameters (fixed: the cache key includes them).
COACD_PARAMS = {
    "threshold": 0.05,
    "max_convex_hull": 16,
    "resolution": 1000,
    "mcts_nodes": 10,
    "mcts_iterations": 60,
    "mcts_max_depth": 2,
    "seed": 0,
}
_CACHE_VERSION = 1


def cache_dir() -> Path:
    """Folder of cached decompositions (env ``TMD_COACD_CACHE``, else ~/.cache/tmd_torque/coacd)."""
    env = os.environ.get("TMD_COACD_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "tmd_torque" / "coacd"


def solidity(mesh: trimesh.Trimesh) -> float:
    """s = V(mesh) / V(convex hull) (1 for a convex solid)."""
    hv = float(mesh.convex_hull.volume)
    if not (np.isfinite(hv) and hv > 0.0):
        raise ValueError("mesh has no positive hull volume")
    return float(abs(mesh.volume) / hv)


def needs_decomposition(mesh: trimesh.Trimesh) -> bool:
    """True when the solidity is below ``SOLIDITY_THRESHOLD`` (module docstring)."""
    return solidity(mesh) < SOLIDITY_THRESHOLD


def mesh_key(mesh: trimesh.Trimesh, params: dict | None = None) -> str:
    """sha256 of the mesh's float64 vertices, int64 faces and the CoACD parameters."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(mesh.faces, dtype=np.int64).tobytes())
    h.update(json.dumps({"v": _CACHE_VERSION, **(params or COACD_PARAMS)},
                        sort_keys=True).encode())
    return h.hexdigest()


def _run_coacd(mesh: trimesh.Trimesh, params: dict) -> list[trimesh.Trimesh]:
    import coacd

    coacd.set_log_level("error")
    mode = "off" if mesh.is_watertight else "auto"
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices, dtype=np.float64),
                                       np.asarray(mesh.faces, dtype=np.int64)),
                            preprocess_mode=mode, **params)
    pieces = []
    for v, f in parts:
        piece = trimesh.Trimesh(vertices=np.asarray(v, dtype=float),
                                faces=np.asarray(f, dtype=np.int64)).convex_hull
        if len(piece.vertices) >= 4 and piece.volume > 1e-12:
            pieces.append(piece)
    if not pieces:
        raise ValueError("CoACD returned no convex piece with a positive volume")
    return pieces


def convex_decomposition(mesh: trimesh.Trimesh, params: dict | None = None,
                         use_cache: bool = True) -> list[trimesh.Trimesh]:
    """Convex pieces (object frame, m) whose union approximates the solid of ``mesh``.

    Each piece is the convex hull of one CoACD part, so MuJoCo collides it exactly as given.
    Read from the cache when present (``cache_dir()``), else computed and written atomically.
    """
    params = dict(COACD_PARAMS if params is None else params)
    key = mesh_key(mesh, params)
    path = cache_dir() / f"{key}.npz"
    if use_cache and path.is_file():
        try:
            with np.load(path) as z:
                n = int(z["n"])
                return [trimesh.Trimesh(vertices=z[f"v{k}"], faces=z[f"f{k}"], process=False)
                        for k in range(n)]
        except (OSError, KeyError, ValueError) as exc:
            log.warning("ignoring unreadable decomposition cache %s: %s", path, exc)
    pieces = _run_coacd(mesh, params)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {"n": np.asarray(len(pieces))}
        for k, p in enumerate(pieces):
            arrays[f"v{k}"] = np.asarray(p.vertices, dtype=np.float64)
            arrays[f"f{k}"] = np.asarray(p.faces, dtype=np.int64)

        def write(tmp: str) -> None:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)

        atomic_write(path, write, suffix=".npz")
    return pieces


__all__ = ["COACD_PARAMS", "SOLIDITY_THRESHOLD", "cache_dir", "convex_decomposition",
           "mesh_key", "needs_decomposition", "solidity"]
