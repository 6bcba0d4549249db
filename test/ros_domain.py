"""The ROS domain of one pytest session: a domain no other session on this host holds.

Every DDS test of a session runs in that session's ``ROS_DOMAIN_ID`` (the node processes it
starts inherit it), so that two sessions on one machine (helpers running tests while CI runs)
never see each other's nodes: a second suite's ``joint_states`` in the same domain is exactly
what the pinning tests treat as a rogue. ``1 + pid % 100`` alone collides for two sessions
whose pids agree modulo 100; so each session takes the first domain from there (cyclically
through 1..DOMAINS) whose lock file it can ``flock``, and holds that lock while it runs (the
kernel drops it when the process ends, however it ends)."""

from __future__ import annotations

import fcntl
import os
import tempfile

#: domains 1..DOMAINS (Fast DDS's port mapping allows at most 232; 0 is ROS's default domain,
#: left to whatever runs outside the tests)
DOMAINS = 100
#: where the lock files live (one per domain)
LOCK_DIR = os.path.join(tempfile.gettempdir(), "tmd_torque_ros_domains")


def reserve(start: int, lock_dir: str = LOCK_DIR) -> tuple[int, object | None]:
    """(domain, open lock file) for the first free domain from ``1 + start % DOMAINS`` on; keep
    the file open as long as the domain is in use. All taken: ``1 + start % DOMAINS`` without a
    lock (None)."""
    os.makedirs(lock_dir, exist_ok=True)
    for k in range(DOMAINS):
        domain = 1 + (start + k) % DOMAINS
        lock = open(os.path.join(lock_dir, f"{domain}.lock"), "a")  # noqa: SIM115 (held)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        return domain, lock
    return 1 + start % DOMAINS, None
