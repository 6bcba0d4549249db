"""The Ray engine of the long jobs (dataset labels, SDF observations): one way to start it.

``start_ray(workers, address)``: ``address`` None starts a local instance with ``workers`` CPUs
(default: all cores), no dashboard, a bounded object store, and workers at normal priority (Ray
renices its workers to 15 by default, which on a shared 2-core machine starves the job itself);
"auto" or "ray://host:port" joins an existing cluster and ships the package to its workers
(``runtime_env={"py_modules": [tmd_torque]}``). Ray's local start gives up after a fixed 30 s
when the machine is overloaded; the start is retried ``attempts`` times.
"""

from __future__ import annotations

import logging
import os
import time

log = logging.getLogger(__name__)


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
