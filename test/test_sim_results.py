"""tmd_torque.sim.results: the store's source identities, missing sources and merge."""

from __future__ import annotations

from tmd_torque.sim import results


def test_results_of_a_source_whose_weights_changed_are_recomputed():
    """A results file holds the network's results of the weights it was run with: reopened
    with other weights (another identity), those results are dropped (so the grasps get the
    source again) and the fixed sources' results are kept."""
    class Net:
        def __init__(self, ident):
            self.identity = ident

    def rec():
        return {"skipped": None, "methods": {"net": {"held_at_f_g": True},
                                             "optimizer": {"held_at_f_g": True}}}

    doc = {"grasps": {"0": rec(), "1": rec()}}
    # results without a recorded identity: unknown weights, recomputed
    assert results.refresh_changed_sources(doc, {"net": Net("a"), "optimizer": object()}) == ["net"]
    assert all("net" not in r["methods"] and "optimizer" in r["methods"]
               for r in doc["grasps"].values())
    assert doc["source_ids"] == {"net": "a", "optimizer": None}
    for r in doc["grasps"].values():
        r["methods"]["net"] = {"held_at_f_g": False}
    assert results.refresh_changed_sources(doc, {"net": Net("a"), "optimizer": object()}) == []
    assert results.missing_methods(doc["grasps"]["0"], ("net", "optimizer")) is None
    assert results.refresh_changed_sources(doc, {"net": Net("b")}) == ["net"]
    assert results.missing_methods(doc["grasps"]["1"], ("net", "optimizer")) == ("net",)
    assert doc["source_ids"]["net"] == "b"


def test_records_of_another_grasp_at_the_same_index_are_dropped(tmp_path):
    """A results folder resumed with a changed grasp set: the record of an index whose grasp
    changed is dropped (recomputed), the others are kept; the fingerprint is that of the
    grasp's JSON object, computed here independently."""
    import hashlib
    import json

    import numpy as np

    from tmd_torque.grasps.format import ACTUATED_JOINT_NAMES, Grasp, grasp_from_dict

    def grasp(x):
        d = {"object_spec": "box:0.05,0.05,0.1", "p_hand_object_m": [x, 0.0, 0.1],
             "quat_xyzw_object_hand": [0.0, 0.0, 0.0, 1.0],
             "joint_names": list(ACTUATED_JOINT_NAMES), "q_rad": [0.1] * 12,
             "approach_dir_object": [0.0, 0.0, -1.0], "group": 0, "score": 1.0,
             "score_kind": "test", "meta": {}}
        return grasp_from_dict(d)

    g0, g1, g1b = grasp(0.0), grasp(0.01), grasp(0.02)
    assert isinstance(g0, Grasp)
    text = json.dumps(g1.to_dict(), sort_keys=True)
    assert results.grasp_fingerprint(g1) == hashlib.sha256(text.encode()).hexdigest()[:16]
    assert results.grasp_fingerprint(g1) != results.grasp_fingerprint(g1b)
    assert np.isclose(g1b.p_object_hand_m[0], 0.02)

    store = results.ResultsStore.open(tmp_path, {"methods": ["optimizer"]})
    assert store.forget_changed_grasps({0: results.grasp_fingerprint(g0),
                                        1: results.grasp_fingerprint(g1)}) == []
    store.start_run("serial", 1, None)
    for i in (0, 1):
        store.record(i, {"skipped": None, "methods": {"optimizer": {"held_at_f_g": True}}})
    store.finish()
    again = results.ResultsStore.open(tmp_path, {"methods": ["optimizer"]})
    dropped = again.forget_changed_grasps({0: results.grasp_fingerprint(g0),
                                           1: results.grasp_fingerprint(g1b)})
    assert dropped == [1]
    assert again.missing(0, ("optimizer",)) is None
    assert again.missing(1, ("optimizer",)) == ("optimizer",)
    assert again.doc["grasp_ids"]["1"] == results.grasp_fingerprint(g1b)
