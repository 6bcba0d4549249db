"""The simulated evaluation (``tmd_torque.sim.evaluate``) on Ray: one task per grasp.

The same engine as the dataset generator (``tmd_torque.data.generate``): ``ray.init()`` starts a
local instance with ``workers`` CPUs (workers at niceness 0, no dashboard), or ``address``
("auto", "ray://host:port") joins an existing cluster, shipping the package with
``runtime_env={"py_modules": [tmd_torque]}``. Only the driver writes files: every completed task
returns its grasp record, which the driver merges into results.json (atomic write) at once, so a
killed run loses only the grasps in flight and a rerun skips the done ones. A task that a dying
worker loses is retried by Ray (``max_retries``); an exception inside a task (a bug, not a
grasp the sources cannot handle: those are recorded) stops the run after the results so far
are written.

Per worker process the torque sources and the objects are built once and reused (the network's
session, the completed single-view SDFs of ``network-observed``). A grasp's results depend only
on (grasp, index, configuration), not on the worker or the order of completion.

Visiting order and ``n_grasps``: as the serial path, the grasps in ``round_robin`` order until
``n_grasps`` are evaluated; at most ``n_grasps - evaluated`` tasks are in flight, so the set of
evaluated grasps equals the serial path's.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path

log = logging.getLogger(__name__)

#: object store of a local instance (records and grasps are small)
OBJECT_STORE_BYTES = 256 * 1024 * 1024
_WORKER_SOURCES: dict = {}
_WORKER_OBJECTS: dict = {}
_MAX_CACHED_OBJECTS = 64


@contextlib.contextmanager
def ray_session(workers: int | None = None, address: str | None = None):
    """A Ray instance for the duration of the block (module docstring); an instance already
    initialised in this process is used as it is and left running."""
    import ray

    if ray.is_initialized():
        yield ray
        return
    from tmd_torque.data.engine import start_ray  # the one Ray start of the long jobs

    start_ray(workers, address, object_store_mb=OBJECT_STORE_BYTES // (1024 * 1024))
    try:
        yield ray
    finally:
        ray.shutdown()


def _n_slots(ray) -> int:
    return max(1, int(ray.cluster_resources().get("CPU", 1))) * 2


def map_tasks(fn: Callable, args_list: Iterable[tuple], on_result: Callable[[object], None], *,
              workers: int | None = None, address: str | None = None, progress: bool = False,
              desc: str = "tasks") -> None:
    """Run ``fn(*args)`` for every args tuple as Ray tasks (2 per CPU in flight), calling
    ``on_result(result)`` in the driver as each completes (any order)."""
    from tqdm import tqdm

    pending = list(args_list)
    with ray_session(workers, address) as ray:
        task = ray.remote(max_retries=3, num_cpus=1)(_quiet(fn))
        n_slots = _n_slots(ray)
        inflight: dict = {}
        with tqdm(total=len(pending), unit="task", desc=desc, disable=not progress,
                  dynamic_ncols=True) as bar:
            while pending or inflight:
                while pending and len(inflight) < n_slots:
                    args = pending.pop(0)
                    inflight[task.remote(*args)] = args
                ready, _ = ray.wait(list(inflight), num_returns=1)
                for ref in ready:
                    inflight.pop(ref)
                    on_result(ray.get(ref))
                    bar.update(1)


def _quiet(fn: Callable) -> Callable:
    def run(*args):
        logging.getLogger("tmd_torque").setLevel(logging.ERROR)
        return fn(*args)

    run.__name__ = run.__qualname__ = getattr(fn, "__name__", "task")
    return run


def _eval_task(grasp, index: int, cfg, methods: tuple[str, ...]) -> dict:
    """Body of one Ray task: ``evaluate_grasp`` with the worker's cached sources and objects."""
    from tmd_torque.objects import load_object
    from tmd_torque.sim.evaluate import evaluate_grasp
    from tmd_torque.torques import get_torque_source

    logging.getLogger("tmd_torque").setLevel(logging.ERROR)
    for m in methods:
        if m not in _WORKER_SOURCES:
            _WORKER_SOURCES[m] = get_torque_source(m)
    spec = grasp.object_spec
    if spec not in _WORKER_OBJECTS:
        if len(_WORKER_OBJECTS) >= _MAX_CACHED_OBJECTS:
            _WORKER_OBJECTS.pop(next(iter(_WORKER_OBJECTS)))
        _WORKER_OBJECTS[spec] = load_object(spec)
    rec = evaluate_grasp(grasp, _WORKER_OBJECTS[spec], index, cfg,
                         {m: _WORKER_SOURCES[m] for m in methods})
    return {"index": index, "record": rec, "pid": os.getpid()}


def evaluate_ray(grasps: list, path: Path, doc: dict, cfg, *, n_grasps: int,
                 max_wall_s: float | None, workers: int | None, address: str | None,
                 progress: bool) -> dict:
    """The Ray path of ``evaluate`` (which opened ``doc`` at ``path`` and checked the sources)."""
    from tqdm import tqdm

    from tmd_torque.sim import evaluate as ev

    methods = tuple(cfg.methods)
    todo = [i for i in ev.round_robin(grasps)
            if ev.missing_methods(doc["grasps"].get(str(i)), methods) is not None]
    t0 = time.monotonic()
    with ray_session(workers, address) as ray:
        n_cpus = int(ray.cluster_resources().get("CPU", 1))
        run = ev.start_run(doc, "ray", n_cpus, address)
        task = ray.remote(max_retries=3, num_cpus=1)(_eval_task)
        n_slots = _n_slots(ray)
        cfg_ref = ray.put(cfg)
        inflight: dict = {}
        pids: set = set()
        stop = False
        n_done = ev.n_evaluated(doc, methods)
        bar = tqdm(total=n_grasps, initial=min(n_done, n_grasps), unit="grasp", desc="evaluate",
                   disable=not progress, dynamic_ncols=True)
        try:
            while True:
                while (todo and not stop and len(inflight) < n_slots
                       and n_done + len(inflight) < n_grasps):
                    if max_wall_s is not None and time.monotonic() - t0 > max_wall_s:
                        log.info("evaluate: wall-time budget of %.0f s used, finishing the "
                                 "grasps under way (rerun to resume)", max_wall_s)
                        stop = True
                        break
                    i = todo.pop(0)
                    need = ev.missing_methods(doc["grasps"].get(str(i)), methods)
                    inflight[task.remote(grasps[i], i, cfg_ref, need)] = i
                if not inflight:
                    break
                ready, _ = ray.wait(list(inflight), num_returns=1)
                for ref in ready:
                    i = inflight.pop(ref)
                    try:
                        res = ray.get(ref)
                    except Exception as exc:  # a task's exception: write what we have, stop
                        ev.finish_run(doc, path, run, t0)
                        raise RuntimeError(f"evaluate: grasp {i} failed in its Ray task: "
                                           f"{exc}") from exc
                    pids.add(res["pid"])
                    ev.record_result(doc, path, i, res["record"], run, t0)
                    n_done = ev.n_evaluated(doc, methods)
                    if not res["record"].get("skipped"):
                        bar.update(1)
        finally:
            bar.close()
        run["n_worker_processes"] = len(pids)
        ev.finish_run(doc, path, run, t0)
    log.info("evaluate (ray, %d CPUs): %d grasps evaluated, %d new records, %.0f s", n_cpus,
             ev.n_evaluated(doc, methods), run["n_new"], time.monotonic() - t0)
    return doc
