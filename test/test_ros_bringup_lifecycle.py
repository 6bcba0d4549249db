"""bringup is the suite's lifecycle manager: it starts impedance_setpoint and torque_predictor
unconfigured (``autostart:=false``), configures and activates them over their standard
``change_state`` services, reports "suite up" only once both are active (checked here over
``get_state``), deactivates them before it stops, and fails loudly, naming the node, when a
transition fails. The real bringup process with the whole suite."""

import signal
import subprocess
import threading
import time

import pytest
from process_tree import stop_tree

pytest.importorskip("rclpy")
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from tmd_torque.ros.bringup import executable_path  # noqa: E402
from tmd_torque.ros.lifecycle import LifecycleClient  # noqa: E402
from tmd_torque.ros.suite import MANAGED_NODES  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

UP_TIMEOUT_S = 120.0  # the suite's start on two busy cores (imports, weights, the closed grasp)
#: each lifecycle transition may take this long (bringup --wait-s): torque_predictor's configure
#: (the network) took 50 s at a load average of 20 on two cores, past bringup's default 60 s
TRANSITION_S = 150.0


class Bringup:
    def __init__(self, *args: str):
        self.proc = subprocess.Popen([executable_path("bringup"), *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in iter(self.proc.stdout.readline, ""):
            self.lines.append(line)

    def wait_line(self, prefix: str, timeout_s: float) -> str | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.proc.poll() is None:
            found = [line for line in self.lines if line.startswith(prefix)]
            if found:
                return found[0]
            time.sleep(0.2)
        return next((line for line in self.lines if line.startswith(prefix)), None)

    def text(self, n: int = 60) -> str:
        return "".join(self.lines[-n:])

    def wait(self, timeout_s: float) -> int:
        """Wait for bringup's exit and for the reader to have taken all its output (EOF)."""
        rc = self.proc.wait(timeout_s)
        self._reader.join(timeout=10.0)
        return rc

    def cleanup(self):
        """Stop bringup and every node below it, and wait until they are all gone."""
        left = stop_tree(self.proc)
        self._reader.join(timeout=10.0)
        assert not left, f"processes of bringup still running: {left}"


def test_bringup_brings_the_managed_nodes_to_active_and_deactivates_them_at_the_end(ros):
    b = Bringup("--wait-s", f"{TRANSITION_S:.0f}")
    node = ros.create_node("bringup_lifecycle_probe")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    lifecycle = LifecycleClient(node, lambda future, timeout_s: executor.spin_until_future_complete(
        future, timeout_sec=timeout_s))
    try:
        up = b.wait_line("bringup: suite up", UP_TIMEOUT_S + 2 * TRANSITION_S)
        assert up, b.text()
        assert "torque_predictor active" in up and "impedance_setpoint active" in up, up
        # started unconfigured, configured and activated by bringup, in that order
        text = b.text(10_000)
        for name in MANAGED_NODES:
            assert "unconfigured (autostart false)" in "".join(
                line for line in b.lines if line.startswith(f"[{name}]")), text
            assert text.index(f"bringup: {name}: configured") < text.index(
                f"bringup: {name}: activated") < text.index("bringup: suite up"), text
        # every configure comes before any activate
        assert max(text.index(f"bringup: {n}: configured") for n in MANAGED_NODES) < min(
            text.index(f"bringup: {n}: activated") for n in MANAGED_NODES), text
        for name in MANAGED_NODES:  # and the nodes themselves say so
            assert lifecycle.get_state(name) == "active"
        b.proc.send_signal(signal.SIGINT)
        assert b.wait(30.0) == 0, b.text()
        stopping = next((line for line in b.lines if "before stopping" in line), "")
        assert "impedance_setpoint inactive" in stopping and "torque_predictor inactive" in \
            stopping, b.text()
        # the set-point node first
        assert stopping.index("impedance_setpoint") < stopping.index("torque_predictor")
    finally:
        executor.shutdown()
        node.destroy_node()
        b.cleanup()


def test_bringup_fails_loudly_naming_the_node_whose_configure_failed():
    # a known predictor (the schema takes it) that cannot be made: the optimizer needs the
    # object (object_spec); an unknown name is refused at the node's start instead (below)
    b = Bringup("--predictor", "optimizer")
    try:
        rc = b.wait(UP_TIMEOUT_S + 30.0)
        assert rc == 1, b.text()
        text = b.text(10_000)
        assert "bringup: torque_predictor: configure failed (the node is unconfigured" in text, \
            text
        assert "[torque_predictor]" in text and "configure failed, torque_predictor stays " \
            "unconfigured" in text, text  # the node's own line says why
        assert "suite up" not in text
    finally:
        b.cleanup()


def test_bringup_names_the_node_refused_at_start():
    """A value outside the node's schema: the node exits at start with its one-line error, and
    bringup stops the suite naming it."""
    b = Bringup("--predictor", "no_such_predictor")
    try:
        rc = b.wait(UP_TIMEOUT_S + 30.0)
        assert rc == 1, b.text()
        text = b.text(10_000)
        assert "[torque_predictor] torque_predictor: error: torque_predictor: predictor: " \
            "'no_such_predictor' is not one of [" in text, text
        assert "Traceback" not in text and "suite up" not in text, text
    finally:
        b.cleanup()
