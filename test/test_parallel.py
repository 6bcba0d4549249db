"""tmd_torque.parallel: the executors' feed protocol, the task mapping and the executor choice
(the Ray executor runs in test_sim_evaluate's Ray test and in the dataset tests)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tmd_torque import parallel


def _square(x):
    return x * x


def test_serial_executor_asks_the_feed_until_it_has_nothing():
    asked, got = [], []
    todo = [3, 1, 2]

    def feed():
        asked.append(len(todo))
        return (todo.pop(0),) if todo else None

    with parallel.SerialExecutor() as ex:
        assert (ex.engine, ex.n_workers, ex.address) == ("serial", 1, None)
        ex.run(_square, feed, lambda args, res: got.append((args, res)))
    assert got == [((3,), 9), ((1,), 1), ((2,), 4)] and asked == [3, 2, 1, 0]


def test_map_tasks_keeps_the_order_serially_and_shows_the_postfix():
    got = []
    parallel.map_tasks(_square, [(k,) for k in range(5)], lambda r: got.append(r) or {"n": r})
    assert got == [0, 1, 4, 9, 16]
    with pytest.raises(ZeroDivisionError):  # serially a task's exception is raised as it is
        parallel.map_tasks(lambda x: 1 / x, [(1,), (0,)], got.append)


def test_executor_for_and_bad_workers():
    assert isinstance(parallel.executor_for(), parallel.SerialExecutor)
    ray_ex = parallel.executor_for(2)
    assert isinstance(ray_ex, parallel.RayExecutor) and ray_ex.workers == 2
    assert parallel.executor_for(address="auto").address == "auto"
    with pytest.raises(ValueError, match="workers must be >= 1"):
        parallel.RayExecutor(0)
    with pytest.raises(RuntimeError, match="outside its with block"):
        ray_ex.run(_square, lambda: None, lambda a, r: None)


def test_parallel_imports_nothing_else_of_the_package():
    tree = ast.parse(Path(parallel.__file__).read_text(encoding="utf-8"))
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module]
    # ``import tmd_torque`` only to ship the package to a cluster's workers
    assert [m for m in names if m.startswith("tmd_torque")] == ["tmd_torque"]
