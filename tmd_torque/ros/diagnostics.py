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

Every node reports (``NodeDiagnostics``, diagnostic_updater's role: there is no Jazzy wheel of
diagnostic_updater on PyPI): once a second (steady clock, in every lifecycle state) its status
dict, with latencies as ``LatencyWindow.summary()`` (``{"n", "p50_ms", "p99_ms"}``), input
freshness as ages in seconds (``age_s``; None before the first input) and ``rejections`` (counts
per reason since start). The default level rule ``node_level``: OK (an idle or inactive node is
in a normal state), WARN while a rejection count grew since the previous report, or the worst of
the problems the node names.
"""

from __future__ import annotations

import collections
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
#: a reader of /diagnostics: every node publishes there, and a depth-1 reader keeps only the
#: array of whichever node published last before it was taken
DIAGNOSTICS_READER_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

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


# -- the status every node publishes (diagnostic_updater's role; no Jazzy wheel of it on PyPI) --
class LatencyWindow:
    """The last ``maxlen`` durations of one kind of work (s), summarised as the median and the
    99th percentile in milliseconds (``numpy.percentile``, linear interpolation)."""

    def __init__(self, maxlen: int = 1000) -> None:
        self._s: collections.deque[float] = collections.deque(maxlen=maxlen)
        self.count = 0

    def add(self, duration_s: float) -> None:
        self._s.append(float(duration_s))
        self.count += 1

    def summary(self) -> dict[str, Any]:
        """``{"n": all added, "p50_ms": .., "p99_ms": ..}`` (None while empty)."""
        if not self._s:
            return {"n": self.count, "p50_ms": None, "p99_ms": None}
        p50, p99 = np.percentile(np.fromiter(self._s, float), [50.0, 99.0])
        return {"n": self.count, "p50_ms": round(float(p50) * 1e3, 4),
                "p99_ms": round(float(p99) * 1e3, 4)}


def age_s(now_s: float, stamp_s: float | None) -> float | None:
    """How old an input is (s), rounded to 0.1 ms; None if none was received."""
    return None if stamp_s is None else round(now_s - stamp_s, 4)


def grown_counts(now: Mapping[str, int], before: Mapping[str, int] | None) -> dict[str, int]:
    """Counts that grew since ``before`` (None: since zero), with their increase."""
    before = before or {}
    return {k: n - before.get(k, 0) for k, n in now.items() if n > before.get(k, 0)}


def node_level(content: Mapping[str, Any], previous: Mapping[str, Any] | None = None,
               problems: Iterable[tuple[bytes, str]] = ()) -> tuple[bytes, str]:
    """The level rule of the suite's nodes: WARN while a rejection count (``rejections``) grew
    since the previous report, the worst of ``problems`` (level, text) the node found, else OK:
    an idle or inactive node is in a normal state. The message starts with ``content['state']``."""
    level, notes = OK, []
    for lvl, text in problems:
        level = max(level, lvl)
        notes.append(text)
    grown = grown_counts(content.get("rejections") or {},
                         (previous or {}).get("rejections") if previous else None)
    if grown:
        level = max(level, WARN)
        notes.append("rejected since the last report: "
                     + ", ".join(f"{k} +{n}" for k, n in sorted(grown.items())))
    return level, "; ".join([str(content.get("state", "")), *notes])


class NodeDiagnostics:
    """``node``'s DiagnosticStatus ``"<node name>: <what>"`` on /diagnostics every ``period_s``
    (wall time, steady clock, in every lifecycle state) and on ``publish()``.

    ``content()`` gives the status dict; ``level(content, previous)`` its level and message
    (default ``node_level``). A failing ``content`` is logged and publishes an ERROR status
    saying so: the report never kills the node. ``qualified``: the name with the node's
    namespace, ``"left/<node name>: <what>"`` in ``/left`` (the same without one), so that the
    statuses of two hands differ."""

    def __init__(self, node, what: str, content: Callable[[], dict], *,
                 level: Callable[[Mapping[str, Any], Mapping[str, Any] | None],
                                 tuple[bytes, str]] | None = None,
                 hardware_id: str = "tmd_hand", period_s: float = 1.0,
                 qualified: bool = False) -> None:
        from rclpy.clock import Clock, ClockType

        who = node.get_fully_qualified_name().lstrip("/") if qualified else node.get_name()
        self.node, self.name, self.hardware_id = node, f"{who}: {what}", hardware_id
        self.content, self.level = content, level or node_level
        self.previous: dict | None = None
        self.pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS_QOS)
        self._clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = node.create_timer(period_s, self.publish, clock=self._clock)

    def set_period(self, period_s: float) -> None:
        self.node.destroy_timer(self.timer)
        self.timer = self.node.create_timer(period_s, self.publish, clock=self._clock)

    def publish(self) -> None:
        try:
            content = self.content()
            status = status_to_diagnostic(
                self.name, self.hardware_id, content,
                lambda c: self.level(c, self.previous))
        except Exception as err:  # a report never kills the node
            self.node.get_logger().error(f"diagnostics: {type(err).__name__}: {err}",
                                         throttle_duration_sec=5.0)
            status = DiagnosticStatus(level=ERROR, name=self.name, hardware_id=self.hardware_id,
                                      message=f"status unavailable: {type(err).__name__}: {err}")
            content = None
        self.pub.publish(diagnostic_array([status], self.node.get_clock().now().to_msg()))
        if content is not None:
            self.previous = content
