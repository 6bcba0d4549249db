"""Stable seeds of names, for seeding ``numpy.random.Generator`` per object.

``object_seed(object_id)`` = crc32 of the id's UTF-8 bytes: the same integer on every machine
and Python version (unlike ``hash``), so that what an object draws (its labels' generators, its
synthetic depth view) depends on its id only. Imports nothing of the project.
"""

from __future__ import annotations

import zlib


def object_seed(object_id: str) -> int:
    """A stable 32-bit integer of an object id (crc32), for seeding."""
    return zlib.crc32(object_id.encode("utf-8"))
