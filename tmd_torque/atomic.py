"""Atomic file writes: every file tmd_torque writes appears complete or not at all.

The content goes to a temporary file in the target's own folder (same file system), which is
then renamed over the target with ``os.replace`` (atomic on POSIX); on any error the temporary
file is removed and the target is untouched.

Only a regular file (or nothing) is replaced: a target that is a device, a FIFO, a socket or a
directory is refused with ``NotRegularFileError`` (a ValueError, one line) before anything is
written, and checked again right before the rename. ``os.replace`` onto ``/dev/null`` would
otherwise put a regular file in the device's place (as root: a broken machine). A symbolic link
is followed: its final target must be regular (or absent), and the link itself is replaced.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path


class NotRegularFileError(ValueError):
    """The target of an atomic write exists and is not a regular file."""


_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"),
          (stat.S_ISSOCK, "a socket"))


def check_regular_target(path: str | os.PathLike) -> None:
    """Nothing at ``path``, or a regular file (a link to one); NotRegularFileError otherwise."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        return  # absent, or a dangling link: os.replace makes the file
    if stat.S_ISREG(mode):
        return
    kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
    raise NotRegularFileError(f"{path} is {kind}, not a regular file: refusing to replace it "
                              "(give a file name)")


def atomic_write(path: str | os.PathLike, write: Callable[[str], None],
                 suffix: str = ".tmp") -> Path:
    """Call ``write(tmp_path)`` to fill a temporary file, then rename it to ``path``.

    ``suffix`` keeps the extension for writers that infer the format from it (e.g. ``.png``).
    Raises FileNotFoundError if the target folder does not exist, NotRegularFileError if the
    target exists and is not a regular file (module docstring). The file is made
    world-readable (0644; mkstemp creates 0600)."""
    path = Path(path)
    check_regular_target(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"folder {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        check_regular_target(path)  # made meanwhile (e.g. mkfifo while the content was written)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
