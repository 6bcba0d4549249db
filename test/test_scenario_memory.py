"""Memory per scenario load is constant (tmd_torque.sim.scenario.reclaim_memory).

sim_bridge keeps one scenario (``make_scenario`` + ``BridgeSim.load``) and on each
``~/load_scenario`` replaces it, then calls ``reclaim_memory`` (``SimBridgeNode._switch_to``).
Checked here by loading the same scenario many times in this process, as the node does, and
reading what the operating system says (resident set size from /proc/self/statm) and what
tracemalloc traces, with a real mesh (the YCB mustard bottle of ``grasps/``): the built-in
box's 12-face mesh is too small for its cycles to show. Measured on the dev machine (24-30
loads): without the collection the resident size grew 1.7-2.8 MB per load (the dropped
scenario's trimesh arrays, held by reference cycles) and the traced memory ~3.7 MB per load;
with ``gc.collect`` but no ``malloc_trim`` 0.05-0.1 MB per load (heap fragmentation, at the
bound); with both ~0.001-0.008 MB per load and traced ~1 KB per load. The bounds are 6x-50x
(RSS) and 16x (traced) those residues and far below the fault.
"""

import gc
import os
import sys
import tracemalloc

import pytest

from tmd_torque.sim.bridge import BridgeSim
from tmd_torque.sim.scenario import make_scenario, reclaim_memory

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="reads /proc/self/statm and glibc's malloc_trim")

GRASP_FILE = os.path.join(os.path.dirname(__file__), "..", "grasps",
                          "ycb_006_mustard_bottle.json")
#: RSS growth allowed per load over the second half of the loads (MB)
RSS_MB_PER_LOAD_MAX = 0.05
#: tracemalloc's traced-memory growth allowed per load (bytes)
TRACED_BYTES_PER_LOAD_MAX = 16 * 1024


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


class _Node:
    """What sim_bridge holds: one scenario and its live simulation, replaced on each load."""

    def __init__(self):
        self.held = None

    def load(self, seed: int, reclaim: bool = True) -> None:
        scenario = make_scenario("", GRASP_FILE, 0, 0.0, seed)
        bridge = BridgeSim()
        bridge.load(scenario.grasp, scenario.obj, scenario.seed)
        self.held = (scenario, bridge)
        del scenario, bridge
        if reclaim:
            reclaim_memory()


def test_a_dropped_scenario_is_held_by_reference_cycles_until_collected():
    """The cause: a replaced scenario's meshes are in reference cycles, so without a
    collection they stay allocated (what made sim_bridge grow with each load)."""
    node = _Node()
    node.load(0)
    gc.collect()
    was_enabled = gc.isenabled()
    gc.disable()   # no automatic collection in between: what a rare oldest-generation run is
    try:
        node.load(1, reclaim=False)
        node.held = None
        n_collected, _ = reclaim_memory()
    finally:
        if was_enabled:
            gc.enable()
    assert n_collected > 20   # the trimesh objects of the dropped scenario(s)


def test_rss_per_scenario_load_is_constant():
    node = _Node()
    for k in range(6):   # warm-up: imports, caches, the heap's first growth
        node.load(k % 3)
    rss = []
    for k in range(24):
        node.load(k % 3)
        rss.append(_rss_mb())
    second = rss[len(rss) // 2:]
    # the loads cycle through 3 scenarios and RSS follows that cycle (about 1 MB up and down), so
    # the first and last windows of the second half each hold two whole cycles (6 readings) and
    # are compared by their peaks: a window that is not a whole number of cycles measures the
    # cycle's phase, not a growth; a leak raises every peak
    window = 6
    growth_mb = max(second[-window:]) - max(second[:window])
    per_load = growth_mb / (len(second) - window)
    assert per_load < RSS_MB_PER_LOAD_MAX, \
        f"RSS grows {per_load:.3f} MB per load (readings {[round(r, 2) for r in rss]})"


def test_traced_python_memory_per_scenario_load_does_not_grow():
    node = _Node()
    for k in range(4):
        node.load(k % 3)
    tracemalloc.start()
    try:
        node.load(0)
        base = tracemalloc.get_traced_memory()[0]
        n = 6
        for k in range(n):
            node.load((k + 1) % 3)
        grown = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    assert grown / n < TRACED_BYTES_PER_LOAD_MAX, f"traced memory grew {grown} B in {n} loads"
