"""A signal while bringup runs the demo in its own process: rclpy's SIGINT/SIGTERM handler
shuts down *every* context of a process (from another thread), so with the demo's rclpy
initialised the default way a Ctrl-C took bringup's lifecycle manager down too, before it could
deactivate the managed nodes (and could land in its spin as the context went). bringup runs
the demo without rclpy's handlers (``grasp_lift_demo.init_ros(..., signal_handlers=False)``):
the signal is bringup's ``Stopped`` alone and the manager's context stays up. Real rclpy and
a real SIGINT, each case in its own process; and bringup's wiring with its parts replaced."""

import os
import signal
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("rclpy")
from tmd_torque.ros import bringup  # noqa: E402

pytestmark = pytest.mark.ros

SCRIPT = textwrap.dedent("""
    import os, signal, sys, time
    import rclpy
    from tmd_torque.ros import bringup, grasp_lift_demo

    bringup.install_stop_signals()
    manager = bringup.Manager()                  # bringup's own node, private context
    grasp_lift_demo.init_ros([], signal_handlers=sys.argv[1] == "rclpy")
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(10.0)
        print("no stop", flush=True)
    except bringup.Stopped:
        print("stopped", flush=True)
    time.sleep(1.0)                              # rclpy's deferred shutdown, where installed
    print("manager context up:", manager.context.ok(), flush=True)
    manager.close()
    rclpy.try_shutdown()
    print("closed", flush=True)
""")


def _run(handlers: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, TMD_NO_PDEATHSIG="1")
    return subprocess.run([sys.executable, "-c", SCRIPT, handlers], capture_output=True,
                          text=True, timeout=120, env=env)


def test_a_signal_in_the_demo_under_bringup_leaves_the_manager_up():
    proc = _run("bringup")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stdout.split("\n")[:3] == ["stopped", "manager context up: True", "closed"], \
        proc.stdout


def test_with_rclpy_handlers_the_same_signal_takes_the_manager_down():
    """Why bringup turns them off: the hazard itself (if rclpy stops shutting down every
    context, this fails and the note in init_ros is stale)."""
    proc = _run("rclpy")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.split("\n")[:3] == ["stopped", "manager context up: False", "closed"], \
        proc.stdout


def test_bringup_runs_the_demo_without_rclpy_signal_handlers(monkeypatch):
    from tmd_torque.ros import grasp_lift_demo

    calls: dict = {}

    class Suite:
        def __init__(self, nodes, extra, namespace=""):
            self.procs = {}

        def dead(self):
            return {}

        def stop(self):
            calls["suite stopped"] = True

    class Watch:
        died: dict = {}

        def __init__(self, procs):
            pass

        def poll(self, grace_s=None):
            return {}

        def stop(self, by_signal=False):
            return {}

    class Lifecycle:
        def bring_up(self, names, timeout_s, say):
            return {n: "active" for n in names}

        def wind_down(self, names, timeout_s):
            return {}

    class Manager:
        def __init__(self, namespace=""):
            self.lifecycle = Lifecycle()

        def wait_for_nodes(self, names, timeout_s):
            return []

        def wait_for_ready(self, ready, timeout_s, say=lambda line: None):
            return []

        def close(self):
            calls["manager closed"] = True

    def demo(argv, **kwargs):
        calls["demo"] = kwargs
        return 0

    for name, fake in (("Suite", Suite), ("DeathWatch", Watch), ("Manager", Manager),
                       ("install_stop_signals", lambda: None)):
        monkeypatch.setattr(bringup, name, fake)
    monkeypatch.setattr(grasp_lift_demo, "main", demo)
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        assert bringup.main(["--demo"]) == 0
    finally:  # bringup ignores both signals while it stops: give pytest its handlers back
        for s, handler in saved.items():
            signal.signal(s, handler)
    assert calls == {"demo": {"signal_handlers": False}, "suite stopped": True,
                     "manager closed": True}
