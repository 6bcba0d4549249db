"""Grasp episodes as rosbag2 (Jazzy) bags: write, read, recover, and the message schemas.

The format is rosbag2's (branch ``jazzy`` of ros2/rosbag2: ``rosbag2_cpp`` SequentialWriter and
LocalMessageDefinitionSource, ``rosbag2_storage`` yaml.hpp / qos.cpp / metadata_io.cpp,
``rosbag2_storage_mcap`` mcap_storage.cpp). A bag is a directory ``<name>/`` holding:

- ``<name>_0.mcap``: MCAP with profile ``ros2``. One schema per message type: encoding
  ``ros2msg``, name ``pkg/msg/Type``, data the type's ``.msg`` text and, for each type it uses
  (in sorted order, depth first, each once), a newline, a line of 80 ``=``, ``MSG: <the type as
  written in the .msg>`` and that type's ``.msg`` (``message_definition``). One channel per topic:
  message encoding ``cdr``, metadata ``offered_qos_profiles`` (the publishers' QoS: a YAML list of
  QoS maps, ``history: keep_last``, ``reliability: reliable``, ``durability: transient_local``...)
  and ``topic_type_hash`` (the type's ``RIHS01_...`` hash). Messages are the rclpy-serialised CDR
  bytes, log time = receive time, sequence 0; chunks uncompressed and without CRC (rosbag2's
  defaults). The file ends with a metadata record ``rosbag2`` (``serialized_metadata``: the
  metadata below), the summary and the footer.
- ``metadata.yaml``: ``rosbag2_bagfile_information``, version 9: storage_identifier ``mcap``,
  relative_file_paths, duration, starting_time, message_count, topics_with_message_count (each
  with topic_metadata: name, type, serialization_format, offered_qos_profiles as the same list of
  QoS maps, type_description_hash), compression_format and compression_mode (empty: none), files,
  custom_data (the scenario notes), ros_distro.

``ros2 bag play`` offers each topic with the recorded QoS, so the latched topics (``sdf_grid``,
``sim_bridge/scenario``: reliable, transient local) stay latched for late subscribers.

Writing is rosbags' (``rosbags.rosbag2.Writer``, version 9, storage MCAP; pure Python, pinned in
requirements). Where rosbags 0.11.9 differs from rosbag2, four small extensions close the gap
(``_McapStorage``, ``_Rosbag2Writer``):

1. rosbags gives each channel only ``offered_qos_profiles``; rosbag2 also writes
   ``topic_type_hash`` (MCAPStorage::create_topic): ``_McapStorage.add_connection`` writes both.
2. rosbags names the storage file after the directory (``<dir>/<dir>.mcap``); rosbag2 names it
   ``<name>_0.mcap`` (SequentialWriter::format_storage_uri) and the directory is ``<name>.part``
   while writing: ``_Rosbag2Writer.open`` renames the open file.
3. rosbags has no flush: ``BagWriter.flush`` ends the chunk in progress with rosbags' own
   ``close_chunk`` and fsyncs.
4. rosbags writes ``ros_distro: rosbags``; rosbag2 writes ``$ROS_DISTRO``: ``ROS_DISTRO``
   (``$ROS_DISTRO``, else ``jazzy``, the distribution this package targets) in ``metadata.yaml``
   and in the MCAP's ``rosbag2`` metadata record.

What stays rosbags': no ``rosbag2`` metadata record at the start (rosbag2 writes one at open and
one at close; MCAPStorage::read_metadata keeps the last), the MCAP library string
``rosbags-<version>``, publish time = log time (rosbag2: the send time where known), and topics
appear once they have a message (rosbag2 lists subscribed topics without messages too).
The schema text and type hash are given to rosbags (its own would come from its type store, not
from the installed ``.msg`` files as rosbag2's do).

Crash safety. The bag is written to ``<name>.part/`` and renamed to ``<name>/`` only by
``close()``, after the MCAP footer and ``metadata.yaml`` are written and fsynced: a bag being
written, or one whose writer crashed, never looks complete. ``flush()`` (the recorder calls it
every ``flush_period_s``) writes the chunk in progress and fsyncs, so after a crash (kill -9,
power loss) ``<name>.part/<name>_0.mcap`` holds every message up to the last flush as complete
MCAP records, but no summary, footer or ``metadata.yaml``; the custom data (the scenario notes),
known at the start, is kept beside it in ``<name>.part/custom_data.yaml``. ``recover_bag``
(``tmd-torque bag recover <name>.part``, like ``ros2 bag reindex``) reads the records
sequentially up to the first incomplete one and writes them with the same writer into a new,
complete bag ``<name>/`` with ``metadata.yaml`` rebuilt from them.

Reading (``read_bag``) is rosbags' Reader, which takes a bag directory and also the single-file
``.mcap`` episodes of earlier versions of this package; messages are deserialised with rclpy.
"""

from __future__ import annotations

import importlib
import json
import os
import re
import shutil
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path

import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from mcap.records import Channel as McapChannel
from mcap.records import Message as McapMessage
from mcap.records import Metadata as McapMetadata
from mcap.records import Schema as McapSchema
from mcap.stream_reader import StreamReader
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string

#: rosbag2 Jazzy's metadata version (rosbag2_storage/bag_metadata.hpp)
ROSBAG2_VERSION = 9
METADATA_FILE = "metadata.yaml"
PART_SUFFIX = ".part"
CUSTOM_DATA_FILE = "custom_data.yaml"
MCAP_MAGIC = b"\x89MCAP0\r\n"

# rosbag2_cpp local_message_definition_source.cpp (jazzy): PRIMITIVE_TYPES and the regexes
_PRIMITIVE_TYPES = {
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string",
}
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PACKAGE_TYPENAME_RE = re.compile(r"^([a-zA-Z0-9_]+)/(?:msg/|srv/)?([a-zA-Z0-9_]+)$")
_DELIMITER = "=" * 80 + "\n"
_MAX_RECURSION_DEPTH = 50  # ROSBAG2_CPP_LOCAL_MESSAGE_DEFINITION_SOURCE_MAX_RECURSION_DEPTH
#: what rosbag2 writes as ros_distro (``$ROS_DISTRO``; the PyPI wheels set none: Jazzy's)
ROS_DISTRO = os.environ.get("ROS_DISTRO") or "jazzy"
_ROS_DISTRO_LINE = re.compile(r"^(\s*ros_distro:) rosbags$", re.MULTILINE)


def _with_ros_distro(metadata_yaml: str) -> str:
    """rosbags' metadata YAML with rosbag2's ros_distro (extension 4)."""
    return _ROS_DISTRO_LINE.sub(lambda m: f"{m.group(1)} {ROS_DISTRO}", metadata_yaml, count=1)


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


def _interface_file(type_name: str, ext: str) -> Path:
    m = _PACKAGE_TYPENAME_RE.match(type_name)
    if not m:
        raise BagError(f"not a message type name: {type_name!r}")
    try:
        share = get_package_share_directory(m.group(1))
    except PackageNotFoundError as err:
        raise BagError(f"package {m.group(1)} not found in the ament index") from err
    path = Path(share) / "msg" / f"{m.group(2)}{ext}"
    if not path.is_file():
        raise BagError(f"message definition {path} not found")
    return path


def _msg_dependencies(text: str, package: str) -> list[str]:
    """The types a ``.msg`` text uses, as rosbag2 finds them (``parse_msg_dependencies``: as
    written, ``pkg/Type``; a bare ``Type`` is in ``package``), in std::set (sorted) order."""
    deps = set()
    for m in _MSG_FIELD_TYPE_RE.finditer(text):
        field_type = m.group(1)
        if field_type in _PRIMITIVE_TYPES:
            continue
        deps.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(deps)


def message_definition(type_name: str) -> str:
    """rosbag2's ``ros2msg`` schema text for ``pkg/msg/Type``: a port of
    ``LocalMessageDefinitionSource::get_full_text`` (module docstring), from the ``.msg`` files
    installed in the ament index."""
    seen: set[str] = set()

    def append_recursive(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"reached max recursion depth resolving definition of {type_name}")
        text = _interface_file(name, ".msg").read_text()
        result = text
        for dep in _msg_dependencies(text, _PACKAGE_TYPENAME_RE.match(name).group(1)):
            if dep not in seen:
                seen.add(dep)
                result += "\n" + _DELIMITER + f"MSG: {dep}\n" + append_recursive(dep, depth - 1)
        return result

    return append_recursive(type_name, _MAX_RECURSION_DEPTH)


def type_description_hash(type_name: str) -> str:
    """The RIHS01 type hash of ``pkg/msg/Type`` (what rosbag2 writes as type_description_hash and
    topic_type_hash), from the type description rosidl installs beside the ``.msg``
    (``share/pkg/msg/Type.json``)."""
    path = _interface_file(type_name, ".json")
    try:
        hashes = json.loads(path.read_text())["type_hashes"]
        return next(h["hash_string"] for h in hashes if h["type_name"] == type_name)
    except (ValueError, KeyError, TypeError, StopIteration) as err:
        raise BagError(f"{path}: no type hash for {type_name}") from err


def _qos_time(duration) -> QosTime:
    ns = int(duration.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def to_bag_qos(profile) -> Qos:
    """An rclpy ``QoSProfile`` (or a rosbags ``Qos``) as the rosbags ``Qos`` written to the bag.
    The policy enums have rmw's values in both libraries. rmw reports an infinite duration (the
    graph's offered QoS) as 9223372036 s 854775807 ns, as in rosbag2's bags; an unset one is 0."""
    if isinstance(profile, Qos):
        return profile
    return Qos(
        QosHistory(int(profile.history)), int(profile.depth),
        QosReliability(int(profile.reliability)), QosDurability(int(profile.durability)),
        _qos_time(profile.deadline), _qos_time(profile.lifespan),
        QosLiveliness(int(profile.liveliness)), _qos_time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions))


class _McapStorage(McapWriter):
    """rosbags' MCAP storage writer with rosbag2's channel metadata (extension 1)."""

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        # as rosbags' add_connection, plus topic_type_hash (rosbag2 MCAPStorage::create_topic)
        metadata = BytesIO()
        for key, value in (("offered_qos_profiles", offered_qos_profiles),
                           ("topic_type_hash", connection.digest)):
            write_string(metadata, key)
            write_string(metadata, value)
        self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                     connection.ext.serialization_format, metadata.getvalue()))
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _with_ros_distro(metadata))

    def flush(self) -> None:
        """Write the chunk in progress (if it holds messages) and fsync (extension 3)."""
        if self.chunk.msgs:
            self.close_chunk()
        self.bio.flush()
        os.fsync(self.bio.fileno())


class _Rosbag2Writer(Writer):
    """rosbags' rosbag2 writer with ``_McapStorage`` and rosbag2's storage file name
    ``<name>_0.mcap`` in a directory that may be named otherwise (extension 2)."""

    STORAGE_PLUGINS = {StoragePlugin.MCAP: _McapStorage}

    def __init__(self, path: Path, storage_file_name: str) -> None:
        super().__init__(path, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP)
        self.storage_file_name = storage_file_name

    def open(self) -> None:
        super().open()
        target = self.path / self.storage_file_name
        self.storage.path.rename(target)  # the open file keeps its handle
        self.storage.path = target

    def close(self) -> None:
        super().close()
        tmp = self.metapath.with_suffix(".yaml.distro")
        tmp.write_text(_with_ros_distro(self.metapath.read_text()), "utf8")
        tmp.replace(self.metapath)


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@dataclass
class _Topic:
    connection: Connection
    type_name: str


class BagWriter:
    """Write a rosbag2 bag directory ``path`` (MCAP storage; module docstring): messages go to
    ``<path>.part/`` until ``close()`` renames it to ``path``.

    Each topic is registered once, with ``add_topic`` (the type, the QoS its publishers offer,
    optionally the schema text and type hash) or on its first message (no recorded QoS). Raises
    FileNotFoundError if the parent folder is missing and BagError if ``path`` or the ``.part``
    directory (a crashed recording: recover or remove it) exists, or ``path`` ends in ``.mcap``
    (a bag is a directory). ``part_suffix`` lets ``recover_bag`` write beside a ``.part``."""

    def __init__(self, path: str | os.PathLike, *, part_suffix: str = PART_SUFFIX) -> None:
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise FileNotFoundError(f"folder {self.path.parent} does not exist")
        if self.path.suffix == ".mcap":
            raise BagError(f"{self.path}: a rosbag2 bag is a directory; give its name without "
                           f".mcap (the storage file inside is <name>_0.mcap)")
        if self.path.exists():
            raise BagError(f"bag {self.path} exists already, not overwriting")
        self.part = self.path.with_name(self.path.name + part_suffix)
        if self.part.exists():
            raise BagError(f"{self.part} exists: an interrupted recording? recover it with "
                           f"'tmd-torque bag recover {self.part}' or remove it")
        self.storage_file = f"{self.path.name}_0.mcap"
        self._writer = _Rosbag2Writer(self.part, self.storage_file)
        self._writer.open()
        _fsync_path(self.part.parent)
        self._topics: dict[str, _Topic] = {}
        self._closed = False
        self.count = 0

    def add_topic(self, topic: str, type_name: str, offered_qos: Sequence = (), *,
                  type_hash: str | None = None, msgdef: str | None = None) -> None:
        """Register ``topic`` with its type, the QoS profiles its publishers offer (rclpy
        ``QoSProfile`` or rosbags ``Qos``, one per publisher as rosbag2 records them) and,
        by default, the installed type's schema text and RIHS01 hash."""
        if topic in self._topics:
            raise BagError(f"topic {topic} is registered already")
        if msgdef is None:
            msgdef = message_definition(type_name)
        conn = self._writer.add_connection(
            topic, type_name, msgdef=msgdef, rihs01=type_hash or type_description_hash(type_name),
            serialization_format="cdr", offered_qos_profiles=[to_bag_qos(q) for q in offered_qos])
        self._topics[topic] = _Topic(conn, type_name)

    def has_topic(self, topic: str) -> bool:
        return topic in self._topics

    def write(self, topic: str, msg, t_ns: int) -> None:
        """Write an rclpy message (serialised here) on ``topic`` at log time ``t_ns`` (ns)."""
        self.write_serialized(topic, type_name_of(msg), serialize_message(msg), t_ns)

    def write_serialized(self, topic: str, type_name: str, data: bytes, t_ns: int) -> None:
        """Write an already CDR-serialised message (e.g. from a raw subscription)."""
        if topic not in self._topics:
            self.add_topic(topic, type_name)
        entry = self._topics[topic]
        if entry.type_name != type_name:
            raise BagError(f"topic {topic} carries {entry.type_name}, not {type_name}")
        self._writer.write(entry.connection, int(t_ns), bytes(data))
        self.count += 1

    def set_custom_data(self, data: dict[str, str]) -> None:
        """Set ``custom_data`` entries of the metadata (strings); they are also kept in
        ``<path>.part/custom_data.yaml`` at once, so that a recovered bag has them."""
        for key, value in data.items():
            self._writer.set_custom_data(str(key), str(value))
        tmp = self.part / (CUSTOM_DATA_FILE + ".tmp")
        with open(tmp, "w", encoding="utf-8") as f:
            yaml.safe_dump(dict(self._writer.custom_data), f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.part / CUSTOM_DATA_FILE)

    def flush(self) -> None:
        """Write the chunk in progress and fsync: everything written so far survives a crash
        of this process (readable after ``recover_bag``)."""
        if not self._closed:
            self._writer.storage.flush()

    def close(self) -> None:
        """Finish the MCAP file and ``metadata.yaml`` (rosbags), fsync them, rename the
        directory to ``path``."""
        if self._closed:
            return
        self._closed = True
        self._writer.close()
        (self.part / CUSTOM_DATA_FILE).unlink(missing_ok=True)
        for name in (self.storage_file, METADATA_FILE):
            _fsync_path(self.part / name)
        _fsync_path(self.part)
        os.rename(self.part, self.path)
        _fsync_path(self.path.parent)

    def abort(self) -> None:
        """Stop without a bag: the ``.part`` directory is removed."""
        if self._closed:
            return
        self._closed = True
        self._writer.abort()
        shutil.rmtree(self.part, ignore_errors=True)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:  # leave nothing that looks like a bag
            self.abort()


def _check_finished(path: Path) -> None:
    """BagError unless ``path`` is a finished bag: a directory with ``metadata.yaml``, or a
    single ``.mcap`` file (earlier versions) that ends with the MCAP magic."""
    hint = f"recover it with: tmd-torque bag recover {path}"
    if path.is_dir():
        if not (path / METADATA_FILE).is_file():
            raise BagError(f"{path}: not a finished rosbag2 bag (no {METADATA_FILE}: an "
                           f"interrupted recording?); {hint}")
        return
    if path.suffix != ".mcap":
        raise BagError(f"{path}: not a bag (a rosbag2 directory or an .mcap file); if it is "
                       f"an interrupted recording, {hint}")
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        size = f.tell()
        f.seek(max(0, size - len(MCAP_MAGIC)))
        if size < 2 * len(MCAP_MAGIC) or f.read() != MCAP_MAGIC:
            raise BagError(f"{path}: not a finished MCAP bag (no footer: an interrupted "
                           f"recording?); {hint}")


def bag_info(path: str | os.PathLike) -> dict:
    """The ``rosbag2_bagfile_information`` of a bag directory's ``metadata.yaml``."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"bag {path} not found")
    _check_finished(path)
    if not path.is_dir():
        raise BagError(f"{path}: a single MCAP file has no {METADATA_FILE}")
    try:
        return yaml.safe_load((path / METADATA_FILE).read_text())["rosbag2_bagfile_information"]
    except (yaml.YAMLError, KeyError, TypeError) as err:
        raise BagError(f"{path / METADATA_FILE}: not rosbag2 metadata ({err})") from err


def read_custom_data(path: str | os.PathLike) -> dict[str, str]:
    """The ``custom_data`` of a bag (e.g. the recorder's ``scenario.*`` notes); {} if none."""
    return dict(bag_info(path).get("custom_data") or {})


@dataclass(frozen=True)
class BagMessage:
    topic: str
    type_name: str
    t_ns: int
    msg: object


def read_bag(path: str | os.PathLike, topics: list[str] | None = None) -> Iterator[BagMessage]:
    """Messages of a bag (a rosbag2 directory, or a single ``.mcap`` file of earlier versions)
    in log-time order, read with rosbags and deserialised with rclpy."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"bag {path} not found")
    _check_finished(path)
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if topics is None or c.topic in topics]
            classes = {}
            for c in conns:
                if c.ext.serialization_format != "cdr":
                    raise BagError(f"{path}: topic {c.topic} is not CDR")
                classes[c.id] = message_class(c.msgtype)
            if not conns:  # rosbags reads every connection for an empty list
                return
            for conn, t_ns, data in reader.messages(connections=conns):
                yield BagMessage(conn.topic, conn.msgtype, t_ns,
                                 deserialize_message(data, classes[conn.id]))
    except BagError:
        raise
    except Exception as err:  # rosbags and rclpy raise their own types for corrupt files
        raise BagError(f"{path}: not a readable bag ({type(err).__name__}: {err})") from err


@dataclass(frozen=True)
class RecoverReport:
    """What ``recover_bag`` found: messages copied, whether the source ended mid-record (and
    why), and the output bag."""

    output: Path
    messages: int
    channels: int
    metadata: int
    truncated: bool
    reason: str


def default_recovered_path(src: Path) -> Path:
    """``episode.part`` (a crashed recording) -> ``episode``; ``episode.mcap.part`` (the single
    file of earlier versions) -> ``episode``; anything else -> ``<name>.recovered``."""
    name = src.name
    for suffix in (".mcap.part", PART_SUFFIX):
        if name.endswith(suffix) and len(name) > len(suffix):
            return src.with_name(name[: -len(suffix)])
    stem = name[: -len(".mcap")] if name.endswith(".mcap") else name
    return src.with_name(stem + ".recovered")


def _storage_file_of(src: Path) -> Path:
    if src.is_file():
        return src
    files = sorted(src.glob("*.mcap"))
    if len(files) != 1:
        raise BagError(f"{src}: expected one .mcap storage file, found {len(files)}")
    return files[0]


def _channel_metadata(rec: McapChannel) -> dict[str, str]:
    return {str(k): str(v) for k, v in dict(rec.metadata).items()}


def recover_bag(src: str | os.PathLike, dst: str | os.PathLike | None = None) -> RecoverReport:
    """Copy every complete record of a possibly truncated recording (a crashed ``<name>.part``
    directory, or a single MCAP file) into a new, finished bag directory (module docstring).

    Schemas, channels (QoS and type hash from their metadata) and messages (times) keep their
    content; ``metadata.yaml``, the summary and the footer are written new; the custom data comes
    from ``custom_data.yaml`` beside the storage file (and from the MCAP metadata records of
    earlier versions' files, as ``<record>.<key>``). The output appears atomically (written to
    ``<dst>.recovering``, renamed); ``dst`` must not exist. Raises BagError for a source that is
    not MCAP at all."""
    src = Path(src)
    if not src.exists():
        raise FileNotFoundError(f"bag {src} not found")
    storage = _storage_file_of(src)
    dst = Path(dst) if dst else default_recovered_path(src)
    if dst.resolve() == src.resolve():
        raise BagError(f"recover: output {dst} is the input")
    with open(storage, "rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(f"{storage}: not an MCAP file (no magic)")
    custom: dict[str, str] = {}
    sidecar = src / CUSTOM_DATA_FILE if src.is_dir() else None
    if sidecar is not None and sidecar.is_file():
        custom.update({str(k): str(v)
                       for k, v in (yaml.safe_load(sidecar.read_text()) or {}).items()})
    writer = BagWriter(dst, part_suffix=".recovering")
    try:
        schemas: dict[int, McapSchema] = {}
        channels: dict[int, tuple[str, str]] = {}  # channel id -> (topic, type)
        n_msgs = n_meta = 0
        truncated, reason = False, "complete"
        with open(storage, "rb") as fin:
            try:
                for rec in StreamReader(fin, record_size_limit=2**31).records:
                    if isinstance(rec, McapSchema):
                        schemas.setdefault(rec.id, rec)
                    elif isinstance(rec, McapChannel):
                        if rec.id in channels or rec.schema_id not in schemas:
                            continue
                        schema = schemas[rec.schema_id]
                        meta = _channel_metadata(rec)
                        if not writer.has_topic(rec.topic):
                            writer.add_topic(
                                rec.topic, schema.name,
                                parse_qos(meta.get("offered_qos_profiles", "")),
                                type_hash=meta.get("topic_type_hash") or None,
                                msgdef=schema.data.decode())
                        channels[rec.id] = (rec.topic, schema.name)
                    elif isinstance(rec, McapMessage):
                        if rec.channel_id in channels:
                            topic, type_name = channels[rec.channel_id]
                            writer.write_serialized(topic, type_name, rec.data, rec.log_time)
                            n_msgs += 1
                    elif isinstance(rec, McapMetadata) and rec.name != "rosbag2":
                        custom.update({f"{rec.name}.{k}": str(v)
                                       for k, v in dict(rec.metadata).items()})
                        n_meta += 1
            except BagError:
                raise
            except Exception as err:  # noqa: BLE001 - any error ends the usable data
                # the end of a crashed recording: an incomplete record (mcap's EndOfFile), a
                # chunk cut short, a record length past the end
                truncated, reason = True, f"{type(err).__name__}: {err}"
        if custom:
            writer.set_custom_data(custom)
        writer.close()
    except BaseException:
        writer.abort()
        raise
    return RecoverReport(dst, n_msgs, len(channels), n_meta, truncated, reason)
