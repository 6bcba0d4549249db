"""Objects to grasp (paper Sec. IV-B, V-A): procedural, YCB and mesh-file objects.

``load_object(spec)`` builds an ``ObjectModel`` (mesh, mass properties, collision pieces) in the
object frame (bottom centre at the origin, z up); ``signed_distance`` and
``closest_point_and_normal`` query its surface; ``procedural_family`` draws random specs.
"""

from tmd_torque.objects.geometry import closest_point_and_normal, signed_distance
from tmd_torque.objects.loader import load_object, parse_spec, ycb_names
from tmd_torque.objects.model import DEFAULT_DENSITY_KG_M3, ObjectModel, Primitive
from tmd_torque.objects.procedural import procedural_family

__all__ = [
    "DEFAULT_DENSITY_KG_M3",
    "ObjectModel",
    "Primitive",
    "closest_point_and_normal",
    "load_object",
    "parse_spec",
    "procedural_family",
    "signed_distance",
    "ycb_names",
]
