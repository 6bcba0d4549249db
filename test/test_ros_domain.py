"""The test session's ROS domain (test/ros_domain.py): two sessions whose pids agree modulo
100 get different domains, a domain is free again once its holder is gone, and every domain
lies in 1..100 (Fast DDS allows at most 232). Lock files in a temporary folder; no DDS."""

import os
import subprocess
import sys

import ros_domain


def test_the_session_runs_in_a_valid_domain():
    # (1..DOMAINS when conftest chose it; a ROS_DOMAIN_ID set beforehand is kept as it is)
    assert os.environ["ROS_DOMAIN_ID"].isdigit()
    assert 0 <= int(os.environ["ROS_DOMAIN_ID"]) <= 232 and ros_domain.DOMAINS <= 232


def test_a_held_domain_is_skipped_and_free_again_once_released(tmp_path):
    d1, lock1 = ros_domain.reserve(105, str(tmp_path))
    d2, lock2 = ros_domain.reserve(5, str(tmp_path))  # the same pid % 100
    assert (d1, d2) == (6, 7)
    lock1.close()
    d3, lock3 = ros_domain.reserve(205, str(tmp_path))
    assert d3 == 6
    lock2.close()
    lock3.close()


def test_the_search_wraps_around_and_stays_in_range(tmp_path):
    held = [ros_domain.reserve(99, str(tmp_path)) for _ in range(ros_domain.DOMAINS)]
    domains = [d for d, _ in held]
    assert domains[:2] == [100, 1] and sorted(domains) == list(range(1, ros_domain.DOMAINS + 1))
    assert ros_domain.reserve(99, str(tmp_path)) == (100, None)  # all taken: the plain choice
    for _, lock in held:
        lock.close()


def test_another_process_holding_a_domain_is_seen(tmp_path):
    """flock is held by the process: a second process (another pytest session) skips it."""
    code = ("import sys, ros_domain; d, lock = ros_domain.reserve(41, sys.argv[1]); "
            "print(d, flush=True); sys.stdin.read()")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [os.path.dirname(os.path.abspath(__file__)), os.environ.get("PYTHONPATH", "")]))
    holder = subprocess.Popen([sys.executable, "-c", code, str(tmp_path)], env=env,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "42"
        domain, lock = ros_domain.reserve(41, str(tmp_path))
        assert domain == 43
        lock.close()
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
    domain, lock = ros_domain.reserve(41, str(tmp_path))  # its holder gone: free again
    assert domain == 42
    lock.close()
