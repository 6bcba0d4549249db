"""The dataset generator on a real multi-node Ray cluster, with a node lost in the middle.

A cluster of 3 nodes (1 CPU each) is built on this machine with Ray's own tooling
(``ray.cluster_utils.Cluster``: a head node and two worker nodes, each its own raylet and
object store, joined through the head's GCS); ``tmd-torque data generate --address <gcs>`` runs
on it as a separate driver process. Mid-run (after the first shard is written, while all three
nodes run a task) one worker node is killed (``remove_node(allow_graceful=False)``: its raylet
and workers die). Two ways the run is completed, both with Ray's and the generator's own
mechanisms only:

* the driver lives on: the task of the lost node is retried by Ray (``max_retries`` of
  ``tmd_torque.parallel``) on a node that is still up, and the command completes by itself;
* the driver dies too (kill -9 at the moment the node is lost, as when the machine that runs
  it goes): the same command, rerun against the remaining cluster, resumes from the shards on
  disk and completes.

Either way the labels equal, hash for hash, those of a single-node run of the same seed
(``--workers 1``, a local instance). Wall times of the runs are printed (``pytest -s``).
No DDS: nothing of ROS is started.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tmd_torque.data.generate import load_shard, read_manifest

pytestmark = pytest.mark.slow

#: objects per run: more than the 3 CPUs of the cluster, so a node is busy when it is lost
N_OBJECTS = 6


def _cli(ds: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "tmd_torque.cli", "data", "generate", "--out", str(ds),
            "--objects", str(N_OBJECTS), "--no-ycb", "--candidates", "12", *extra]


def _env() -> dict:
    return {**os.environ, "OMP_NUM_THREADS": "1", "RAY_worker_niceness": "0"}


def _labels_hash(ds: Path) -> str:
    """SHA-256 over every label field of every shard, in object order (independent of the
    shard bytes' compression), the summary without its CPU times (measured, not labels)."""
    doc = read_manifest(ds)
    h = hashlib.sha256()
    for oid, rec in sorted(doc["objects"].items()):
        assert rec["status"] == "done", (oid, rec.get("reason"))
        a = load_shard(ds / rec["shard"])
        summary = json.loads(str(a["summary_json"]))
        summary.pop("times")
        a["summary_json"] = np.array(json.dumps(summary, sort_keys=True))
        for k in sorted(a):
            v = np.asarray(a[k])
            h.update(oid.encode() + k.encode() + str(v.dtype).encode()
                     + np.ascontiguousarray(v).tobytes())
    return h.hexdigest()


def _n_done(ds: Path) -> int:
    if not (ds / "manifest.json").is_file():
        return 0
    doc = read_manifest(ds)
    return sum(r["status"] == "done" for r in doc["objects"].values())


def _complete(ds: Path) -> None:
    doc = read_manifest(ds)
    assert len(doc["objects"]) == N_OBJECTS
    assert all(r["status"] == "done" for r in doc["objects"].values())
    shards = sorted(p.name for p in (ds / "labels").iterdir())
    assert shards == sorted(f"{k}.npz" for k in doc["objects"])  # no temp file left


@pytest.fixture(scope="module")
def single_node(tmp_path_factory):
    """The reference: the same command on one local node with one worker."""
    ds = tmp_path_factory.mktemp("single") / "ds"
    t0 = time.monotonic()
    out = subprocess.run(_cli(ds, "--workers", "1"), env=_env(), capture_output=True,
                         text=True, timeout=900)
    wall = time.monotonic() - t0
    assert out.returncode == 0, out.stderr[-2000:]
    _complete(ds)
    print(f"\n[cluster test] 1 node, 1 CPU: {wall:.1f} s")
    return _labels_hash(ds)


@pytest.fixture
def cluster(monkeypatch):
    """A head node and two worker nodes of 1 CPU each on this machine."""
    from ray.cluster_utils import Cluster

    monkeypatch.setenv("RAY_worker_niceness", "0")  # the raylets start workers at nice 0
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    workers = [c.add_node(num_cpus=1) for _ in range(2)]
    c.wait_for_nodes()
    try:
        yield c, workers
    finally:
        c.shutdown()


def _start_driver(ds: Path, address: str) -> subprocess.Popen:
    return subprocess.Popen(_cli(ds, "--address", address), env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _wait_first_shard(ds: Path, proc: subprocess.Popen, timeout_s: float = 600) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if _n_done(ds) >= 1:
            return
        if proc.poll() is not None:
            pytest.fail(f"driver ended before the first shard: {proc.stderr.read()[-2000:]}")
        time.sleep(0.2)
    pytest.fail(f"no shard within {timeout_s} s")


def test_node_lost_mid_run_ray_retries_complete_it(single_node, cluster, tmp_path):
    c, workers = cluster
    ds = tmp_path / "three"
    t0 = time.monotonic()
    proc = _start_driver(ds, c.address)
    try:
        _wait_first_shard(ds, proc)
        n_at_loss = _n_done(ds)
        c.remove_node(workers[0], allow_graceful=False)  # its raylet and its workers die
        out, err = proc.communicate(timeout=900)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    wall = time.monotonic() - t0
    assert proc.returncode == 0, err[-2000:]
    assert n_at_loss < N_OBJECTS  # the node was lost in the middle of the run
    _complete(ds)
    print(f"\n[cluster test] 3 nodes x 1 CPU, one lost after {n_at_loss} objects: {wall:.1f} s")
    assert _labels_hash(ds) == single_node


def test_node_and_driver_lost_then_the_rerun_resumes(single_node, cluster, tmp_path):
    c, workers = cluster
    ds = tmp_path / "resumed"
    proc = _start_driver(ds, c.address)
    try:
        _wait_first_shard(ds, proc)
        c.remove_node(workers[1], allow_graceful=False)
        os.killpg(proc.pid, signal.SIGKILL)  # the driver goes with it: its tasks are lost
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    done_before = _n_done(ds)
    assert 1 <= done_before < N_OBJECTS
    out = subprocess.run(_cli(ds, "--address", c.address), env=_env(), capture_output=True,
                         text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    _complete(ds)
    assert _labels_hash(ds) == single_node
