"""bringup stops the whole suite on SIGINT and SIGTERM however it was started, and its nodes
never outlive it, not even kill -9 of bringup (issue 12). Real processes, real signals."""

import os
import signal
import subprocess
import threading
import time

import pytest

pytest.importorskip("rclpy")
pytestmark = [pytest.mark.ros, pytest.mark.slow]  # the suite's processes, real signals
from process_tree import descendants, stop_tree  # noqa: E402

from tmd_torque.ros.bringup import executable_path  # noqa: E402
from tmd_torque.ros.suite import SUITE  # noqa: E402

UP_TIMEOUT_S = 120.0  # the suite's start on two busy cores (imports, the closed grasp)
EXIT_TIMEOUT_S = 30.0


def _state(pid):
    """Process state letter from /proc (None: no such process)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return None


def _alive(pid):
    return _state(pid) not in (None, "Z", "X")


def _children(pid):
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (FileNotFoundError, ProcessLookupError, ValueError):
                continue
            if ppid == pid:
                out.append(int(entry))
    return out


class Bringup:
    def __init__(self, background_shell: bool):
        def preexec():
            if background_shell:  # what `bringup &` in a non-interactive shell gets
                signal.signal(signal.SIGINT, signal.SIG_IGN)

        self.proc = subprocess.Popen([executable_path("bringup")], stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, bufsize=1,
                                     preexec_fn=preexec)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        deadline = time.monotonic() + UP_TIMEOUT_S
        while time.monotonic() < deadline and not self.up() and self.proc.poll() is None:
            time.sleep(0.2)
        if not self.up():  # no test to clean up after this one: stop the suite here
            left = stop_tree(self.proc)
            raise AssertionError("suite did not come up:\n" + "".join(self.lines[-40:])
                                 + (f"\nstill running: {left}" if left else ""))
        self.nodes = _children(self.proc.pid)
        self.tree = descendants(self.proc.pid)  # (pid, start time): safe against pid reuse
        assert len(self.nodes) == len(SUITE), self.nodes

    def _read(self):
        for line in iter(self.proc.stdout.readline, ""):
            self.lines.append(line)

    def up(self):
        return any(line.startswith("bringup: suite up") for line in self.lines)

    def wait_nodes_gone(self):
        deadline = time.monotonic() + EXIT_TIMEOUT_S
        while time.monotonic() < deadline and any(_alive(p) for p in self.nodes):
            time.sleep(0.1)
        return [p for p in self.nodes if _alive(p)]

    def cleanup(self):
        """bringup and its nodes (taken while it ran) stopped and all gone."""
        left = stop_tree(self.proc, known=self.tree)
        assert not left, f"processes of bringup still running: {left}"


@pytest.mark.parametrize("sig, background", [(signal.SIGTERM, False), (signal.SIGINT, False),
                                             (signal.SIGINT, True), (signal.SIGTERM, True)])
def test_signal_stops_bringup_and_every_node(sig, background):
    b = Bringup(background_shell=background)
    try:
        b.proc.send_signal(sig)
        rc = b.proc.wait(EXIT_TIMEOUT_S)
        assert rc == 0, "".join(b.lines[-20:])
        assert b.wait_nodes_gone() == []
        assert any("stopping the suite" in line for line in b.lines)
    finally:
        b.cleanup()


def test_nodes_do_not_outlive_a_killed_bringup():
    b = Bringup(background_shell=True)
    try:
        b.proc.kill()  # kill -9: bringup cannot stop anything itself
        b.proc.wait(EXIT_TIMEOUT_S)
        assert b.wait_nodes_gone() == [], "orphaned nodes still running"
    finally:
        b.cleanup()
