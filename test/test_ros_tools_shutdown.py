"""The stop path of the two tools that spin outside ``run_node``: replay and grasp_lift_demo.
rclpy's signal handler shuts the context down from another thread wherever the main thread
is; landing in a spin it reads as an RCLError or as pybind11's plain RuntimeError from
take_message (``test_node_main_shutdown.py``). With the context down that is the stop by a
signal: one line (replay) or the JSON result's error (the demo), status 1, no traceback; with
the context up the same error stays an error, reported as before. Each case in its own
process, the tool's spinning part replaced by one that raises the error after shutting the
context down or not."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.ros

RAISE = textwrap.dedent("""
    import sys
    import rclpy
    from tmd_torque.ros.node_main import RCLError

    shut_first, kind = sys.argv[1] == "down", sys.argv[2]

    def boom(*args, **kwargs):
        if shut_first:
            rclpy.shutdown()
        if kind == "runtime":
            raise RuntimeError("Unable to convert call argument '0' to Python object")
        if kind == "interrupt":
            raise KeyboardInterrupt
        raise RCLError("the context is not valid")
""")

REPLAY = RAISE + textwrap.dedent("""
    from tmd_torque.ros import replay
    replay.load_episode = lambda path: object()
    replay.replay = boom
    sys.exit(replay.main(["no_bag", "--use-running-bridge"]))
""")

DEMO = RAISE + textwrap.dedent("""
    import types
    from tmd_torque.ros import grasp_lift_demo as demo
    demo.load_grasps = lambda path: [types.SimpleNamespace(object_spec="box")]
    demo.load_object = lambda spec: types.SimpleNamespace(spec=spec, name="box", weight_n=1.0)
    demo.LifecycleClient.bring_up = boom
    sys.exit(demo.main(["--grasp-file", "none.json", "--out", sys.argv[3]]))
""")


def _run(script: str, shut_first: bool, kind: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, TMD_NO_PDEATHSIG="1")
    return subprocess.run([sys.executable, "-c", script, "down" if shut_first else "up", kind,
                           *args], capture_output=True, text=True, timeout=120, env=env)


@pytest.mark.parametrize("kind", ["runtime", "rcl", "interrupt"])
def test_replay_stopped_in_a_spin_says_so_in_one_line(kind):
    proc = _run(REPLAY, kind != "interrupt", kind)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == "replay: stopped by a signal", proc.stderr


def test_replay_with_the_context_up_reports_the_error_itself():
    proc = _run(REPLAY, False, "runtime")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == \
        "replay: Unable to convert call argument '0' to Python object", proc.stderr


def _demo_result(out: str) -> dict:
    import json

    return json.loads(out[out.index("{"):])


@pytest.mark.parametrize("kind", ["runtime", "interrupt"])
def test_the_demo_stopped_in_a_spin_prints_its_result(kind, tmp_path):
    proc = _run(DEMO, kind != "interrupt", kind, str(tmp_path))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    result = _demo_result(proc.stdout)
    assert result["ok"] is False and result["error"] == "stopped by a signal", result


def test_the_demo_with_the_context_up_reports_the_error_itself(tmp_path):
    proc = _run(DEMO, False, "rcl", str(tmp_path))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert _demo_result(proc.stdout)["error"] == "the context is not valid", proc.stdout
