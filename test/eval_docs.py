"""A synthetic results document of the evaluation (``tmd_torque.sim.results``) for the tests of
the report and the figures: 4 grasp records on 2 objects, sources s1, s2 (one error, one
break) and s3 (configured, no records). Tight holds (held, F'_g - F_g <= max(1 N, 0.25 F_g), not
held the whole interval): s1 on grasps 0 and 1 (2 of 3), s2 on grasp 2 (1 of 2)."""

from __future__ import annotations

from tmd_torque.sim.results import RESULTS_FORMAT


def _m(dev, broke, tr, rot, tau, held_all=False):
    return {"f_prime_minus_f_g_n": dev, "broke_at_f_g": broke, "translation_mm": tr,
            "rotation_deg": rot, "tau_nm": tau, "held_whole_interval": held_all}


def synthetic_doc():
    recs = {
        "0": {"object_spec": "ycb:a", "object_id": "ycb-a", "family": "ycb", "skipped": None,
              "f_g_n": 2.0,
              "methods": {"s1": _m(0.5, False, 1.0, 2.0, [1.0, -1.0]),
                          "s2": _m(-3.0, True, 9.0, 9.0, [2.0, 2.0])}},
        "1": {"object_spec": "ycb:a", "object_id": "ycb-a", "family": "ycb", "skipped": None,
              "f_g_n": 6.0,
              "methods": {"s1": _m(-2.0, False, 3.0, 4.0, [0.0, 2.0]),
                          "s2": {"error": "no torques hold"}}},
        "2": {"object_spec": "box:1", "object_id": "proc-7", "family": "box", "skipped": None,
              "f_g_n": 3.0,
              "methods": {"s1": _m(1.0, False, 5.0, 6.0, [3.0, 3.0], True),
                          "s2": _m(0.0, False, 7.0, 8.0, [4.0, 0.0])}},
        "3": {"object_spec": "box:1", "object_id": "proc-7", "family": "box",
              "skipped": "F_g^max < 0.1 N"},
    }
    return {"format": RESULTS_FORMAT, "config": {"methods": ["s1", "s2", "s3"],
                                                    "extra_n": 10.0}, "grasps": recs}
