"""The test side of ``rogue_publisher.py``: a rogue process that publishes until the test has
seen what it waits for, and is always stopped and reaped (no rogue outlives its test)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

ROGUE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "rogue_publisher.py")
#: the longest a rogue publishes (s): it is stopped once the test has seen the nodes react
MAX_S = 120.0


class RogueProcess:
    """``with RogueProcess("joint_states", 100, wait_for=["impedance_setpoint"]) as rogue:``
    starts ``rogue_publisher.py TOPIC RATE_HZ MAX_S [VALUE] --until-stdin-closes`` and, on
    leaving the block (or ``stop()``), closes its stdin (its clean end: node destroyed, its
    endpoints leave the graph at once), then SIGTERM, then SIGKILL if it does not exit, and
    reaps it. ``up(timeout_s)`` waits for its ``rogue up`` line; ``out`` is its output."""

    def __init__(self, topic: str, rate_hz: float, value: str | None = None,
                 wait_for: tuple[str, ...] | list[str] = (), max_s: float = MAX_S) -> None:
        cmd = [sys.executable, ROGUE, topic, str(rate_hz), str(max_s)]
        cmd += [value] if value is not None else []
        cmd += [a for n in wait_for for a in ("--wait-for", n)] + ["--until-stdin-closes"]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True,
                                     env=dict(os.environ, TMD_NO_PDEATHSIG="1"))
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.returncode: int | None = None

    def _read(self) -> None:
        for line in iter(self.proc.stdout.readline, ""):
            self.lines.append(line)

    @property
    def out(self) -> str:
        return "".join(self.lines)

    def up(self, timeout_s: float = 60.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.proc.poll() is None:
            if any(line.startswith("rogue up") for line in self.lines):
                return True
            time.sleep(0.02)
        return any(line.startswith("rogue up") for line in self.lines)

    def running(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 30.0) -> int:
        """End it (stdin closed; SIGTERM, SIGKILL if it does not exit) and reap it; returns
        its exit status."""
        if self.returncode is not None:
            return self.returncode
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        for sig in (None, signal.SIGTERM, signal.SIGKILL):
            if sig is not None and self.proc.poll() is None:
                self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout_s if sig is None else 10.0)
                break
            except subprocess.TimeoutExpired:
                continue
        self.proc.wait()
        self._reader.join(timeout=10.0)
        self.returncode = self.proc.returncode
        return self.returncode

    def __enter__(self) -> RogueProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
