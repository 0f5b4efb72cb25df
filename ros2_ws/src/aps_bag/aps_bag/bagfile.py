"""rosbag2 bag directories with MCAP storage: writing, reading, recovery.

A bag is a directory holding ``metadata.yaml`` (rosbag2 format version 9) and one ``.mcap``
file (profile ``ros2``, schema encoding ``ros2msg``, message encoding ``cdr``), as
``ros2 bag record -s mcap`` writes it. :class:`BagWriter` controls chunking itself: a chunk is
closed and flushed to the OS every ``chunk_bytes`` of message data (and whenever
:meth:`BagWriter.flush` is called), so a writer killed with SIGKILL leaves a file whose complete
chunks are readable; :func:`reindex` recovers those and rebuilds ``metadata.yaml``.

:class:`BagReader` reads bags written here, bags written by rosbag2 (any metadata version from
4 on) and bare ``.mcap`` files, including truncated ones (complete chunks only).
"""

from __future__ import annotations

import io
import os
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from . import msgdefs
from .integrity import ClampedFile, Layout, McapCorrupt, check_mcap

METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
STORAGE_ID = "mcap"
SERIALIZATION = "cdr"
ROS_DISTRO = os.environ.get("ROS_DISTRO", "jazzy")
LIBRARY = "aps_bag 0.1.0"
DEFAULT_CHUNK_BYTES = 64 * 1024
#: The first bytes of every MCAP file (spec: magic).
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: DDS's "infinite" duration as rmw reports it (what rosbag2 records for unset durations).
INFINITE = {"sec": 9223372036, "nsec": 854775807}


class BagError(RuntimeError):
    """A bag cannot be written or read."""


# ----- QoS profiles as rosbag2 stores them --------------------------------------------------
def _duration(d: Any) -> dict[str, int]:
    ns = int(d.nanoseconds) if hasattr(d, "nanoseconds") else int(d)
    if ns <= 0:  # rmw "unspecified": DDS treats it as infinite, which rosbag2 records
        return dict(INFINITE)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_dict(profile: Any) -> dict[str, Any]:
    """An rclpy ``QoSProfile`` as one entry of rosbag2 v9 ``offered_qos_profiles``."""
    def name(policy: Any) -> str:
        return policy.name.lower()

    return {
        "history": name(profile.history),
        "depth": int(profile.depth),
        "reliability": name(profile.reliability),
        "durability": name(profile.durability),
        "deadline": _duration(profile.deadline),
        "lifespan": _duration(profile.lifespan),
        "liveliness": name(profile.liveliness),
        "liveliness_lease_duration": _duration(profile.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def qos_string(profiles: list[dict[str, Any]]) -> str:
    """``offered_qos_profiles`` as the YAML string MCAP channel metadata carries."""
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False).strip() \
        if profiles else ""


def parse_qos(value: Any) -> list[dict[str, Any]]:
    """``offered_qos_profiles`` from any metadata version (string or list, enum names or
    numbers) as a list of dicts with lower-case names."""
    if not value:
        return []
    from aps_offline.system import ConfigError, parse_yaml

    try:
        items = parse_yaml(value, "offered_qos_profiles") if isinstance(value, str) else value
    except ConfigError as exc:
        raise BagError(f"offered_qos_profiles: {exc.problem}") from None
    if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
        raise BagError("offered_qos_profiles: must be a list of QoS mappings")
    numbers = {
        "history": ["system_default", "keep_last", "keep_all", "unknown"],
        "reliability": ["system_default", "reliable", "best_effort", "unknown",
                        "best_available"],
        "durability": ["system_default", "transient_local", "volatile", "unknown",
                       "best_available"],
        "liveliness": ["system_default", "automatic", "manual_by_node", "manual_by_topic",
                       "unknown", "best_available"],
    }
    out = []
    for item in items or []:
        d = dict(item)
        for key, names in numbers.items():
            v = d.get(key)
            if isinstance(v, int):
                d[key] = names[v] if 0 <= v < len(names) else "unknown"
            elif isinstance(v, str):
                d[key] = v.lower()
        out.append(d)
    return out


# ----- writing --------------------------------------------------------------------------------
@dataclass
class TopicRecord:
    """A topic of a bag: type, offered QoS, hash and how many messages it holds."""

    name: str
    type: str
    qos: list[dict[str, Any]] = field(default_factory=list)
    type_hash: str = ""
    serialization_format: str = SERIALIZATION
    count: int = 0
    channel_id: int | None = None


class BagWriter:
    """Write a rosbag2 bag directory (``metadata.yaml`` + ``<name>_0.mcap``).

    Topics are declared with :meth:`add_topic`; a topic's MCAP channel is created when its
    first message is written (so its offered QoS can be learnt from discovery first, as
    rosbag2 does) or at :meth:`close` for topics without messages.
    """

    def __init__(self, path: str | Path, *, chunk_bytes: int = DEFAULT_CHUNK_BYTES,
                 compression: str = "zstd", overwrite: bool = False,
                 custom_data: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        if self.path.exists() and any(self.path.iterdir()):
            if not overwrite:
                raise BagError(f"{self.path} exists and is not empty")
            for f in self.path.iterdir():
                if f.is_file() and (f.suffix == ".mcap" or f.name == METADATA_FILE
                                    or f.name.endswith(".mcap.truncated")):
                    f.unlink()
                else:
                    raise BagError(f"{self.path} holds {f.name}: not overwriting a non-bag")
        self.path.mkdir(parents=True, exist_ok=True)
        self.file = self.path / f"{self.path.name}_0.mcap"
        self.chunk_bytes = int(chunk_bytes)
        self.custom_data = dict(custom_data or {})
        self.topics: dict[str, TopicRecord] = {}
        self._schemas: dict[str, int] = {}
        self._stream = open_new(self.file)  # closed in close()
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}.get(compression)
        if comp is None:
            raise BagError(f"compression must be zstd, lz4 or none, not {compression!r}")
        self.compression = "" if comp == CompressionType.NONE else compression
        # Chunks are closed by flush() only: chunk_size beyond any possible buffer.
        self._mcap = McapWriter(self._stream, chunk_size=2**62, compression=comp)
        self._mcap.start(profile="ros2", library=LIBRARY)
        self._pending = 0
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.closed = False

    def add_topic(self, name: str, msgtype: str, qos: list[dict[str, Any]] | None = None,
                  type_hash: str | None = None) -> TopicRecord:
        """Declare a topic (type resolved now, so an unknown type fails early)."""
        msgtype = msgdefs.normalize(msgtype)
        msgdefs.message_definition(msgtype)
        rec = TopicRecord(name, msgtype, list(qos or []),
                          type_hash or msgdefs.type_hash(msgtype))
        self.topics[name] = rec
        return rec

    def set_qos(self, name: str, qos: list[dict[str, Any]]) -> None:
        """Set a topic's offered QoS profiles (its channel metadata is fixed once created)."""
        self.topics[name].qos = list(qos)

    def _channel(self, rec: TopicRecord) -> int:
        if rec.channel_id is None:
            sid = self._schemas.get(rec.type)
            if sid is None:
                sid = self._mcap.register_schema(
                    rec.type, "ros2msg", msgdefs.message_definition(rec.type).encode())
                self._schemas[rec.type] = sid
            rec.channel_id = self._mcap.register_channel(
                rec.name, SERIALIZATION, sid,
                {"offered_qos_profiles": qos_string(rec.qos), "topic_type_hash": rec.type_hash})
        return rec.channel_id

    def write(self, topic: str, log_time_ns: int, data: bytes,
              publish_time_ns: int | None = None) -> None:
        """Append one serialized message (``log_time_ns``: the bag's time axis)."""
        rec = self.topics[topic]
        cid = self._channel(rec)
        rec.count += 1
        self._mcap.add_message(cid, int(log_time_ns), bytes(data),
                               int(log_time_ns if publish_time_ns is None else publish_time_ns),
                               sequence=rec.count)
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns,
                                                                        log_time_ns)
        self.end_ns = log_time_ns if self.end_ns is None else max(self.end_ns, log_time_ns)
        self._pending += len(data) + 31
        if self._pending >= self.chunk_bytes:
            self.flush()

    def flush(self) -> None:
        """Close the current chunk and hand everything written so far to the OS (nothing
        once the bag is finished)."""
        if self._pending and not self.closed:
            self._mcap.flush()
            self._pending = 0

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.count for t in self.topics.values())

    def metadata(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` of the bag as written so far."""
        return build_metadata(self.file.name, list(self.topics.values()), self.start_ns,
                              self.end_ns, self.compression, self.custom_data)

    def close(self) -> dict[str, Any]:
        """Finish the MCAP file (summary, indexes) and write ``metadata.yaml``."""
        if self.closed:
            return self.metadata()
        for rec in self.topics.values():
            self._channel(rec)
        meta = self.metadata()
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": yaml.safe_dump(
            meta, sort_keys=False)})
        self._mcap.finish()
        self._stream.close()
        write_metadata(self.path, meta)
        self.closed = True
        return meta


def build_metadata(file_name: str, topics: list[TopicRecord], start_ns: int | None,
                   end_ns: int | None, compression: str = "",
                   custom_data: dict[str, str] | None = None) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` (version 9) for one storage file."""
    start = 0 if start_ns is None else int(start_ns)
    duration = 0 if end_ns is None else int(end_ns) - start
    count = sum(t.count for t in topics)
    return {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE_ID,
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.type,
                                "serialization_format": t.serialization_format,
                                "offered_qos_profiles": list(t.qos),
                                "type_description_hash": t.type_hash},
             "message_count": t.count}
            for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }


def write_metadata(bag: Path, info: dict[str, Any]) -> Path:
    """Write ``metadata.yaml`` atomically (temporary file, then rename)."""
    out = Path(bag) / METADATA_FILE
    tmp = out.with_suffix(".yaml.tmp")
    with open_new(tmp) as f:
        f.write(yaml.safe_dump({"rosbag2_bagfile_information": info},
                               sort_keys=False).encode())
    tmp.replace(out)
    return out


def open_new(path: Path, mode: int = 0o600):
    """A new file at ``path`` for binary writing: a stale file or a planted symlink there is
    removed (never followed) and the file created with O_EXCL|O_NOFOLLOW, mode 0600."""
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, mode)
    return os.fdopen(fd, "wb")


# ----- reading --------------------------------------------------------------------------------
@dataclass
class BagMessage:
    """One message of a bag (serialized)."""

    topic: str
    type: str
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class Scan:
    """What a record-by-record scan of an MCAP file recovered."""

    header_profile: str = ""
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    complete: bool = False
    error: str = ""
    readable_bytes: int = 0


def scan_mcap(path: str | Path, checked: bool = False) -> Scan:
    """Read an MCAP file record by record, keeping everything up to the first missing byte:
    a complete file yields all its messages, a truncated one (writer killed) the messages of
    its complete chunks. The file is first checked by :func:`check_mcap_file` (sizes, CRCs:
    a damaged chunk is a BagError, never decoded) unless ``checked``."""
    out = Scan()
    if not checked:
        with open(path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
        if len(head) < len(MCAP_MAGIC) and MCAP_MAGIC.startswith(head):
            return out  # a file whose writer has not flushed its magic yet: nothing to read
        check_mcap_file(Path(path))
    with open(path, "rb") as f:
        data = f.read()
    stream = io.BytesIO(data)
    reader = StreamReader(stream, skip_magic=False, emit_chunks=False, validate_crcs=True)
    try:
        for rec in reader.records:
            if isinstance(rec, Schema):
                out.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                out.channels[rec.id] = rec
            elif isinstance(rec, Message):
                out.messages.append(rec)
            elif isinstance(rec, Footer):
                out.complete = True
            elif hasattr(rec, "profile"):
                out.header_profile = rec.profile
            out.readable_bytes = stream.tell()
    except (McapError, EOFError, struct.error, ValueError, OSError, KeyError) as exc:
        out.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return out


def load_metadata(bag: str | Path) -> dict[str, Any] | None:
    """The ``rosbag2_bagfile_information`` of a bag directory (None if it has no
    ``metadata.yaml``); a file that is not valid metadata is a one-line :class:`BagError`."""
    from aps_offline.system import ConfigError, parse_yaml, read_capped

    f = Path(bag) / METADATA_FILE
    if not f.is_file():
        return None
    try:
        text, src = read_capped(f)
        doc = parse_yaml(text, src)
    except ConfigError as exc:
        raise BagError(f"{f}: {exc.problem}") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{f}: no rosbag2_bagfile_information mapping")
    check_metadata(info, str(f))
    return info


def check_metadata(info: dict[str, Any], where: str) -> None:
    """Refuse metadata whose fields the readers use have the wrong shape (one line naming the
    field), so that a damaged ``metadata.yaml`` never ends in a traceback."""
    def bad(field_name: str, problem: str) -> BagError:
        return BagError(f"{where}: {field_name}: {problem}")

    def is_int(v: object) -> bool:
        return isinstance(v, int) and not isinstance(v, bool)

    sid = info.get("storage_identifier", STORAGE_ID)
    if not isinstance(sid, str):
        raise bad("storage_identifier", "must be a string")
    for key, sub in (("starting_time", "nanoseconds_since_epoch"), ("duration", "nanoseconds")):
        v = info.get(key)
        if v is not None and not (isinstance(v, dict) and is_int(v.get(sub))):
            raise bad(f"{key}.{sub}", "must be an integer")
    paths = info.get("relative_file_paths", [])
    if not isinstance(paths, list) or not all(
            isinstance(x, str) and x and not Path(x).is_absolute() and ".." not in Path(x).parts
            for x in paths):
        raise bad("relative_file_paths", "must be a list of paths inside the bag directory")
    custom = info.get("custom_data")
    if custom is not None and not (isinstance(custom, dict) and all(
            isinstance(k, str) and isinstance(v, str) for k, v in custom.items())):
        raise bad("custom_data", "must be a mapping of strings to strings")
    topics = info.get("topics_with_message_count", [])
    if not isinstance(topics, list):
        raise bad("topics_with_message_count", "must be a list")
    for i, t in enumerate(topics):
        tm = t.get("topic_metadata") if isinstance(t, dict) else None
        if not isinstance(tm, dict) or not all(isinstance(tm.get(k), str)
                                               for k in ("name", "type")):
            raise bad(f"topics_with_message_count[{i}].topic_metadata",
                      "must be a mapping with string name and type")
        if not is_int(t.get("message_count", 0)) or t.get("message_count", 0) < 0:
            raise bad(f"topics_with_message_count[{i}].message_count",
                      "must be an integer >= 0")
        qos = tm.get("offered_qos_profiles")
        if qos is not None and not isinstance(qos, (str, list)):
            raise bad(f"topics_with_message_count[{i}].offered_qos_profiles",
                      "must be a string or a list")
        for k in ("type_description_hash", "serialization_format"):
            if tm.get(k) is not None and not isinstance(tm.get(k), str):
                raise bad(f"topics_with_message_count[{i}].topic_metadata.{k}",
                          "must be a string")


def check_mcap_file(f: Path) -> Layout:
    """Refuse a file that is not an MCAP file (random bytes, a text file: it would otherwise
    read as an empty, "truncated" bag) or whose records are damaged or hostile (a chunk CRC
    mismatch, a size claim beyond the file or the limits): :mod:`aps_bag.integrity`."""
    try:
        return check_mcap(f)
    except OSError as exc:
        raise BagError(f"{f}: cannot read ({exc.strerror})") from None
    except McapCorrupt as exc:
        raise BagError(f"{f}: {exc}") from None


def inside(bag: Path, f: Path) -> bool:
    """Whether ``f``, symlinks resolved, is a file inside the bag directory ``bag``."""
    try:
        return f.resolve().is_relative_to(bag.resolve()) and f.resolve() != bag.resolve()
    except (OSError, RuntimeError):
        return False


def _bag_files(bag: Path, names: list[str] | None = None) -> list[Path]:
    """The storage files of a bag directory (metadata's relative_file_paths, else every
    ``*.mcap``), each refused if it resolves outside the directory (a planted symlink)."""
    files = [bag / p for p in names] if names else []
    if not (files and all(f.is_file() for f in files)):
        files = sorted(bag.glob("*.mcap"))
    for f in files:
        if not inside(bag, f):
            raise BagError(f"{f}: resolves outside the bag directory {bag} (a symlink?)")
    return files


class BagReader:
    """Read a bag directory or a single ``.mcap`` file (metadata.yaml optional)."""

    def __init__(self, bag: str | Path) -> None:
        self.path = Path(bag)
        if not self.path.exists():
            raise BagError(f"{self.path}: no such bag")
        self.metadata = load_metadata(self.path) if self.path.is_dir() else None
        if self.metadata is not None and self.metadata.get("storage_identifier") != STORAGE_ID:
            raise BagError(f"{self.path}: storage {self.metadata.get('storage_identifier')!r} "
                           "is not supported (mcap only)")
        self.files = self._files()
        if not self.files:
            raise BagError(f"{self.path}: no .mcap file")
        self.layouts = {f: check_mcap_file(f) for f in self.files}
        self.truncated: list[Path] = []
        self._scans: dict[Path, Scan] = {}
        self.topics: dict[str, TopicRecord] = self._topics()

    def _files(self) -> list[Path]:
        if self.path.is_file():
            return [self.path]
        return _bag_files(self.path, (self.metadata or {}).get("relative_file_paths"))

    def _summary(self, f: Path):
        """The file's MCAP summary, or None for a file without one (truncated); a summary
        whose chunk indexes point anywhere but at the chunks the check found is a BagError
        (the seeking reader would decode whatever is there)."""
        with ClampedFile(f) as s:
            try:
                summary = make_reader(s).get_summary()
            except (McapError, EOFError, struct.error, ValueError, KeyError, OSError):
                return None
        if summary is None:
            return None
        chunks = self.layouts[f].chunks
        for ci in summary.chunk_indexes:
            if chunks.get(ci.chunk_start_offset) is None or \
                    ci.chunk_length != chunks[ci.chunk_start_offset] + 9:
                raise BagError(f"{f}: the summary's chunk index points at byte "
                               f"{ci.chunk_start_offset}, where no such chunk is: the bag is "
                               "corrupt")
        for cid, ch in summary.channels.items():
            if ch.schema_id and ch.schema_id not in summary.schemas:
                raise BagError(f"{f}: channel {cid} names schema {ch.schema_id}, which the "
                               "summary does not hold: the bag is corrupt")
        return summary

    def _scan(self, f: Path) -> Scan:
        if f not in self._scans:
            self._scans[f] = scan_mcap(f, checked=True)
        return self._scans[f]

    def _topics(self) -> dict[str, TopicRecord]:
        topics: dict[str, TopicRecord] = {}
        counts: dict[str, int] = {}
        if self.metadata is not None:  # metadata.yaml: authoritative for types, QoS, hashes
            for t in self.metadata.get("topics_with_message_count", []):
                tm = t["topic_metadata"]
                topics[tm["name"]] = TopicRecord(
                    tm["name"], tm["type"], parse_qos(tm.get("offered_qos_profiles")),
                    tm.get("type_description_hash", ""),
                    tm.get("serialization_format", SERIALIZATION))
        for f in self.files:
            summary = self._summary(f)
            if summary is None:
                self.truncated.append(f)
                scan = self._scan(f)
                channels, schemas = scan.channels, scan.schemas
                per_channel: dict[int, int] = {}
                for m in scan.messages:
                    per_channel[m.channel_id] = per_channel.get(m.channel_id, 0) + 1
            else:
                channels, schemas = summary.channels, summary.schemas
                per_channel = dict(summary.statistics.channel_message_counts) \
                    if summary.statistics else {}
            for cid, ch in channels.items():
                sch = schemas.get(ch.schema_id)
                rec = topics.setdefault(ch.topic, TopicRecord(ch.topic, sch.name if sch else ""))
                rec.qos = rec.qos or parse_qos(ch.metadata.get("offered_qos_profiles", ""))
                rec.type_hash = rec.type_hash or ch.metadata.get("topic_type_hash", "")
                counts[ch.topic] = counts.get(ch.topic, 0) + per_channel.get(cid, 0)
        for rec in topics.values():  # counts: what the storage files actually hold
            rec.count = counts.get(rec.name, 0)
        return topics

    @property
    def message_count(self) -> int:
        """Messages in the storage files (what can actually be read)."""
        return sum(t.count for t in self.topics.values())

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Messages in log-time order (ties in recorded order), optionally of some topics."""
        wanted = set(topics) if topics is not None else None
        for f in self.files:
            if f in self.truncated:
                scan = self._scan(f)
                msgs = sorted(scan.messages, key=lambda m: m.log_time)  # stable
                for m in msgs:
                    ch = scan.channels.get(m.channel_id)
                    if ch is None or (wanted is not None and ch.topic not in wanted):
                        continue
                    sch = scan.schemas.get(ch.schema_id)
                    yield BagMessage(ch.topic, sch.name if sch else "", m.log_time,
                                     m.publish_time, bytes(m.data))
                continue
            with ClampedFile(f) as s:
                reader = make_reader(s)
                try:
                    for sch, ch, m in reader.iter_messages(
                            topics=list(wanted) if wanted is not None else None,
                            log_time_order=True):
                        yield BagMessage(ch.topic, sch.name if sch else "", m.log_time,
                                         m.publish_time, bytes(m.data))
                except (McapError, EOFError, struct.error, ValueError, KeyError,
                        OSError) as exc:
                    raise BagError(f"{f}: damaged records ({type(exc).__name__}): the bag is "
                                   "corrupt") from None

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """Messages with their decoded content (``mcap_ros2`` dynamic decoder, no ROS types
        needed)."""
        from mcap_ros2.decoder import DecoderFactory

        factory = DecoderFactory()
        decoders: dict[str, Any] = {}
        for m in self.messages(topics):
            dec = decoders.get(m.type)
            try:
                if dec is None:
                    schema = Schema(id=len(decoders) + 1, name=m.type, encoding="ros2msg",
                                    data=self._definition(m.type).encode())
                    dec = factory.decoder_for(SERIALIZATION, schema)
                    decoders[m.type] = dec
                value = dec(m.data)
            except BagError:
                raise
            except Exception as exc:  # noqa: BLE001 - whatever the CDR decoder raises on bad bytes
                raise BagError(f"{self.path}: a {m.topic[:80]} message at log time "
                               f"{m.log_time} does not decode with its schema "
                               f"({type(exc).__name__}): the bag is corrupt") from None
            yield m, value

    def schema_is_installed(self, msgtype: str) -> bool:
        """True if the bag's schema of ``msgtype`` is the installed definition (messages of
        an older format decode with the bag's own schema, but cannot be replayed raw)."""
        def fields(text: str) -> list[str]:
            # Bags of before the rosbag2-style short names say ``MSG: pkg/msg/Type``.
            out = [ln.split("#")[0].strip() for ln in text.splitlines()]
            return [f"MSG: {msgdefs.short_name(ln.removeprefix('MSG:'))}"
                    if ln.startswith("MSG:") else ln for ln in out if ln]
        try:
            installed = msgdefs.message_definition(msgtype)
        except (ValueError, OSError):
            return False
        return fields(self._definition(msgtype)) == fields(installed)

    def definition(self, msgtype: str) -> str:
        """The complete ``ros2msg`` definition of ``msgtype`` as the bag stores it (else the
        installed one)."""
        return self._definition(msgtype)

    def _definition(self, msgtype: str) -> str:
        for f in self.files:
            if f in self.truncated:
                schemas = self._scan(f).schemas.values()
            else:
                summary = self._summary(f)
                schemas = summary.schemas.values() if summary else []
            for sch in schemas:
                if sch.name == msgtype and sch.encoding == "ros2msg":
                    return sch.data.decode()
        return msgdefs.message_definition(msgtype)

    def time_range(self) -> tuple[int, int]:
        """(first, last) log time in ns, from metadata.yaml or the files."""
        st, du = (self.metadata or {}).get("starting_time"), (self.metadata or {}).get("duration")
        if self.metadata is not None and not self.truncated and isinstance(st, dict) \
                and isinstance(du, dict):  # shapes checked by check_metadata when present
            start = int(st["nanoseconds_since_epoch"])
            return start, start + int(du["nanoseconds"])
        times = [m.log_time for m in self.messages()]
        return (min(times), max(times)) if times else (0, 0)


# ----- recovery ----------------------------------------------------------------------------
def reindex(bag: str | Path, repair: bool = True) -> dict[str, Any]:
    """Rebuild ``metadata.yaml`` of a bag directory from its ``.mcap`` file(s).

    A file without a valid summary (writer killed) is scanned record by record; with
    ``repair`` (default) it is rewritten with the messages of its complete chunks plus a
    proper summary and index, so every MCAP reader opens it; the original bytes are kept as
    ``<file>.truncated``. Returns the new metadata.
    """
    bag = Path(bag)
    files = _bag_files(bag)
    if not files:
        raise BagError(f"{bag}: no .mcap file to reindex")
    for f in files:
        check_mcap_file(f)
    old = None
    try:
        old = load_metadata(bag)
    except (BagError, yaml.YAMLError):
        old = None
    old_topics = {t["topic_metadata"]["name"]: t["topic_metadata"]
                  for t in (old or {}).get("topics_with_message_count", [])}
    topics: dict[str, TopicRecord] = {}
    file_infos = []
    start_all: int | None = None
    end_all: int | None = None
    for f in files:
        scan = scan_mcap(f, checked=True)
        if not scan.complete and repair:
            _rewrite(f, scan)
        first = min((m.log_time for m in scan.messages), default=None)
        last = max((m.log_time for m in scan.messages), default=None)
        for ch in scan.channels.values():
            sch = scan.schemas.get(ch.schema_id)
            prev = old_topics.get(ch.topic, {})
            topics.setdefault(ch.topic, TopicRecord(
                ch.topic, sch.name if sch else prev.get("type", ""),
                parse_qos(ch.metadata.get("offered_qos_profiles", ""))
                or parse_qos(prev.get("offered_qos_profiles")),
                ch.metadata.get("topic_type_hash", "") or prev.get("type_description_hash", ""),
                ch.message_encoding))
        by_channel = {cid: ch.topic for cid, ch in scan.channels.items()}
        for m in scan.messages:
            if m.channel_id in by_channel:  # a message of no declared channel is not counted
                topics[by_channel[m.channel_id]].count += 1
        for rec in topics.values():
            if not rec.type_hash and rec.type:
                try:
                    rec.type_hash = msgdefs.type_hash(rec.type)
                except KeyError:
                    pass
        n = len(scan.messages)
        file_infos.append({"path": f.name,
                           "starting_time": {"nanoseconds_since_epoch": first or 0},
                           "duration": {"nanoseconds": (last - first) if n else 0},
                           "message_count": n})
        if first is not None:
            start_all = first if start_all is None else min(start_all, first)
            end_all = last if end_all is None else max(end_all, last)
    for name, tm in old_topics.items():  # declared topics that never got a message
        topics.setdefault(name, TopicRecord(name, tm.get("type", ""),
                                            parse_qos(tm.get("offered_qos_profiles")),
                                            tm.get("type_description_hash", "")))
    meta = build_metadata(files[0].name, list(topics.values()), start_all, end_all,
                          custom_data=(old or {}).get("custom_data"))
    meta["relative_file_paths"] = [f.name for f in files]
    meta["files"] = file_infos
    write_metadata(bag, meta)
    return meta


def _rewrite(f: Path, scan: Scan) -> None:
    """Rewrite a truncated MCAP file from what a scan recovered (original kept)."""
    tmp = f.with_suffix(".mcap.tmp")
    with open_new(tmp) as s:
        w = McapWriter(s, compression=CompressionType.ZSTD)
        w.start(profile=scan.header_profile or "ros2", library=f"{LIBRARY} (reindex)")
        schema_ids = {}
        for sid, sch in scan.schemas.items():
            schema_ids[sid] = w.register_schema(sch.name, sch.encoding, sch.data)
        channel_ids = {}
        for cid, ch in scan.channels.items():
            channel_ids[cid] = w.register_channel(ch.topic, ch.message_encoding,
                                                  schema_ids.get(ch.schema_id, 0),
                                                  dict(ch.metadata))
        for m in scan.messages:
            if m.channel_id not in channel_ids:
                continue
            w.add_message(channel_ids[m.channel_id], m.log_time, m.data, m.publish_time,
                          m.sequence)
        w.finish()
    f.replace(f.with_suffix(".mcap.truncated"))
    tmp.replace(f)
