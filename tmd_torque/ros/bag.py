"""Grasp episodes as MCAP bags in the rosbag2 (Jazzy) format: write, read, and message schemas.

rosbag2's default storage in Jazzy is MCAP with profile ``ros2``: one schema per message type
(encoding ``ros2msg``, name ``pkg/msg/Type``, data = the type's ``.msg`` text followed, for every
type it depends on, by a line of 80 ``=``, a line ``MSG: pkg/msg/Dep`` and that type's ``.msg``),
one channel per topic (message encoding ``cdr``), and the messages as rclpy-serialised CDR.
This is the layout `ros2 bag info` / `ros2 bag play` read; rosbag2 is not on PyPI, so the tests
check the files with mcap's reader and mcap_ros2's independent decoder.

The writer writes to ``<path>.part`` and renames on ``close()``: a crash never leaves a file that
looks complete. The reader checks that every channel's schema is a type it can import.

Crash safety. ``BagWriter.flush()`` (the recorder calls it every ``flush_period_s``) ends the
chunk in progress, writes it and fsyncs the file: after a crash (kill -9, power loss) the
``.part`` holds every message up to the last flush as complete MCAP records, but no summary or
footer, which the standard readers need. ``recover_bag`` (``tmd-torque bag recover FILE``, like
``mcap recover``) reads the records sequentially up to the first incomplete one and writes them
into a new, complete MCAP file that the standard readers and ``replay`` read.
"""

from __future__ import annotations

import importlib
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rclpy.serialization import deserialize_message, serialize_message

BUILTIN_TYPES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
}
_FIELD_RE = re.compile(r"^\s*([A-Za-z0-9_/]+)(?:<=\d+)?(?:\[[<=\d]*\])?\s+([A-Za-z0-9_]+)")


class BagError(ValueError):
    """A bag that cannot be written or read as asked."""


def type_name_of(msg_or_cls) -> str:
    """``pkg/msg/Type`` of a message instance or class (from its Python module path)."""
    cls = msg_or_cls if isinstance(msg_or_cls, type) else type(msg_or_cls)
    pkg = cls.__module__.split(".")[0]
    return f"{pkg}/msg/{cls.__name__}"


def message_class(type_name: str):
    """``pkg/msg/Type`` -> the Python message class."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise BagError(f"not a message type name: {type_name!r}")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError) as err:
        raise BagError(f"cannot import message type {type_name}: {err}") from err


def _msg_text(pkg: str, name: str) -> str:
    try:
        share = get_package_share_directory(pkg)
    except PackageNotFoundError as err:
        raise BagError(f"package {pkg} not found in the ament index") from err
    path = Path(share) / "msg" / f"{name}.msg"
    if not path.is_file():
        raise BagError(f"message definition {path} not found")
    return path.read_text()


def _dependencies(pkg: str, text: str) -> list[tuple[str, str]]:
    deps = []
    for line in text.splitlines():
        line = line.split("#", 1)[0]
        m = _FIELD_RE.match(line)
        if not m or "=" in line.split(m.group(2), 1)[1][:2]:  # skip constants "TYPE NAME=..."
            continue
        field_type = m.group(1)
        if field_type in BUILTIN_TYPES:
            continue
        if field_type == "Header":
            deps.append(("std_msgs", "Header"))
        elif "/" in field_type:
            dep_pkg, _, dep_name = field_type.rpartition("/")
            deps.append((dep_pkg.split("/")[0], dep_name))
        else:
            deps.append((pkg, field_type))
    return deps


def message_definition(type_name: str) -> str:
    """rosbag2's concatenated ``ros2msg`` schema text for ``pkg/msg/Type`` (module docstring)."""
    pkg, _, name = type_name.split("/")
    top = _msg_text(pkg, name)
    seen: set[tuple[str, str]] = set()
    parts: list[str] = []

    def visit(p: str, n: str, text: str) -> None:
        for dep in _dependencies(p, text):
            if dep in seen:
                continue
            seen.add(dep)
            dep_text = _msg_text(*dep)
            parts.append("=" * 80 + f"\nMSG: {dep[0]}/msg/{dep[1]}\n" + dep_text)
            visit(dep[0], dep[1], dep_text)

    visit(pkg, name, top)
    return "\n".join([top.rstrip("\n")] + [s.rstrip("\n") for s in parts]) + "\n"


class BagWriter:
    """Write rclpy messages to an MCAP bag (rosbag2 layout); ``close()`` publishes the file."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise FileNotFoundError(f"folder {self.path.parent} does not exist")
        self._part = self.path.with_name(self.path.name + ".part")
        self._file = open(self._part, "wb")  # closed in close() / __exit__
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="tmd_torque")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._sequence = 0
        self.count = 0

    def write(self, topic: str, msg, t_ns: int) -> None:
        """Write an rclpy message (serialised here) on ``topic`` at log time ``t_ns`` (ns)."""
        self.write_serialized(topic, type_name_of(msg), serialize_message(msg), t_ns)

    def write_serialized(self, topic: str, type_name: str, data: bytes, t_ns: int) -> None:
        """Write an already CDR-serialised message (e.g. from a raw subscription)."""
        if topic not in self._channels:
            if type_name not in self._schemas:
                self._schemas[type_name] = self._writer.register_schema(
                    name=type_name, encoding="ros2msg",
                    data=message_definition(type_name).encode())
            cid = self._writer.register_channel(topic=topic, message_encoding="cdr",
                                                schema_id=self._schemas[type_name])
            self._channels[topic] = (cid, type_name)
        cid, known = self._channels[topic]
        if known != type_name:
            raise BagError(f"topic {topic} carries {known}, not {type_name}")
        self._sequence += 1
        self._writer.add_message(channel_id=cid, log_time=int(t_ns), publish_time=int(t_ns),
                                 data=bytes(data), sequence=self._sequence)
        self.count += 1

    def flush(self) -> None:
        """End the chunk in progress, write it and fsync: everything written so far survives a
        crash of this process (readable after ``recover_bag``)."""
        if self._file.closed:
            return
        self._writer.flush()
        os.fsync(self._file.fileno())

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """An MCAP metadata record (e.g. the scenario of an episode: object, grasp, seed)."""
        self._writer.add_metadata(name=name, data={str(k): str(v) for k, v in data.items()})

    def close(self) -> None:
        if self._file.closed:
            return
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(self._part, self.path)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:  # leave no file that looks complete
            self._file.close()
            self._part.unlink(missing_ok=True)


def read_metadata(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """All metadata records of an MCAP bag, by name."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"bag {path} not found")
    with open(path, "rb") as f:
        try:
            return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
        except Exception as err:  # mcap raises its own types for corrupt files
            raise BagError(f"{path}: not a readable MCAP bag ({type(err).__name__}: {err})") \
                from err


@dataclass(frozen=True)
class BagMessage:
    topic: str
    type_name: str
    t_ns: int
    msg: object


def read_bag(path: str | os.PathLike, topics: list[str] | None = None) -> Iterator[BagMessage]:
    """Messages of an MCAP bag in log-time order, deserialised with rclpy."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"bag {path} not found")
    with open(path, "rb") as f:
        try:
            _check_complete(f, path)
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(topics=topics,
                                                                 log_time_order=True):
                if channel.message_encoding != "cdr" or schema.encoding != "ros2msg":
                    raise BagError(f"{path}: channel {channel.topic} is not a ROS 2 channel")
                cls = message_class(schema.name)
                yield BagMessage(channel.topic, schema.name, message.log_time,
                                 deserialize_message(message.data, cls))
        except BagError:
            raise
        except Exception as err:  # mcap raises its own types for corrupt files
            raise BagError(f"{path}: not a readable MCAP bag ({type(err).__name__}: {err})") \
                from err


MCAP_MAGIC = b"\x89MCAP0\r\n"


def _check_complete(f, path: Path) -> None:
    """BagError unless the file ends with the MCAP magic (a finished file; a crashed
    recording does not: it needs ``recover_bag``)."""
    f.seek(0, os.SEEK_END)
    size = f.tell()
    if size >= len(MCAP_MAGIC):
        f.seek(size - len(MCAP_MAGIC))
        tail = f.read(len(MCAP_MAGIC))
    else:
        tail = b""
    f.seek(0)
    if tail != MCAP_MAGIC:
        raise BagError(f"{path}: not a finished MCAP bag (no footer: an interrupted recording?); "
                       f"recover it with: tmd-torque bag recover {path}")


@dataclass(frozen=True)
class RecoverReport:
    """What ``recover_bag`` found: messages copied, whether the source ended mid-record (and
    why), and the output path."""

    output: Path
    messages: int
    channels: int
    metadata: int
    truncated: bool
    reason: str


def default_recovered_path(src: Path) -> Path:
    """``episode.mcap.part`` -> ``episode.mcap``; anything else -> ``<name>.recovered.mcap``."""
    if src.name.endswith(".mcap.part"):
        return src.with_name(src.name[: -len(".part")])
    return src.with_name(src.stem + ".recovered.mcap")


def recover_bag(src: str | os.PathLike, dst: str | os.PathLike | None = None) -> RecoverReport:
    """Copy every complete record of a possibly truncated MCAP file (a crashed recording) into
    a new, finished MCAP file (module docstring). Schemas, channels, metadata and messages keep
    their content, times and sequence numbers; the summary and footer are written new. The
    output is written atomically (a temporary file beside it, then rename); ``dst`` must not
    be ``src``. Raises BagError for a file that is not MCAP at all."""
    src = Path(src)
    if not src.is_file():
        raise FileNotFoundError(f"bag {src} not found")
    dst = Path(dst) if dst else default_recovered_path(src)
    if dst.resolve() == src.resolve():
        raise BagError(f"recover: output {dst} is the input")
    if not dst.parent.is_dir():
        raise FileNotFoundError(f"folder {dst.parent} does not exist")
    with open(src, "rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(f"{src}: not an MCAP file (no magic)")
    part = dst.with_name(dst.name + ".recovering")  # not ".part": that may be the source
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    n_msgs = n_meta = 0
    truncated, reason = False, "complete"
    with open(src, "rb") as fin, open(part, "wb") as fout:
        writer = Writer(fout, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library="tmd_torque (recovered)")
        try:
            for rec in StreamReader(fin, record_size_limit=2**31).records:
                if isinstance(rec, Schema):
                    if rec.id not in schemas:
                        schemas[rec.id] = writer.register_schema(rec.name, rec.encoding,
                                                                  rec.data)
                elif isinstance(rec, Channel):
                    if rec.id not in channels and rec.schema_id in schemas:
                        channels[rec.id] = writer.register_channel(
                            rec.topic, rec.message_encoding, schemas[rec.schema_id],
                            dict(rec.metadata))
                elif isinstance(rec, Message):
                    if rec.channel_id in channels:
                        writer.add_message(channels[rec.channel_id], rec.log_time, rec.data,
                                           rec.publish_time, rec.sequence)
                        n_msgs += 1
                elif isinstance(rec, Metadata):
                    writer.add_metadata(rec.name, dict(rec.metadata))
                    n_meta += 1
        except Exception as err:  # noqa: BLE001 - any error ends the usable data
            # the end of a crashed recording: an incomplete record (mcap's EndOfFile), a
            # chunk cut short (a zstd error), a record length past the end
            truncated, reason = True, f"{type(err).__name__}: {err}"
        writer.finish()
        fout.flush()
        os.fsync(fout.fileno())
    os.replace(part, dst)
    return RecoverReport(dst, n_msgs, len(channels), n_meta, truncated, reason)
