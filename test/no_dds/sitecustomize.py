"""The DDS guard of ``make test-fast`` (test/conftest.py), for this process and every Python
process it starts: with ``TMD_TEST_NO_DDS=1`` and this folder on ``PYTHONPATH``,
``rclpy.Context.init`` (what ``rclpy.init`` and every node start calls) raises instead of joining
DDS, so a test that starts DDS but is not marked ``ros`` fails in the fast run and names itself."""

import importlib.abc
import importlib.util
import os
import sys

MESSAGE = ("TMD_TEST_NO_DDS is set (make test-fast runs only tests not marked 'ros'): this test "
           "starts DDS (rclpy.init) and must be marked ros")


def _patch(module) -> None:
    def refuse(self, *args, **kwargs):
        raise RuntimeError(MESSAGE)

    module.Context.init = refuse


class _PatchRclpyContext(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Loads ``rclpy.context`` as usual, then replaces ``Context.init``."""

    def find_spec(self, fullname, path, target=None):
        if fullname != "rclpy.context":
            return None
        sys.meta_path.remove(self)
        try:
            spec = importlib.util.find_spec(fullname)
        finally:
            sys.meta_path.insert(0, self)
        if spec is None:
            return None
        self._loader = spec.loader
        spec.loader = self
        return spec

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        self._loader.exec_module(module)
        _patch(module)


def install() -> None:
    if "rclpy.context" in sys.modules:
        _patch(sys.modules["rclpy.context"])
    elif not any(isinstance(f, _PatchRclpyContext) for f in sys.meta_path):
        sys.meta_path.insert(0, _PatchRclpyContext())


if os.environ.get("TMD_TEST_NO_DDS") == "1":
    install()
