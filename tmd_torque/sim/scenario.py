"""A scenario of the simulated hand: the object, the grasp and the seed, read and checked
against ``tmd_torque.bounds``, and the simulation settings of a control rate and gains (what
``sim_bridge`` loads on start and on ``~/load_scenario``; testable without ROS)."""

from __future__ import annotations

import math

from tmd_torque import bounds
from tmd_torque.grasps.format import load_grasps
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
        bounds.check_file_size(grasp_file, bounds.GRASP_FILE_BYTES_MAX, "grasp file")
        grasps = load_grasps(grasp_file)
        if not 0 <= grasp_index < len(grasps):
            raise ValueError(f"grasp_index {grasp_index} out of range: {grasp_file} holds "
                             f"{len(grasps)} grasps")
        grasp = grasps[grasp_index]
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


def check_mesh_file(object_spec: str) -> None:
    """A mesh-file spec's file within the bounds (``bounds.check_mesh_file``: size, and the face
    count of a binary STL from its header), before it is parsed."""
    kind, arg, _ = parse_spec(object_spec)
    if kind == "mesh":
        bounds.check_mesh_file(arg)
