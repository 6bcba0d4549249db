"""A scenario of the simulated hand: the object, the grasp and the seed, read and checked
against ``tmd_torque.bounds``, and the simulation settings of a control rate and gains (what
``sim_bridge`` loads on start and on ``~/load_scenario``; testable without ROS)."""

from __future__ import annotations

import ctypes
import gc
import json
import math
import subprocess
import sys

from tmd_torque import bounds
from tmd_torque.grasps.format import grasp_from_dict, load_grasps
from tmd_torque.objects import load_object
from tmd_torque.objects.loader import parse_spec
from tmd_torque.sim.bridge import with_mass
from tmd_torque.sim.examples import box_pinch_grasp
from tmd_torque.sim.settings import SimSettings

#: the physics step never exceeds the hand model's 2 ms (``tmd_torque.sim.settings``)
MAX_TIMESTEP_S = 0.002


def sim_settings_for(control_rate_hz: float, k_p: float, k_d: float) -> SimSettings:
    """SimSettings with the control rate (timestep min(2 ms, 1 / rate); the period must be a
    whole number of steps) and the joint impedance gains (N m/rad, N m s/rad)."""
    return SimSettings(timestep_s=min(MAX_TIMESTEP_S, 1.0 / control_rate_hz),
                       control_hz=control_rate_hz, k_p_nm_per_rad=k_p, k_d_nms_per_rad=k_d)


class Scenario:
    """What a scenario is made of (kept so that ``~/reset`` reloads exactly the same)."""

    def __init__(self, grasp, obj, seed: int, grasp_file: str, grasp_index: int):
        self.grasp, self.obj, self.seed = grasp, obj, int(seed)
        self.grasp_file, self.grasp_index = grasp_file, int(grasp_index)

    def describe(self) -> dict:
        return {"object": self.obj.spec, "mass_kg": float(self.obj.mass_kg),
                "grasp_file": self.grasp_file or "<built-in box_pinch_grasp>",
                "grasp_index": self.grasp_index, "seed": self.seed}


def make_scenario(object_spec: str, grasp_file: str, grasp_index: int, object_mass_kg: float,
                  seed: int) -> Scenario:
    """Read grasp file + object. ``grasp_file`` empty: the built-in example grasp
    (``tmd_torque.sim.examples.box_pinch_grasp``, index must be 0); ``object_spec`` empty: the
    grasp's own object; ``object_mass_kg`` > 0 overrides the mass. Bounds
    (``tmd_torque.bounds``): the mass, the object's largest extent and its mesh face count,
    the sizes of the grasp file and of a mesh file (checked before they are read). Raises
    ValueError or FileNotFoundError."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    if not math.isfinite(object_mass_kg) or object_mass_kg < 0.0:
        raise ValueError(f"object_mass_kg must be finite and >= 0, got {object_mass_kg!r}")
    if object_mass_kg > 0.0:
        bounds.check_scalar(object_mass_kg, bounds.OBJECT_MASS_KG, "object_mass_kg")
    if object_spec:
        check_mesh_file(object_spec)
    if grasp_file:
        size = bounds.check_file_size(grasp_file, bounds.GRASP_FILE_BYTES_MAX, "grasp file")
        if size > GRASP_FILE_CHILD_BYTES:
            grasp = _load_grasp_in_child(grasp_file, grasp_index)
        else:
            grasp = _load_grasp(grasp_file, grasp_index)
        if not object_spec:
            check_mesh_file(grasp.object_spec)
        obj = load_object(object_spec or grasp.object_spec)
    else:
        if grasp_index != 0:
            raise ValueError("without a grasp_file only grasp_index 0 (the built-in grasp) exists")
        obj = load_object(object_spec) if object_spec else None
        grasp = box_pinch_grasp(obj)
        obj = obj if obj is not None else load_object(grasp.object_spec)
    if object_mass_kg > 0.0:
        obj = with_mass(obj, object_mass_kg)
    bounds.check_object(obj.mass_kg, obj.extents_m, len(obj.mesh.faces), f"object {obj.spec}")
    return Scenario(grasp, obj, seed, grasp_file, grasp_index)


#: grasp files larger than this are parsed in a child process (``_load_grasp_in_child``)
GRASP_FILE_CHILD_BYTES = 2 * 2**20
#: the child's time limit (s)
GRASP_CHILD_TIMEOUT_S = 120.0


def _load_grasp(grasp_file: str, grasp_index: int):
    """Grasp ``grasp_index`` of a grasp file (``load_grasps``); ValueError if out of range."""
    grasps = load_grasps(grasp_file)
    if not 0 <= grasp_index < len(grasps):
        raise ValueError(f"grasp_index {grasp_index} out of range: {grasp_file} holds "
                         f"{len(grasps)} grasps")
    return grasps[grasp_index]


_CHILD_CODE = """
import json, sys
from tmd_torque.sim.scenario import _load_grasp
try:
    grasp = _load_grasp(sys.argv[1], int(sys.argv[2]))
except (ValueError, FileNotFoundError, OSError, RecursionError) as err:
    print(json.dumps({"error": type(err).__name__, "message": str(err)}))
else:
    print(json.dumps({"grasp": grasp.to_dict()}))
"""


def _load_grasp_in_child(grasp_file: str, grasp_index: int):
    """``_load_grasp`` in a child Python process, which sends back only the one grasp (JSON).

    Why: the JSON parse of a big file is one C call that holds the GIL throughout (a 20 MB
    file: ``json.loads`` 3 s on a loaded machine), so in the loader thread it stopped the
    executor's stepping and joint_states for that long; the child's parse holds only its own
    GIL, and the one grasp that comes back parses in well under a millisecond. A plain child
    process (not multiprocessing's fork, unsafe with DDS threads, nor its spawn, which imports
    the parent's main module). Its ValueError / FileNotFoundError is raised here as it was."""
    try:
        done = subprocess.run([sys.executable, "-c", _CHILD_CODE, str(grasp_file),
                               str(int(grasp_index))], capture_output=True, text=True,
                              timeout=GRASP_CHILD_TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired as err:
        raise ValueError(f"grasp file {grasp_file}: not parsed within "
                         f"{GRASP_CHILD_TIMEOUT_S:.0f} s") from err
    try:
        answer = json.loads(done.stdout.strip().splitlines()[-1])
    except (IndexError, ValueError) as err:
        raise ValueError(f"grasp file {grasp_file}: the parsing process failed "
                         f"(exit {done.returncode}): {done.stderr.strip()[-300:]}") from err
    if "error" in answer:
        raise (FileNotFoundError if answer["error"] == "FileNotFoundError" else ValueError)(
            answer["message"])
    return grasp_from_dict(answer["grasp"], grasp_index)


def check_mesh_file(object_spec: str) -> None:
    """A mesh-file spec's file within the bounds (``bounds.check_mesh_file``: size, and the face
    count of a binary STL from its header), before it is parsed."""
    kind, arg, _ = parse_spec(object_spec)
    if kind == "mesh":
        bounds.check_mesh_file(arg)


def _libc_malloc_trim():
    """glibc's ``malloc_trim`` (None where the C library has none: musl, macOS)."""
    try:
        return ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):
        return None


_MALLOC_TRIM = _libc_malloc_trim()


def reclaim_memory() -> tuple[int, bool]:
    """Free what a dropped scenario leaves behind; returns (objects collected, trimmed).

    Why both steps. A scenario's meshes are ``trimesh.Trimesh`` objects, and each one is in
    reference cycles of its own making (its ``ray``, ``nearest``, ``permutate`` and ``visual``
    helpers point back at the mesh; the file loader's ``Scene`` holds the open file), so
    dropping a scenario frees its vertex, face and cache arrays (about 1.6 MB for a YCB
    mesh) only when the cyclic garbage collector's oldest generation next runs, which in a
    process with a large long-lived heap is rare: the memory grew with every load.
    ``gc.collect()`` frees them at once (its cost is proportional to the objects it tracks:
    ``gc.freeze()`` at process start keeps it to milliseconds). Then ``malloc_trim(0)``
    (glibc) hands the freed heap pages back to the system; without it the resident size
    still creeps up by the heap's fragmentation (~0.1 MB per load) though nothing leaks."""
    n = gc.collect()
    trimmed = bool(_MALLOC_TRIM(0)) if _MALLOC_TRIM is not None else False
    return n, trimmed
