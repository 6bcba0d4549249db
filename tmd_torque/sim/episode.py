"""The outcome of a grasp-and-lift episode (paper Sec. V-C/V-D), from pose time series.

Given the object's and the hand's world poses over time and the moment t_0 the torques were
first applied:

    T_hand_object(t) = T_world_hand(t)^-1 T_world_object(t)
    translation_in_hand = |p(T_hand_object(t_end)) - p(T_hand_object(t_0))|            (mm)
    rotation_in_hand    = angle(R(t_0)^T R(t_end))                                      (deg)
    hand_rise, object_rise = z(t_end) - z(t_0) of the hand and of the object           (mm)
    lifted = hand_rise > 10 mm and object_rise > 0.8 hand_rise (the object came along)

The deviation is measured relative to the hand (the hand itself is lifted by the arm), the
paper's object movement (Sec. V-C) while the object is carried.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from tmd_torque.sim.protocol import rotation_angle_deg

#: the hand must have risen this much for an episode to count as a lift (mm)
MIN_HAND_RISE_MM = 10.0
#: fraction of the hand's rise the object must follow
MIN_FOLLOW_FRACTION = 0.8


@dataclass(frozen=True)
class EpisodeOutcome:
    lifted: bool
    hand_rise_mm: float
    object_rise_mm: float
    translation_in_hand_mm: float
    rotation_in_hand_deg: float

    def to_dict(self) -> dict:
        return {k: (round(v, 2) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def _at(t_s: np.ndarray, T: np.ndarray, t_query: float) -> np.ndarray:
    """The pose of the series at the last sample not after t_query (the first if none)."""
    i = int(np.searchsorted(t_s, t_query, side="right")) - 1
    return T[max(i, 0)]


def episode_outcome(t_obj_s, T_world_object, t_hand_s, T_world_hand, t0_s: float,
                    t_end_s: float | None = None) -> EpisodeOutcome:
    """The outcome (module docstring) between t0_s and t_end_s (default: the last sample).

    Times (s) must be sorted; transforms are (K, 4, 4)."""
    t_obj, T_obj = np.asarray(t_obj_s, dtype=float), np.asarray(T_world_object, dtype=float)
    t_hand, T_hand = np.asarray(t_hand_s, dtype=float), np.asarray(T_world_hand, dtype=float)
    for t, T, what in ((t_obj, T_obj, "object"), (t_hand, T_hand, "hand")):
        if len(t) == 0 or T.shape != (len(t), 4, 4):
            raise ValueError(f"{what} poses: need K >= 1 times and (K, 4, 4) transforms")
        if np.any(np.diff(t) < 0):
            raise ValueError(f"{what} pose times must be sorted")
    t_end = min(t_obj[-1], t_hand[-1]) if t_end_s is None else float(t_end_s)
    o0, o1 = _at(t_obj, T_obj, t0_s), _at(t_obj, T_obj, t_end)
    h0, h1 = _at(t_hand, T_hand, t0_s), _at(t_hand, T_hand, t_end)
    rel0, rel1 = np.linalg.inv(h0) @ o0, np.linalg.inv(h1) @ o1
    hand_rise = 1e3 * float(h1[2, 3] - h0[2, 3])
    obj_rise = 1e3 * float(o1[2, 3] - o0[2, 3])
    return EpisodeOutcome(
        lifted=bool(hand_rise > MIN_HAND_RISE_MM and obj_rise > MIN_FOLLOW_FRACTION * hand_rise),
        hand_rise_mm=hand_rise, object_rise_mm=obj_rise,
        translation_in_hand_mm=1e3 * float(np.linalg.norm(rel1[:3, 3] - rel0[:3, 3])),
        rotation_in_hand_deg=rotation_angle_deg(rel0[:3, :3], rel1[:3, :3]))
