"""The engine of the long jobs (dataset labels, SDF observations, grasp sets, the evaluation).

One way to start Ray and one way to map tasks over it; this module imports nothing else of
the package, so every layer may use it.

Ray start (``start_ray`` / ``ray_session``): ``address`` None starts a local instance with
``workers`` CPUs (default: all cores), no dashboard, a bounded object store, and workers at
normal priority (Ray renices its workers to 15 by default, which on a shared 2-core machine
starves the job itself); "auto" or "ray://host:port" joins an existing cluster and ships the
package to its workers (``runtime_env={"py_modules": [tmd_torque]}``). Ray's local start gives
up after a fixed 30 s when the machine is overloaded; the start is retried ``attempts`` times.

Executors: ``SerialExecutor`` (in this process) and ``RayExecutor`` (one Ray task per call,
``RAY_SLOTS_PER_CPU`` per CPU in flight, a task whose worker dies retried ``MAX_RETRIES``
times) run ``fn(*args)`` for the argument tuples a ``feed`` hands out, and give each result to
``on_result`` in the driver as it completes (any order on Ray), so that only the driver writes
files. ``feed()`` is asked for the next tuple whenever a slot is free and answers None for
"nothing now"; the run ends when it answers None and nothing is in flight. An exception inside
a Ray task is raised in the driver as ``TaskError`` naming its arguments (serially: as it is).
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Callable, Iterable

log = logging.getLogger(__name__)

#: Ray tasks in flight per CPU of the cluster
RAY_SLOTS_PER_CPU = 2
#: retries of a task whose worker process died
MAX_RETRIES = 3


class TaskError(RuntimeError):
    """A task raised: ``args`` are its arguments, ``__cause__`` the exception."""

    def __init__(self, args: tuple, exc: BaseException):
        super().__init__(f"task failed: {type(exc).__name__}: {exc}")
        self.task_args = args


def start_ray(workers: int | None = None, address: str | None = None, *,
              object_store_mb: int = 256, attempts: int = 3):
    """Start (or join) Ray as the module docstring says; returns the ``ray`` module."""
    import ray

    if address:
        import tmd_torque

        ray.init(address=address, runtime_env={"py_modules": [tmd_torque]}, log_to_driver=False)
        return ray
    os.environ.setdefault("RAY_worker_niceness", "0")
    for k in range(attempts):
        try:
            ray.init(num_cpus=workers or os.cpu_count(), include_dashboard=False,
                     log_to_driver=False, object_store_memory=object_store_mb * 1024 * 1024,
                     logging_level=logging.WARNING)
            return ray
        except Exception as exc:  # Ray raises a bare Exception for a start that timed out
            if "timed out during startup" not in str(exc) or k == attempts - 1:
                raise
            log.warning("Ray did not start in time (%s); retrying", exc)
            ray.shutdown()
            time.sleep(2.0)
    return ray


@contextlib.contextmanager
def ray_session(workers: int | None = None, address: str | None = None, *,
                object_store_mb: int = 256):
    """A Ray instance for the duration of the block (``start_ray``); an instance already
    initialised in this process is used as it is and left running."""
    import ray

    if ray.is_initialized():
        yield ray
        return
    start_ray(workers, address, object_store_mb=object_store_mb)
    try:
        yield ray
    finally:
        ray.shutdown()


def quiet(fn: Callable) -> Callable:
    """``fn`` with the package's logging at ERROR (the body of a worker's task)."""
    def run(*args):
        logging.getLogger("tmd_torque").setLevel(logging.ERROR)
        return fn(*args)

    run.__name__ = run.__qualname__ = getattr(fn, "__name__", "task")
    return run


class SerialExecutor:
    """Every call in this process, one after the other (module docstring)."""

    engine = "serial"
    address = None

    def __enter__(self) -> SerialExecutor:
        return self

    def __exit__(self, *exc) -> None:
        return None

    @property
    def n_workers(self) -> int:
        return 1

    def run(self, fn: Callable, feed: Callable[[], tuple | None],
            on_result: Callable[[tuple, object], None]) -> None:
        while (args := feed()) is not None:
            on_result(args, fn(*args))


class RayExecutor:
    """One Ray task per call on a local instance with ``workers`` CPUs or the cluster at
    ``address`` (module docstring); started on entering the ``with`` block."""

    engine = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None, *,
                 object_store_mb: int = 256):
        if workers is not None and workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers, self.address, self.object_store_mb = workers, address, object_store_mb
        self._session = None
        self._ray = None

    def __enter__(self) -> RayExecutor:
        self._session = ray_session(self.workers, self.address,
                                    object_store_mb=self.object_store_mb)
        self._ray = self._session.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        session, self._session, self._ray = self._session, None, None
        session.__exit__(*exc)

    @property
    def n_workers(self) -> int:
        """CPUs of the Ray cluster."""
        return int(self._ray.cluster_resources().get("CPU", 1))

    def run(self, fn: Callable, feed: Callable[[], tuple | None],
            on_result: Callable[[tuple, object], None]) -> None:
        if self._ray is None:
            raise RuntimeError("RayExecutor.run outside its with block")
        ray = self._ray
        task = ray.remote(max_retries=MAX_RETRIES, num_cpus=1)(quiet(fn))
        n_slots = max(1, self.n_workers) * RAY_SLOTS_PER_CPU
        inflight: dict = {}
        while True:
            while len(inflight) < n_slots and (args := feed()) is not None:
                inflight[task.remote(*args)] = args
            if not inflight:
                return
            ready, _ = ray.wait(list(inflight), num_returns=1)
            for ref in ready:
                args = inflight.pop(ref)
                try:
                    res = ray.get(ref)
                except Exception as exc:  # a task's exception (or a worker lost for good)
                    raise TaskError(args, exc) from exc
                on_result(args, res)


def executor_for(workers: int | None = None, address: str | None = None, *,
                 object_store_mb: int = 256):
    """``RayExecutor(workers, address)`` if either is given, else ``SerialExecutor()``."""
    if workers is None and address is None:
        return SerialExecutor()
    return RayExecutor(workers, address, object_store_mb=object_store_mb)


def map_tasks(fn: Callable, args_list: Iterable[tuple], on_result: Callable[[object], None],
              *, executor=None, progress: bool = False, desc: str = "tasks",
              total: int | None = None, initial: int = 0, unit: str = "task") -> None:
    """Run ``fn(*args)`` for every args tuple on ``executor`` (default: serial; entered here if
    it is not yet), calling ``on_result(result)`` in the driver as each completes. A progress
    bar (tqdm) counts from ``initial`` to ``total`` (default: the number of tuples);
    ``on_result`` may return a dict, shown as the bar's postfix."""
    from tqdm import tqdm

    pending = list(args_list)
    pending.reverse()
    executor = executor or SerialExecutor()
    with tqdm(total=len(pending) + initial if total is None else total, initial=initial,
              unit=unit, desc=desc, disable=not progress, dynamic_ncols=True) as bar:
        def feed():
            return pending.pop() if pending else None

        def done(_args, res):
            post = on_result(res)
            bar.update(1)
            if isinstance(post, dict):
                bar.set_postfix(**post)

        ctx = contextlib.nullcontext(executor) if _entered(executor) else executor
        with ctx as ex:
            ex.run(fn, feed, done)


def _entered(executor) -> bool:
    return isinstance(executor, SerialExecutor) or getattr(executor, "_ray", None) is not None
