"""Atomic file writes: every file tmd_torque writes appears complete or not at all.

The content goes to a temporary file in the target's own folder (same file system), which is
then renamed over the target with ``os.replace`` (atomic on POSIX); on any error the temporary
file is removed and the target is untouched.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path


def atomic_write(path: str | os.PathLike, write: Callable[[str], None],
                 suffix: str = ".tmp") -> Path:
    """Call ``write(tmp_path)`` to fill a temporary file, then rename it to ``path``.

    ``suffix`` keeps the extension for writers that infer the format from it (e.g. ``.png``).
    Raises FileNotFoundError if the target folder does not exist. The file is made
    world-readable (0644; mkstemp creates 0600)."""
    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"folder {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
