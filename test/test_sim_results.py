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
