"""Shared pytest fixtures. ROS tests use ``ros``: rclpy initialised before and shut down after."""

from __future__ import annotations

import pytest


@pytest.fixture
def ros():
    """rclpy initialised for one test (real DDS), shut down afterwards."""
    rclpy = pytest.importorskip("rclpy")
    rclpy.init()
    try:
        yield rclpy
    finally:
        rclpy.try_shutdown()
