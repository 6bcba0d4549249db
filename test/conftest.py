"""Shared pytest fixtures. ROS tests use ``ros``: rclpy initialised before and shut down after."""

from __future__ import annotations

import os

import pytest

# Isolate this test session's DDS traffic: its own domain (inherited by the node processes the
# tests start) and discovery on this host only, so parallel sessions on one machine never
# cross-talk.
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture
def ros():
    """rclpy initialised for one test (real DDS), shut down afterwards."""
    rclpy = pytest.importorskip("rclpy")
    rclpy.init()
    try:
        yield rclpy
    finally:
        rclpy.try_shutdown()
