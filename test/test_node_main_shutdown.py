"""``run_node``'s stop path: a signal's shutdown that lands inside the executor.

rclpy's signal handler shuts the context down from wherever the main thread is. Landing while
the executor takes a message, ``take_message`` raises pybind11's plain ``RuntimeError``
("Unable to convert call argument '0' ...", seen on CI in the impedance_setpoint node as the
bring-up stopped it); landing while it builds its wait set, an ``RCLError``. With the context
down both are the clean stop (no traceback, status 0); with the context up the same error is a
real one and must end the process with its traceback, unless a SIGINT came (the context may
still be up then: rclpy's thread shuts it down a moment later). Once rclpy is up a SIGINT
raises no KeyboardInterrupt in the main thread: the context's shutdown ends the spin. Each
case runs ``run_node`` in its own process with ``rclpy.spin`` replaced by one that raises the
error, after shutting the context down or not, or sends the process a SIGINT."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.ros

SCRIPT = textwrap.dedent("""
    import sys
    import rclpy
    from rclpy.node import Node
    from tmd_torque.ros import node_main
    from tmd_torque.ros.node_main import RCLError

    shut_first, kind = sys.argv[1] == "down", sys.argv[2]
    sigint = sys.argv[1] == "sigint"

    class Probe(Node):
        def __init__(self):
            super().__init__("node_main_shutdown_probe")

        def close(self):
            print("closed", flush=True)

    real_spin = rclpy.spin

    def spin(node):
        if kind == "real":
            rclpy.get_global_executor()  # made before the signal, as in a node's process
        if shut_first:
            rclpy.shutdown()
        if kind == "real":  # rclpy's own spin on a context a signal took down just before
            return real_spin(node)
        if sigint:
            import signal
            import time
            from rclpy.signals import uninstall_signal_handlers
            if kind == "runtime":
                # the conversion error with the context still up: rclpy's handler (whose other
                # thread would shut the context down) taken away before the SIGINT
                uninstall_signal_handlers()
                signal.raise_signal(signal.SIGINT)
                assert rclpy.ok()
                raise RuntimeError("Unable to convert call argument '0' to Python object")
            # a SIGINT while spinning: no KeyboardInterrupt in the spin; rclpy's handler shuts
            # the context down, which ends the spin by itself
            signal.raise_signal(signal.SIGINT)
            deadline = time.monotonic() + 10.0
            while rclpy.ok() and time.monotonic() < deadline:
                time.sleep(0.01)
            print("no-interrupt" if not rclpy.ok() else "context-up", flush=True)
            return
        if kind == "runtime":
            raise RuntimeError("Unable to convert call argument '0' to Python object")
        raise RCLError("the context is not valid")

    node_main.rclpy.spin = spin
    node_main.run_node(Probe, [])
    print("returned", flush=True)
""")


def _run(shut_first: bool | str, kind: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, TMD_NO_PDEATHSIG="1")
    mode = shut_first if isinstance(shut_first, str) else "down" if shut_first else "up"
    return subprocess.run([sys.executable, "-c", SCRIPT, mode, kind],
                          capture_output=True, text=True, timeout=120, env=env)


@pytest.mark.parametrize("kind", ["runtime", "rcl"])
def test_an_error_after_the_context_went_down_is_the_clean_stop(kind):
    proc = _run(True, kind)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stdout.split() == ["closed", "returned"], proc.stdout  # closed, then returned


@pytest.mark.parametrize("kind", ["runtime", "rcl"])
def test_the_same_error_with_the_context_up_ends_the_process_with_its_traceback(kind):
    proc = _run(False, kind)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback" in proc.stderr, proc.stderr
    message = "Unable to convert call argument" if kind == "runtime" else "context is not valid"
    assert message in proc.stderr, proc.stderr
    assert proc.stdout.split() == ["closed"], proc.stdout  # closed, and did not return


def test_the_conversion_error_of_a_sigint_is_the_clean_stop_with_the_context_still_up():
    """CI: state_publisher's traceback as bringup stopped it, with the context still up when
    run_node looked (rclpy's shutdown thread had not run yet): the SIGINT itself decides."""
    proc = _run("sigint", "runtime")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stdout.split() == ["closed", "returned"], proc.stdout


def test_a_sigint_while_spinning_raises_nothing_and_the_context_shutdown_ends_the_spin():
    """No KeyboardInterrupt at an arbitrary point of the main thread once rclpy is up (inside
    take_message it became the conversion error; inside a numba compilation of the voxelizer,
    an 'Exception ignored ... KeyboardInterrupt' traceback on a clean stop)."""
    proc = _run("sigint", "spin")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stdout.split() == ["no-interrupt", "closed", "returned"], proc.stdout


def test_a_callback_error_as_the_context_goes_down_is_no_internal_error(ros):
    """A timer or subscription callback that publishes while a signal's shutdown takes the
    context down raises "publisher's context is invalid": ``guarded`` swallows it without
    counting an internal error (or logging one on the dead context); with the context up the
    same error is counted."""
    from collections import Counter

    from tmd_torque.ros.node_main import RCLError, guarded

    class Probe:
        def __init__(self, node):
            self.node, self.rejections = node, Counter()
            self.context = node.context

        def get_logger(self):
            return self.node.get_logger()

        @guarded
        def on_tick(self):
            raise RCLError("Failed to publish: publisher's context is invalid")

    node = ros.create_node("guarded_probe")
    probe = Probe(node)
    probe.on_tick()
    assert probe.rejections["internal_error"] == 1
    node.destroy_node()
    ros.shutdown()
    probe.on_tick()
    assert probe.rejections["internal_error"] == 1  # not counted: the node is stopping


def test_rclpy_spin_on_a_context_a_signal_took_down_just_before_is_the_clean_stop():
    """CI: torque_predictor exited 1 on a SIGINT that came right after its "up" line: rclpy's
    handler had shut the context down before ``rclpy.spin`` began, whose global executor is
    then gone (AttributeError on None)."""
    proc = _run(True, "real")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # nothing propagates through run_node (rclpy itself may print an "Exception ignored" of
    # the executor it half-builds on the dead context)
    assert "node_main.py" not in proc.stderr, proc.stderr
    assert proc.stdout.split() == ["closed", "returned"], proc.stdout


def test_a_context_already_down_after_the_construction_is_not_spun():
    """A stop signal during the node's construction: ``run_node`` closes it without spinning
    (the patched spin would print)."""
    script = SCRIPT.replace('node_main.rclpy.spin = spin',
                            'node_main.rclpy.spin = lambda node: print("spun", flush=True)')
    script = script.replace('super().__init__("node_main_shutdown_probe")',
                            'super().__init__("node_main_shutdown_probe"); rclpy.shutdown()')
    proc = subprocess.run([sys.executable, "-c", script, "up", "rcl"], capture_output=True,
                          text=True, timeout=120, env=dict(os.environ, TMD_NO_PDEATHSIG="1"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.split() == ["closed", "returned"], proc.stdout
