"""node_main.set_realtime_priority: 0 changes nothing, a bad value is an error, and what it
reports is what the kernel then says of the thread (checked in a fresh process, so that the
test process keeps its scheduling)."""

import os
import subprocess
import sys

import pytest

from tmd_torque.ros.node_main import set_realtime_priority

pytest.importorskip("rclpy")


def test_zero_is_off_and_bad_values_are_refused():
    before = os.sched_getscheduler(0)
    assert set_realtime_priority(0).startswith("normal scheduling")
    assert os.sched_getscheduler(0) == before
    for bad in (-1, 100):
        with pytest.raises(ValueError, match="realtime_priority"):
            set_realtime_priority(bad)


def test_the_report_matches_the_thread_scheduling():
    code = ("import os; from tmd_torque.ros.node_main import set_realtime_priority as s; "
            "print(s(10)); print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True).stdout.splitlines()
    policy, prio = (int(v) for v in out[-1].split())
    if out[0] == "SCHED_FIFO priority 10":
        assert (policy, prio) == (os.SCHED_FIFO, 10)
    else:  # no right to it on this machine: said so, and nothing changed
        assert out[0].startswith("could not switch to SCHED_FIFO 10")
        assert policy == os.SCHED_OTHER
