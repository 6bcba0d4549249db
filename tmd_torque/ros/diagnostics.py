"""Node status as ``diagnostic_msgs`` on ``/diagnostics``, the convention ROS tools read
(rqt_robot_monitor, diagnostic_aggregator, ``ros2 topic echo /diagnostics``).

A node reports a dict of status content (scalars and nested dicts/lists, as it would write JSON)
as one ``diagnostic_msgs/DiagnosticStatus`` inside a ``DiagnosticArray``:

    name         ``"<node name>: <what>"`` (diagnostic_updater's ``"<node>: <task>"`` form)
    hardware_id  what the status is about (e.g. the hand's model name)
    level        OK / WARN / ERROR, chosen from the content by the node's *level rule*
    message      a short summary, from the same rule
    values       the content as KeyValue pairs, in the content's order: scalars as ``str()``
                 (``True``, ``None``, ``0.25``, text as it is), dicts, lists and tuples
                 JSON-encoded (``{"command": 3}``)

``diagnostic_to_dict`` rebuilds the content. ``str()`` drops the types, so give it the node's
field types (e.g. ``{"overruns": int, "loading": str | None, "rejections": dict}``) to get the
same dict back exactly; without them it guesses per value (``True``/``False`` -> bool, ``None``
-> None, integers, floats, JSON objects/arrays, else the text), which misreads a text field
that happens to look like a number.

Published reliable, volatile, keep-last depth 1, as ros2's diagnostic_updater does
(``create_publisher(DiagnosticArray, '/diagnostics', 1)``).
"""

from __future__ import annotations

import json
import math
import re
import types as _types
import typing
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import QoSProfile, ReliabilityPolicy

#: the absolute topic every node publishes its DiagnosticArray on
DIAGNOSTICS_TOPIC = "/diagnostics"
#: reliable, volatile, depth 1 (diagnostic_updater's publisher)
DIAGNOSTICS_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)

#: DiagnosticStatus levels (``bytes`` of length 1 in rclpy; they compare in severity order)
OK: bytes = DiagnosticStatus.OK
WARN: bytes = DiagnosticStatus.WARN
ERROR: bytes = DiagnosticStatus.ERROR
STALE: bytes = DiagnosticStatus.STALE
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}

#: content -> (level, message): the node's rule for the status it reports
LevelRule = Callable[[Mapping[str, Any]], tuple[bytes, str]]
#: field name -> type of its value: str, int, float, bool, dict, list, or ``X | None``
FieldTypes = Mapping[str, Any]

_INT = re.compile(r"[+-]?\d+")


def _json_default(obj):
    """numpy arrays and scalars inside nested content (json cannot encode them)."""
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"cannot JSON-encode a {type(obj).__name__} in status content")


def encode_value(value: Any) -> str:
    """A content value as KeyValue text: dicts, lists and tuples JSON-encoded, else ``str()``."""
    if isinstance(value, (dict, list, tuple, np.ndarray)):
        return json.dumps(value.tolist() if isinstance(value, np.ndarray) else value,
                          default=_json_default)
    return str(value)


def _decode_as(text: str, kind: type) -> Any:
    if kind is str:
        return text
    if kind is bool:
        if text not in ("True", "False"):
            raise ValueError(f"not a bool: {text!r}")
        return text == "True"
    if kind is int:
        if not _INT.fullmatch(text):
            raise ValueError(f"not an int: {text!r}")
        return int(text)
    if kind is float:
        return float(text)
    if kind in (dict, list):
        value = json.loads(text)
        if not isinstance(value, kind):
            raise ValueError(f"not a JSON {kind.__name__}: {text!r}")
        return value
    raise ValueError(f"unsupported field type {kind!r}")


def decode_value(text: str, kind: Any = None) -> Any:
    """KeyValue text -> the content value: of type ``kind`` (str, int, float, bool, dict, list,
    or ``X | None``) when given, else guessed (module docstring). ValueError if the text is
    not of the given type."""
    if kind is None:
        return _guess(text)
    if isinstance(kind, _types.UnionType) or typing.get_origin(kind) is typing.Union:
        options = typing.get_args(kind)
    else:
        options = (kind,)
    if type(None) in options and text == "None":
        return None
    errors = []
    for option in options:
        if option is type(None):
            continue
        try:
            return _decode_as(text, option)
        except (ValueError, json.JSONDecodeError) as err:
            errors.append(str(err))
    raise ValueError(f"{text!r} is not a {kind}: {'; '.join(errors)}")


def _guess(text: str) -> Any:
    if text in ("True", "False"):
        return text == "True"
    if text == "None":
        return None
    if _INT.fullmatch(text):
        return int(text)
    try:
        return float(text)
    except ValueError:
        pass
    if text[:1] in ("{", "["):
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            pass
    return text


def status_to_diagnostic(name: str, hardware_id: str, content: Mapping[str, Any],
                         level_rule: LevelRule) -> DiagnosticStatus:
    """One DiagnosticStatus: ``level_rule(content)`` gives level and message, ``content`` the
    key-values (module docstring). Keys must be strings."""
    level, message = level_rule(content)
    if level not in LEVEL_NAMES:
        raise ValueError(f"level rule returned {level!r}, not a DiagnosticStatus level")
    values = []
    for key, value in content.items():
        if not isinstance(key, str):
            raise ValueError(f"status keys must be strings, got {key!r}")
        values.append(KeyValue(key=key, value=encode_value(value)))
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=values)


def diagnostic_to_dict(status: DiagnosticStatus, types: FieldTypes | None = None
                       ) -> dict[str, Any]:
    """The content of ``status`` (the inverse of ``status_to_diagnostic``): each value decoded
    as ``types[key]`` where given, else guessed (module docstring)."""
    types = types or {}
    return {kv.key: decode_value(kv.value, types.get(kv.key)) for kv in status.values}


def diagnostic_array(statuses: Iterable[DiagnosticStatus], stamp: TimeMsg | None = None
                     ) -> DiagnosticArray:
    """The statuses in one DiagnosticArray, ``header.stamp`` = ``stamp``."""
    msg = DiagnosticArray(status=list(statuses))
    if stamp is not None:
        msg.header.stamp = stamp
    return msg


def find_status(array: DiagnosticArray, name: str) -> DiagnosticStatus | None:
    """The status called ``name`` in ``array`` (None if it has none): /diagnostics carries every
    node's statuses."""
    for status in array.status:
        if status.name == name:
            return status
    return None


def level_name(level: bytes) -> str:
    """``OK``, ``WARN``, ``ERROR`` or ``STALE``."""
    return LEVEL_NAMES.get(level, repr(level))


def is_finite_number(value: Any) -> bool:
    """A real number that is neither NaN nor infinite (bools are not numbers here)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
