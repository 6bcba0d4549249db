"""Shared pytest fixtures. ROS tests use ``ros``: rclpy initialised before and shut down after."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

# Isolate this test session's DDS traffic: its own domain, held by no other session on this
# host (test/ros_domain.py; inherited by the node processes the tests start), and discovery on
# this host only, so parallel sessions on one machine never cross-talk.
if "ROS_DOMAIN_ID" not in os.environ:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import ros_domain

    _domain, _DOMAIN_LOCK = ros_domain.reserve(os.getpid())  # held while this session runs
    os.environ["ROS_DOMAIN_ID"] = str(_domain)
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

#: Modules whose use starts DDS: a test module that imports one of them is marked ``ros``.
DDS_MODULES = ("rclpy", "ros_harness", "suite_helpers")
MARKERS = {
    "ros": "starts DDS (rclpy.init, a node process): needs rclpy and the built interfaces",
    "slow": "longer than ten seconds",
}

# The DDS guard of `make test-fast` (TMD_TEST_NO_DDS=1): rclpy.init refuses in this process and,
# through PYTHONPATH, in every Python process a test starts (test/no_dds/sitecustomize.py).
if os.environ.get("TMD_TEST_NO_DDS") == "1":
    _guard = str(Path(__file__).resolve().parent / "no_dds")
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [_guard, *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))])
    from importlib import util as _util

    _spec = _util.spec_from_file_location("tmd_no_dds", os.path.join(_guard, "sitecustomize.py"))
    _no_dds = _util.module_from_spec(_spec)
    _spec.loader.exec_module(_no_dds)
    _no_dds.install()


def pytest_configure(config):
    # the markers are declared here, not in an ini file, so that the repository's pytest
    # configuration (pyproject.toml) and colcon test's (ros_package/pytest.ini) share them
    for name, description in MARKERS.items():
        config.addinivalue_line("markers", f"{name}: {description}")


def _uses_dds_modules(module) -> bool:
    for value in vars(module).values():
        name = getattr(value, "__name__", None) if isinstance(value, type(sys)) else \
            getattr(value, "__module__", None)
        if isinstance(name, str) and name.split(".")[0] in DDS_MODULES:
            return True
    return False


def pytest_collection_modifyitems(config, items):
    """Mark ``ros`` every test that uses the ``ros`` fixture or whose module imports rclpy or
    the DDS test helpers (``-m "not ros"`` then leaves no DDS test; the guard above checks it)."""
    dds_module: dict[str, bool] = {}
    for item in items:
        module = getattr(item, "module", None)
        if module is not None and module.__name__ not in dds_module:
            dds_module[module.__name__] = _uses_dds_modules(module)
        if "ros" in getattr(item, "fixturenames", ()) or (
                module is not None and dds_module[module.__name__]):
            item.add_marker(pytest.mark.ros)


@pytest.fixture
def ros():
    """rclpy initialised for one test (real DDS), shut down afterwards."""
    rclpy = pytest.importorskip("rclpy")
    rclpy.init()
    try:
        yield rclpy
    finally:
        rclpy.try_shutdown()
