"""Issue 12: an oversized request no longer stays in a node's memory.

torque_predictor rejects a predict_torques request whose grid is far above the bounds, but
rclpy / Fast DDS deserialise it first. With rmw_fastrtps's default history memory policy the
buffer of the largest sample stays allocated; every node process therefore runs with the
project's Fast DDS profile (``tmd_torque/ros/fastdds_profiles.xml``, DYNAMIC history memory,
``node_main.use_project_dds_profiles``). Measured here by bench/bench_predictor_memory.py on a
real node process, with the profile and without it (``TMD_DDS_PROFILES=0``)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
from tmd_torque.ros import node_main  # noqa: E402

BENCH = Path(__file__).resolve().parents[1] / "bench" / "bench_predictor_memory.py"


def test_profile_is_set_only_where_the_user_did_not_choose():
    env = {}
    assert node_main.use_project_dds_profiles(env)
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == node_main.DDS_PROFILES_FILE
    assert env["RMW_FASTRTPS_USE_QOS_FROM_XML"] == "1"
    assert os.path.isfile(node_main.DDS_PROFILES_FILE)
    for own in ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"},
                {"FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"},
                {"RMW_FASTRTPS_USE_QOS_FROM_XML": "0"},
                {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"},
                {"TMD_DDS_PROFILES": "0"}):
        env = dict(own)
        assert not node_main.use_project_dds_profiles(env)
        assert env == own  # left exactly as the user set it


def test_missing_profile_file_is_said_and_changes_nothing(monkeypatch, capsys):
    monkeypatch.setattr(node_main, "DDS_PROFILES_FILE", "/nonexistent/fastdds_profiles.xml")
    env = {}
    assert not node_main.use_project_dds_profiles(env)
    assert env == {}
    assert "fastdds_profiles.xml is missing" in capsys.readouterr().err


def _measure(*env):
    cmd = [sys.executable, str(BENCH), "--size", "300", "--repeats", "2", "--settle-s", "0.5"]
    for kv in env:
        cmd += ["--env", kv]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]
    *requests, summary = rows
    assert len(requests) == 4
    assert requests[0]["success"] and requests[-1]["success"]   # serving before and after
    assert all(r["success"] is False and "rejected" in r["message"] for r in requests[1:3])
    return summary


@pytest.mark.ros  # a torque_predictor process and a client over DDS (the bench)
@pytest.mark.slow
def test_rejected_oversized_grid_is_not_kept_in_memory():
    grid_mb = 4 * 300**3 / 1e6   # 108 MB
    with_profile = _measure()
    without = _measure("TMD_DDS_PROFILES=0")
    kept_with = with_profile["rss_after_big_mb"] - with_profile["rss_baseline_mb"]
    kept_without = without["rss_after_big_mb"] - without["rss_baseline_mb"]
    # without the profile about one grid stays resident (the check that the measurement sees
    # the effect); with it, little of it does
    assert kept_without > 0.6 * grid_mb, without
    assert kept_with < 0.25 * grid_mb, with_profile
