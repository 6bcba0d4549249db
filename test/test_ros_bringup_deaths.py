"""bringup never loses a dead node or recorder silently: ``DeathWatch`` reports a process that
exits while the suite runs (one line, at once) and bringup then exits 1; a node's end on the
stop signal is no death. The watch on real processes, and the installed bringup with a recorder
killed with SIGKILL mid-run."""

import os
import signal
import subprocess
import threading
import time

import pytest

pytest.importorskip("rclpy")
from process_tree import stop_tree  # noqa: E402

from tmd_torque.ros.bringup import DeathWatch, executable_path  # noqa: E402


def _sleepers(*names):
    return {n: subprocess.Popen(["sleep", "60"]) for n in names}


def _reap(procs):
    for p in procs.values():
        if p.poll() is None:
            p.kill()
        p.wait()


def test_a_killed_process_is_reported_once_with_its_exit_code(capsys):
    procs = _sleepers("sim_bridge", "recorder")
    watch = DeathWatch(procs, period_s=0.05, grace_s=0.2)
    try:
        procs["recorder"].send_signal(signal.SIGKILL)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and "recorder" not in watch.died:
            time.sleep(0.05)
        assert watch.died == {"recorder": -signal.SIGKILL}
        time.sleep(0.3)
        assert watch.stop() == {"recorder": -9}
    finally:
        _reap(procs)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "recorder" in ln]
    assert lines == ["bringup: recorder exited with -9 while the suite ran; no restart (policy): "
                     "bringup will exit 1"]


def test_the_end_of_the_nodes_on_the_stop_signal_is_no_death(capsys):
    procs = _sleepers("sim_bridge", "recorder")
    watch = DeathWatch(procs, period_s=0.05, grace_s=1.0)
    try:
        for p in procs.values():  # Ctrl-C reaches the process group: the nodes end at once
            p.send_signal(signal.SIGTERM)
            p.wait()
        assert watch.stop(by_signal=True) == {}
    finally:
        _reap(procs)
    assert "exited" not in capsys.readouterr().err


def test_a_death_just_before_a_normal_end_is_still_reported():
    procs = _sleepers("recorder")
    watch = DeathWatch(procs, period_s=0.05, grace_s=5.0)
    try:
        procs["recorder"].send_signal(signal.SIGKILL)
        procs["recorder"].wait()
        assert watch.stop(by_signal=False) == {"recorder": -9}  # not yet past the grace
    finally:
        _reap(procs)


@pytest.mark.ros
@pytest.mark.slow
def test_bringup_exits_1_when_its_recorder_is_killed(tmp_path):
    proc = subprocess.Popen([executable_path("bringup"), "--record", str(tmp_path / "bag"),
                             "--duration", "300", "--predictor", "baseline_scaled"],
                            stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, bufsize=1)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")),
                     daemon=True).start()
    try:
        deadline = time.monotonic() + 180.0
        while time.monotonic() < deadline and proc.poll() is None and not any(
                ln.startswith("bringup: suite up") for ln in lines):
            time.sleep(0.2)
        assert any(ln.startswith("bringup: suite up") for ln in lines), "".join(lines[-30:])
        recorder = [int(e) for e in os.listdir("/proc") if e.isdigit() and _is_child(
            int(e), proc.pid, "recorder")]
        assert len(recorder) == 1, recorder
        os.kill(recorder[0], signal.SIGKILL)
        rc = proc.wait(timeout=60)
    finally:
        left = stop_tree(proc)  # bringup and its nodes, all gone before the next test
    assert not left, f"processes of bringup still running: {left}"
    text = "".join(lines)
    assert rc == 1, text[-3000:]
    assert "recorder exited with -9" in text or "node exited: {'recorder': -9}" in text, \
        text[-3000:]


def _is_child(pid: int, parent: int, name: str) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
    except (FileNotFoundError, ProcessLookupError, ValueError):
        return False
    return ppid == parent and f"/{name} " in cmd
