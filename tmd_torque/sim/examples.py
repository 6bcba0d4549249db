"""A hand-made example grasp for tests, benchmarks and smoke runs of the protocol (Sec. V-A).

``box_pinch_grasp``: a box of 4 x 10 x 10 cm (x, y, z) grasped from above (hand z = -object z,
hand x = object x): the thumb f4 presses the +x face, the fingers f1-f3 the -x face, the
fingertip centres meeting about 25 cm out along the palm normal. The joint angles were read off
the hand's forward kinematics (``tmd_torque.hand.mjcf`` model): with q = (0, 0, 0.8) rad at
fingers 1-3 and (0, 0.4, 0) rad at the thumb the middle/ring tip centres lie near hand
(0, +-0.02, 0.25) m and the thumb tip centre near (0.066, 0, 0.25) m, i.e. 6.8 cm apart = the
4 cm box plus two 14 mm fingertip radii. ``offset_hand_m`` moves the box in the hand frame
(e.g. away from the hand, for a grasp that misses).

The thumb is at (0, 0.3, 0.1) rad (was (0, 0.4, 0)): closed in MuJoCo, the earlier thumb pose
touched the box between its fingertip's potential contact points (nearest point 0.77 mm off
the face while the capsule pressed 0.67 mm in), so under the 0.25 mm contact threshold
(``grasps.contacts``) the planner saw no thumb contact and no force closure; with this pose a
thumb point lies on the face: 7 planned contacts on all four fingers, F_g^max 8.3 N.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from tmd_torque.grasps.format import Grasp
from tmd_torque.objects.model import ObjectModel

BOX_SIZE_M = (0.04, 0.10, 0.10)
BOX_MASS_KG = 0.2
BOX_SPEC = f"box:{BOX_SIZE_M[0]},{BOX_SIZE_M[1]},{BOX_SIZE_M[2]};mass={BOX_MASS_KG}"
#: centre of the box in the hand frame at the grasp (m)
BOX_CENTRE_HAND_M = (0.032, 0.0, 0.248)
Q_FINGER_RAD = (0.0, 0.0, 0.8)
Q_THUMB_RAD = (0.0, 0.3, 0.1)


def box_pinch_grasp(obj: ObjectModel | None = None, offset_hand_m=(0.0, 0.0, 0.0)) -> Grasp:
    """The example grasp (module docstring) of ``obj`` (default: the box of ``BOX_SPEC``).

    ``obj`` only supplies the spec and the height: the pose assumes an object of the box's
    x, y extents whose centre is at half its height (object frame origin at the bottom)."""
    height = BOX_SIZE_M[2] if obj is None else float(obj.extents_m[2])
    spec = BOX_SPEC if obj is None else obj.spec
    off = np.asarray(offset_hand_m, dtype=float)
    if off.shape != (3,) or not np.all(np.isfinite(off)):
        raise ValueError(f"offset_hand_m must be 3 finite numbers, got {offset_hand_m!r}")
    R_oh = Rotation.from_euler("x", np.pi)  # noqa: N806 - hand z = -object z
    c_hand = np.asarray(BOX_CENTRE_HAND_M) + off
    p_oh = np.array([0.0, 0.0, 0.5 * height]) - R_oh.apply(c_hand)
    return Grasp(
        object_spec=spec,
        p_object_hand_m=p_oh,
        quat_xyzw_object_hand=R_oh.as_quat(),
        q_rad=np.array(Q_FINGER_RAD * 3 + Q_THUMB_RAD),
        approach_dir_object=R_oh.apply([0.0, 0.0, 1.0]),
        score_kind="hand-made",
        meta={"source": "tmd_torque.sim.examples.box_pinch_grasp"},
    )
