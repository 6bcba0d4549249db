"""Stopping a process the tests started together with every process below it (bringup and its
node processes), and waiting until they are all gone: no node of one test is still in the ROS
graph (publishing joint_states, serving) when the next test starts in the same domain.

bringup stops and reaps its nodes itself on SIGINT; after a kill -9 of bringup the nodes end by
their parent-death signal only a moment later, re-parented, and nobody waits for them. So the
tree is taken while bringup still runs and waited for after it is gone. A process is named by
its pid *and* its start time (/proc/PID/stat), so a pid reused by an unrelated process after
the node ended is never signalled."""

from __future__ import annotations

import os
import signal
import subprocess
import time

Proc = tuple[int, int]  # (pid, start time in clock ticks since boot)


def _stat(pid: int) -> list[str] | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return None


def ident(pid: int) -> Proc | None:
    fields = _stat(pid)
    return None if fields is None else (pid, int(fields[19]))


def alive(p: Proc) -> bool:
    """``p`` still runs (the same process: its start time unchanged; not a zombie)."""
    fields = _stat(p[0])
    return fields is not None and int(fields[19]) == p[1] and fields[0] not in ("Z", "X")


def descendants(pid: int) -> list[Proc]:
    """Every live process below ``pid`` (children, their children, ...)."""
    parent_of: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            fields = _stat(int(entry))
            if fields is not None:
                parent_of[int(entry)] = int(fields[1])
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent_of.items() if pp == p]
        out += kids
        todo += kids
    return [i for i in map(ident, out) if i is not None and alive(i)]


def wait_gone(procs, timeout_s: float = 30.0) -> list[Proc]:
    """Wait until none of ``procs`` runs; returns those still running after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(alive(p) for p in procs):
        time.sleep(0.05)
    return [p for p in procs if alive(p)]


def stop_tree(proc: subprocess.Popen, timeout_s: float = 30.0, known=()) -> list[Proc]:
    """Stop ``proc`` and every process below it: SIGINT to ``proc`` (bringup then stops its
    nodes itself), SIGKILL to whatever of the tree still runs ``timeout_s`` later; reap
    ``proc`` and wait until the others are gone. ``known``: processes of the tree seen earlier
    (``descendants``; they count even when re-parented by now). Returns those still running at
    the end (none expected)."""
    tree = set(known) | set(descendants(proc.pid))
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            tree |= set(descendants(proc.pid))
            proc.kill()
    proc.wait()
    for pid, _start in wait_gone(tree, timeout_s):
        if alive((pid, _start)):
            os.kill(pid, signal.SIGKILL)
    return wait_gone(tree, 10.0)
