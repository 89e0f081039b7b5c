"""rosbag2-compatible bags (MCAP storage) without rosbag2: pure helpers, no rclpy.

What a bag directory holds (as ``ros2 bag record -s mcap`` on Jazzy writes it)::

    BAG/metadata.yaml     rosbag2_bagfile_information, version 9
    BAG/bag_0.mcap        profile "ros2", schemas "ros2msg", channels "cdr", compressed chunks

- :func:`message_definition` builds the full ``ros2msg`` schema text of a type from the ``.msg``
  files under ``<prefix>/share/<pkg>/msg/`` for each prefix of ``AMENT_PREFIX_PATH``: the type's
  own text, then for every dependency (recursively, each once, in rosbag2's order) a line of 80
  ``=``, a line ``MSG: pkg/Type`` and its text. Falls back to ``ros2idl`` when there is no .msg.
- :class:`BagWriter` writes the MCAP file and metadata.yaml. Every chunk goes straight to the file
  as soon as it is finished (no user-space buffering), so a writer killed hard leaves a file whose
  finished chunks stay readable (:func:`iter_messages` and :func:`repair_bag` read such files).
  With ``resume=True`` (a restarted recorder) it continues a bag already in the directory: each
  unfinished file is re-indexed in place (:func:`reindex_file`, like ``ros2 bag reindex``) and
  recording goes on in the next file ``bag_<n>.mcap``; metadata.yaml lists every file, the
  counts summed over them (rosbag2's split bags look the same).
- :func:`read_topics`, :func:`iter_messages`, :func:`read_run_parameters` read bags (ours or
  rosbag2's), :func:`read_metadata` the metadata.yaml.

QoS profiles are plain dicts in the rosbag2 v9 form (``{"history": "keep_last", "depth": 10,
"reliability": "reliable", ...}``); the node modules convert them from and to rclpy QoSProfile.
Times are integer nanoseconds on the recording node's clock (sim time in this project).
"""
from __future__ import annotations

import dataclasses
import heapq
import io
import json
import os
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

import yaml
from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

SEPARATOR = "=" * 80
MCAP_MAGIC = b"\x89MCAP0\r\n"
LIBRARY = "asv_uav_cleaning recorder (asv_bringup.bag, mcap-python)"
ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
RUN_PARAMETERS = "run_parameters"
DURATION_INFINITE_NS = 2**63 - 1
COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
_IDL_INCLUDE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')


class BagError(RuntimeError):
    """A bag cannot be written or read; the message says why."""


# ---------------------------------------------------------------------------------------------
# message definitions
# ---------------------------------------------------------------------------------------------

def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``pkg/msg/Type`` or ``pkg/Type`` -> (pkg, namespace, Type)."""
    parts = type_name.split("/")
    if len(parts) == 2 and all(parts):
        return parts[0], "msg", parts[1]
    if len(parts) == 3 and all(parts):
        return parts[0], parts[1], parts[2]
    raise BagError(f"type name '{type_name}' is not pkg/msg/Type or pkg/Type")


def ament_prefixes(env: dict | None = None) -> list[Path]:
    """The install prefixes of AMENT_PREFIX_PATH, in order."""
    value = (os.environ if env is None else env).get("AMENT_PREFIX_PATH", "")
    return [Path(p) for p in value.split(os.pathsep) if p]


def find_interface_file(pkg: str, namespace: str, name: str, ext: str,
                        prefixes: Iterable[Path] | None = None) -> Path | None:
    """``<prefix>/share/<pkg>/<namespace>/<name>.<ext>`` in the first prefix that has it."""
    for prefix in (ament_prefixes() if prefixes is None else prefixes):
        path = Path(prefix) / "share" / pkg / namespace / f"{name}.{ext}"
        if path.is_file():
            return path
    return None


def msg_dependencies(pkg: str, name: str, text: str) -> list[str]:
    """Non-primitive field types of a .msg text as sorted unique ``pkg/Type`` names.

    Parsed with rosidl_adapter (the parser rosidl itself uses), so constants, default values,
    bounded strings, fixed/bounded/unbounded arrays and comments are handled as ROS does.
    """
    from rosidl_adapter.parser import parse_message_string  # build-time package, pure Python
    try:
        spec = parse_message_string(pkg, name, text)
    except Exception as exc:  # rosidl_adapter raises several exception types
        raise BagError(f"cannot parse {pkg}/msg/{name}: {exc}") from exc
    deps = {f"{f.type.pkg_name}/{f.type.type}" for f in spec.fields if not f.type.is_primitive_type()}
    return sorted(deps)


def _msg_full_text(type_name: str, prefixes: list[Path]) -> str | None:
    cache: dict[str, tuple[str, list[str]]] = {}

    def load(pkg: str, name: str) -> tuple[str, list[str]]:
        key = f"{pkg}/{name}"
        if key not in cache:
            path = find_interface_file(pkg, "msg", name, "msg", prefixes)
            if path is None:
                raise FileNotFoundError(key)
            text = path.read_text()
            cache[key] = (text, msg_dependencies(pkg, name, text))
        return cache[key]

    seen: set[str] = set()

    def append(pkg: str, name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"dependency depth limit reached resolving {type_name}")
        text, deps = load(pkg, name)
        out = text
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                dpkg, _, dname = split_type_name(dep)
                out += f"\n{SEPARATOR}\nMSG: {dep}\n" + append(dpkg, dname, depth - 1)
        return out

    pkg, namespace, name = split_type_name(type_name)
    if namespace != "msg":
        return None
    try:
        return append(pkg, name, 50)
    except FileNotFoundError:
        return None


def _idl_full_text(type_name: str, prefixes: list[Path]) -> str | None:
    seen: set[str] = set()

    def append(ident: str) -> str:
        pkg, namespace, name = split_type_name(ident)
        path = find_interface_file(pkg, namespace, name, "idl", prefixes)
        if path is None:
            raise FileNotFoundError(ident)
        text = path.read_text()
        out = f"{SEPARATOR}\nIDL: {pkg}/{namespace}/{name}\n{text}"
        for dep in sorted(set(_IDL_INCLUDE.findall(text))):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + append(dep)
        return out

    pkg, namespace, name = split_type_name(type_name)
    try:
        return append(f"{pkg}/{namespace}/{name}")
    except FileNotFoundError:
        return None


def message_definition(type_name: str, prefixes: Iterable[Path] | None = None) -> tuple[str, str]:
    """(schema encoding, full definition) of a type as rosbag2 stores it.

    ``("ros2msg", text)`` from .msg files; ``("ros2idl", text)`` when the type only has .idl
    files (actions, services); ``("", "")`` when no definition is installed.
    """
    prefixes = ament_prefixes() if prefixes is None else [Path(p) for p in prefixes]
    text = _msg_full_text(type_name, prefixes)
    if text is not None:
        return "ros2msg", text
    text = _idl_full_text(type_name, prefixes)
    if text is not None:
        return "ros2idl", text
    return "", ""


def split_definition(text: str) -> list[tuple[str, str]]:
    """A ros2msg full definition -> [(type name, .msg text)], the root first (named '')."""
    parts = re.split(rf"\n?{SEPARATOR}\n", text)
    out = [("", parts[0])]
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        if not head.startswith("MSG: "):
            raise BagError(f"definition section does not start with 'MSG: ': {head!r}")
        out.append((head[len("MSG: "):].strip(), body))
    return out


def import_message_type(type_name: str):
    """The Python class of ``pkg/msg/Type`` (importlib ``pkg.msg`` then the attribute)."""
    import importlib
    pkg, namespace, name = split_type_name(type_name)
    try:
        module = importlib.import_module(f"{pkg}.{namespace}")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise BagError(f"cannot import message type {type_name}: {exc}") from exc


# ---------------------------------------------------------------------------------------------
# QoS profiles in rosbag2 form
# ---------------------------------------------------------------------------------------------

def time_dict(ns: int) -> dict:
    ns = int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_dict(*, history: str = "keep_last", depth: int = 10, reliability: str = "reliable",
             durability: str = "volatile", deadline_ns: int = DURATION_INFINITE_NS,
             lifespan_ns: int = DURATION_INFINITE_NS, liveliness: str = "automatic",
             liveliness_lease_duration_ns: int = DURATION_INFINITE_NS,
             avoid_ros_namespace_conventions: bool = False) -> dict:
    """One offered QoS profile as rosbag2 v9 writes it (policy names lower case)."""
    return {
        "history": history.lower(), "depth": int(depth),
        "reliability": reliability.lower(), "durability": durability.lower(),
        "deadline": time_dict(deadline_ns), "lifespan": time_dict(lifespan_ns),
        "liveliness": liveliness.lower(),
        "liveliness_lease_duration": time_dict(liveliness_lease_duration_ns),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


def dump_qos_yaml(profiles: list[dict]) -> str:
    """The YAML text rosbag2 puts into the MCAP channel metadata 'offered_qos_profiles'."""
    if not profiles:
        return ""
    return yaml.safe_dump(list(profiles), default_flow_style=False, sort_keys=False).strip()


def parse_qos(value) -> list[dict]:
    """offered_qos_profiles from metadata.yaml (list) or channel metadata (YAML text) -> dicts.

    Enum values may be names (v9) or integers (v8 and older): integers are mapped to names.
    """
    if not value:
        return []
    items = yaml.safe_load(value) if isinstance(value, str) else value
    names = {
        "history": ["system_default", "keep_last", "keep_all", "unknown"],
        "reliability": ["system_default", "reliable", "best_effort", "unknown", "best_available"],
        "durability": ["system_default", "transient_local", "volatile", "unknown", "best_available"],
        "liveliness": ["system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown",
                       "best_available"],
    }
    out = []
    for item in items or []:
        d = dict(item)
        for key, table in names.items():
            v = d.get(key, "unknown")
            if isinstance(v, int):
                v = table[v] if 0 <= v < len(table) else "unknown"
            d[key] = str(v).lower()
        out.append(d)
    return out


# ---------------------------------------------------------------------------------------------
# metadata.yaml
# ---------------------------------------------------------------------------------------------

@dataclass
class TopicRecord:
    """One recorded topic: what metadata.yaml and the MCAP channel say about it."""
    name: str
    type: str
    offered_qos_profiles: list[dict] = field(default_factory=list)
    type_description_hash: str = ""
    serialization_format: str = "cdr"
    message_count: int = 0


def bag_info_dict(*, topics: list[TopicRecord], files: list[dict], start_ns: int, end_ns: int,
                  message_count: int, custom_data: dict[str, str] | None) -> dict:
    """The rosbag2_bagfile_information mapping (version 9, storage mcap)."""
    duration = max(0, end_ns - start_ns) if message_count else 0
    return {"rosbag2_bagfile_information": {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": int(duration)},
        "starting_time": {"nanoseconds_since_epoch": int(start_ns if message_count else 0)},
        "message_count": int(message_count),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.type,
                                "serialization_format": t.serialization_format,
                                "offered_qos_profiles": list(t.offered_qos_profiles),
                                "type_description_hash": t.type_description_hash},
             "message_count": int(t.message_count)}
            for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f["path"] for f in files],
        "files": files,
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }}


def write_metadata_yaml(bag_dir: Path, info: dict) -> Path:
    """Write metadata.yaml atomically (temporary file, then rename)."""
    path = Path(bag_dir) / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump(info, default_flow_style=False, sort_keys=False))
    os.replace(tmp, path)
    return path


def read_metadata(bag_dir: Path) -> dict:
    """The rosbag2_bagfile_information mapping of a bag directory."""
    path = Path(bag_dir) / "metadata.yaml"
    try:
        data = yaml.safe_load(path.read_text())
        return data["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise BagError(f"cannot read {path}: {exc}") from exc


def run_parameters_map(metadata_json: str) -> dict[str, str]:
    """metadata_json (a JSON object) -> string->string map; non-string values as JSON text."""
    if not metadata_json.strip():
        return {}
    try:
        obj = json.loads(metadata_json)
    except json.JSONDecodeError as exc:
        raise ValueError(f"metadata_json: not valid JSON ({exc})") from exc
    if not isinstance(obj, dict):
        raise ValueError("metadata_json: must be a JSON object")
    return {str(k): v if isinstance(v, str) else json.dumps(v, sort_keys=True) for k, v in obj.items()}


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------

class _DirectSink:
    """Unbuffered file for mcap.Writer: every write reaches the OS at once.

    mcap.Writer only writes whole records (header, finished chunks with their indexes, metadata,
    summary), so with this sink the file always ends at a record boundary, give or take the one
    write in flight when the process dies.
    """

    def __init__(self, path: Path) -> None:
        self._f = open(path, "xb", buffering=0)

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            n = self._f.write(view)
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self._f.tell()

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self._f.close()


def prepare_bag_dir(bag_dir: Path) -> Path:
    """Create the bag directory; fail clearly if it exists and is not empty."""
    bag_dir = Path(bag_dir)
    if bag_dir.exists():
        if not bag_dir.is_dir():
            raise BagError(f"output_dir {bag_dir} exists and is not a directory")
        if any(bag_dir.iterdir()):
            raise BagError(f"output_dir {bag_dir} exists and is not empty: refusing to overwrite a bag")
    bag_dir.mkdir(parents=True, exist_ok=True)
    return bag_dir


def _file_number(p: Path) -> int:
    m = re.fullmatch(r".*_(\d+)\.mcap", p.name)
    return int(m.group(1)) if m else -1


def reindex_file(mcap_path: Path, *, compression: str = "zstd", chunk_size: int = 1 << 20) -> bool:
    """Rewrite an unfinished MCAP file (its writer was killed) as a finished one, in place: the
    schemas, channels, metadata and the messages of its complete chunks, with a summary and a
    footer, so that any MCAP reader opens it. False (nothing done) when it is finished already.
    Streams the records (memory does not grow with the file); the original is replaced only once
    the new file is complete."""
    mcap_path = Path(mcap_path)
    if is_finished(mcap_path):
        return False
    tmp = mcap_path.with_name(mcap_path.name + ".reindex")
    tmp.unlink(missing_ok=True)
    sink = _DirectSink(tmp)
    try:
        w = Writer(sink, chunk_size=int(chunk_size), compression=COMPRESSIONS[compression])
        w.start(profile="ros2", library=LIBRARY)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for rec in iter_records(mcap_path):
            if isinstance(rec, Schema):
                schema_ids[rec.id] = w.register_schema(name=rec.name, encoding=rec.encoding, data=rec.data)
            elif isinstance(rec, Channel):
                channel_ids[rec.id] = w.register_channel(topic=rec.topic, message_encoding=rec.message_encoding,
                                                         schema_id=schema_ids.get(rec.schema_id, 0),
                                                         metadata=dict(rec.metadata))
            elif isinstance(rec, Metadata):
                w.add_metadata(rec.name, dict(rec.metadata))
            elif isinstance(rec, Message) and rec.channel_id in channel_ids:
                w.add_message(channel_id=channel_ids[rec.channel_id], log_time=rec.log_time, data=rec.data,
                              publish_time=rec.publish_time, sequence=rec.sequence)
        w.finish()
    finally:
        sink.close()
    os.replace(tmp, mcap_path)
    return True


@dataclass(frozen=True)
class _EarlierFile:
    """A finished file of the bag before this writer's (resume)."""
    entry: dict                      # its metadata.yaml 'files' entry
    topics: dict[str, TopicRecord]
    start_ns: int | None
    end_ns: int | None


def _earlier_files(bag_dir: Path) -> list[_EarlierFile]:
    """The bag's MCAP files in number order, each re-indexed when unfinished."""
    out = []
    for p in sorted(bag_dir.glob("*.mcap"), key=_file_number):
        reindex_file(p)
        topics = read_topics(p)
        rng = time_range(p)
        start, end = (None, None) if rng is None else rng
        count = sum(t.message_count for t in topics.values())
        out.append(_EarlierFile({"path": p.name, "starting_time": {"nanoseconds_since_epoch": int(start or 0)},
                                 "duration": {"nanoseconds": int(max(0, (end or 0) - (start or 0)))},
                                 "message_count": int(count)}, topics, start, end))
    return out


class BagWriter:
    """Writes one rosbag2 bag directory: ``bag_0.mcap`` and ``metadata.yaml`` (``resume``: goes on
    in the next ``bag_<n>.mcap`` of a bag already there, see the module docstring).

    ``add_topic`` registers the schema (once per type) and the channel with rosbag2's channel
    metadata; ``write`` adds one serialized (CDR) message. ``flush`` ends the current chunk and
    refreshes metadata.yaml; ``close`` writes the summary and footer and the final metadata.yaml.
    """

    def __init__(self, bag_dir: Path, *, compression: str = "zstd", chunk_size: int = 1 << 20,
                 custom_data: dict[str, str] | None = None, library: str = LIBRARY,
                 file_name: str = "bag_0.mcap", prefixes: Iterable[Path] | None = None,
                 resume: bool = False) -> None:
        if compression not in COMPRESSIONS:
            raise BagError(f"compression '{compression}' is not one of {sorted(COMPRESSIONS)}")
        if chunk_size < 1:
            raise BagError(f"chunk_size must be >= 1 byte, got {chunk_size}")
        bag_dir = Path(bag_dir)
        self._earlier: list[_EarlierFile] = []
        if resume and bag_dir.is_dir() and any(bag_dir.glob("*.mcap")):
            self.bag_dir = bag_dir
            self._earlier = _earlier_files(bag_dir)
            last = max(_file_number(bag_dir / e.entry["path"]) for e in self._earlier)
            file_name = f"bag_{last + 1}.mcap"
        else:
            self.bag_dir = prepare_bag_dir(bag_dir)
        self.file_name = file_name
        self.mcap_path = self.bag_dir / file_name
        self.custom_data = dict(custom_data or {})
        self._prefixes = None if prefixes is None else [Path(p) for p in prefixes]
        self._sink = _DirectSink(self.mcap_path)
        self._writer = Writer(self._sink, chunk_size=int(chunk_size), compression=COMPRESSIONS[compression])
        self._writer.start(profile="ros2", library=library)
        if self.custom_data:
            self._writer.add_metadata(RUN_PARAMETERS, self.custom_data)
        self._schemas: dict[str, int] = {}
        self.topics: dict[int, TopicRecord] = {}
        self._sequence: dict[int, int] = {}
        self.message_count = 0
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.closed = False
        self.write_metadata()

    def schema_id(self, type_name: str, definition: tuple[str, str] | None = None) -> int:
        if type_name not in self._schemas:
            encoding, text = definition if definition is not None else message_definition(
                type_name, self._prefixes)
            self._schemas[type_name] = self._writer.register_schema(
                name=type_name, encoding=encoding, data=text.encode())
        return self._schemas[type_name]

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: list[dict] = (),
                  type_hash: str = "", definition: tuple[str, str] | None = None) -> int:
        """Register a topic (channel); returns its channel id for :meth:`write`."""
        sid = self.schema_id(type_name, definition)
        profiles = list(offered_qos_profiles)
        cid = self._writer.register_channel(
            topic=name, message_encoding="cdr", schema_id=sid,
            metadata={"offered_qos_profiles": dump_qos_yaml(profiles), "topic_type_hash": type_hash})
        self.topics[cid] = TopicRecord(name, type_name, profiles, type_hash)
        self._sequence[cid] = 0
        return cid

    def write(self, channel_id: int, log_time_ns: int, data: bytes, publish_time_ns: int | None = None) -> None:
        if self.closed:
            raise BagError("bag is closed")
        topic = self.topics[channel_id]
        self._sequence[channel_id] += 1
        log_time_ns = int(log_time_ns)
        self._writer.add_message(channel_id=channel_id, log_time=log_time_ns, data=bytes(data),
                                 publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
                                 sequence=self._sequence[channel_id] & 0xFFFFFFFF)
        topic.message_count += 1
        self.message_count += 1
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
        self.end_ns = log_time_ns if self.end_ns is None else max(self.end_ns, log_time_ns)

    def info(self) -> dict:
        start = self.start_ns or 0
        end = self.end_ns or 0
        files = [{"path": self.file_name, "starting_time": {"nanoseconds_since_epoch": int(start)},
                  "duration": {"nanoseconds": int(max(0, end - start))},
                  "message_count": int(self.message_count)}]
        if not self._earlier:
            return bag_info_dict(topics=list(self.topics.values()), files=files, start_ns=start, end_ns=end,
                                 message_count=self.message_count, custom_data=self.custom_data)
        # one entry per distinct channel description: readers (rosbags) match a file's channels to
        # these by topic, type and offered QoS, and a restarted recorder may see other publishers' QoS
        topics: dict[tuple, TopicRecord] = {}
        for t in [*(t for e in self._earlier for t in e.topics.values()), *self.topics.values()]:
            key = (t.name, t.type, dump_qos_yaml(t.offered_qos_profiles), t.type_description_hash)
            have = topics.setdefault(key, dataclasses.replace(t, message_count=0))
            have.message_count += t.message_count
        starts = [e.start_ns for e in self._earlier if e.start_ns is not None] + ([start] if self.message_count else [])
        ends = [e.end_ns for e in self._earlier if e.end_ns is not None] + ([end] if self.message_count else [])
        count = self.message_count + sum(e.entry["message_count"] for e in self._earlier)
        return bag_info_dict(topics=list(topics.values()), files=[*(e.entry for e in self._earlier), *files],
                             start_ns=min(starts, default=0), end_ns=max(ends, default=0), message_count=count,
                             custom_data=self.custom_data)

    def write_metadata(self) -> None:
        write_metadata_yaml(self.bag_dir, self.info())

    def flush(self) -> None:
        """End the current chunk (if it has messages) and refresh metadata.yaml."""
        if not self.closed:
            self._writer.flush()
            self.write_metadata()

    def close(self) -> None:
        """Finish the MCAP (summary, footer) and write the final metadata.yaml."""
        if self.closed:
            return
        self.closed = True
        info = self.info()
        serialized = yaml.safe_dump(info["rosbag2_bagfile_information"], default_flow_style=False,
                                    sort_keys=False)
        self._writer.add_metadata("rosbag2", {"serialized_metadata": serialized, "ROS_DISTRO": ROS_DISTRO})
        self._writer.finish()
        self._sink.close()
        write_metadata_yaml(self.bag_dir, info)


# ---------------------------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BagMessage:
    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


def mcap_files(path: Path) -> list[Path]:
    """The MCAP files of a bag directory (from metadata.yaml, else *.mcap) or [path] for a file."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise BagError(f"bag {path} does not exist")
    files: list[Path] = []
    if (path / "metadata.yaml").is_file():
        try:
            files = [path / Path(p).name for p in read_metadata(path).get("relative_file_paths", [])]
        except BagError:
            files = []
    files = [f for f in files if f.is_file()] or sorted(path.glob("*.mcap"))
    if not files:
        raise BagError(f"bag {path} has no .mcap file")
    return files


def is_finished(mcap_path: Path) -> bool:
    """True when the file ends with a footer and magic (the writer was closed)."""
    with open(mcap_path, "rb") as f:
        f.seek(0, 2)
        size = f.tell()
        if size < 2 * len(MCAP_MAGIC) + 29:
            return False
        f.seek(size - len(MCAP_MAGIC) - 29)
        tail = f.read()
    return tail[-8:] == MCAP_MAGIC and tail[0] == 0x02


def _complete_records(f) -> Iterator[bytes]:
    """Raw records (opcode + length + body) of an MCAP stream up to the first incomplete one."""
    if f.read(8) != MCAP_MAGIC:
        raise BagError("not an MCAP file (bad magic)")
    while True:
        head = f.read(9)
        if len(head) < 9:
            return
        _, length = struct.unpack("<BQ", head)
        body = f.read(length)
        if len(body) < length:
            return
        yield head + body
        if head[0] == 0x02:  # footer
            return


def _parse_record(raw: bytes) -> list:
    """The record(s) in one raw record: a chunk gives its inner records (CRC checked)."""
    out = []
    try:
        for rec in StreamReader(io.BytesIO(raw), skip_magic=True, validate_crcs=True).records:
            out.append(rec)
    except EndOfFile:  # the end of this one-record stream
        pass
    return out


def iter_records(mcap_path: Path) -> Iterator[object]:
    """Every complete record of an MCAP file in file order, chunks expanded, CRCs checked.

    Stops quietly at a truncated record (a recording killed hard): what was written before it
    is returned, the partial chunk is not. A corrupt record (bad CRC, bad compression) is skipped.
    """
    with open(mcap_path, "rb") as f:
        for raw in _complete_records(f):
            try:
                records = _parse_record(raw)
            except Exception:  # noqa: BLE001 - corrupt record (CRC, zstd, lz4, struct errors)
                continue
            yield from records


@dataclass
class _FileIndex:
    schemas: dict[int, Schema]
    channels: dict[int, Channel]
    metadata: list[Metadata]
    counts: dict[int, int]           # channel id -> messages
    finished: bool
    start_ns: int | None = None      # first / last message log_time (None without messages)
    end_ns: int | None = None


_INDEX_CACHE: dict[tuple, _FileIndex] = {}


def _index(mcap_path: Path) -> _FileIndex:
    """Schemas, channels, metadata and per-channel counts: from the summary of a finished file,
    else from a scan of the records that are there. Cached while the file does not change."""
    st = Path(mcap_path).stat()
    key = (str(Path(mcap_path).resolve()), st.st_size, st.st_mtime_ns)
    if key not in _INDEX_CACHE:
        if len(_INDEX_CACHE) > 64:
            _INDEX_CACHE.clear()
        _INDEX_CACHE[key] = _build_index(mcap_path)
    return _INDEX_CACHE[key]


def _build_index(mcap_path: Path) -> _FileIndex:
    if is_finished(mcap_path):
        try:
            with open(mcap_path, "rb") as f:
                reader = make_reader(f)
                summary = reader.get_summary()
                meta = list(reader.iter_metadata())
            if summary is not None and summary.statistics is not None:
                st = summary.statistics
                has = st.message_count > 0
                return _FileIndex(dict(summary.schemas), dict(summary.channels), meta,
                                  dict(st.channel_message_counts), True,
                                  st.message_start_time if has else None, st.message_end_time if has else None)
        except (McapError, struct.error, ValueError):
            pass
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    metadata: list[Metadata] = []
    counts: dict[int, int] = {}
    start: int | None = None
    end: int | None = None
    for rec in iter_records(mcap_path):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Metadata):
            metadata.append(rec)
        elif isinstance(rec, Message):
            counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
            start = rec.log_time if start is None else min(start, rec.log_time)
            end = rec.log_time if end is None else max(end, rec.log_time)
    return _FileIndex(schemas, channels, metadata, counts, False, start, end)


def read_topics(path: Path) -> dict[str, TopicRecord]:
    """Topics of a bag (directory or .mcap) from its MCAP channels, with message counts."""
    out: dict[str, TopicRecord] = {}
    for mpath in mcap_files(path):
        idx = _index(mpath)
        for ch in idx.channels.values():
            schema = idx.schemas.get(ch.schema_id)
            if ch.topic not in out:
                out[ch.topic] = TopicRecord(ch.topic, schema.name if schema is not None else "",
                                            parse_qos(ch.metadata.get("offered_qos_profiles", "")),
                                            ch.metadata.get("topic_type_hash", ""), ch.message_encoding)
            out[ch.topic].message_count += idx.counts.get(ch.id, 0)
    return out


def time_range(path: Path) -> tuple[int, int] | None:
    """(first, last) message log_time [ns] of a bag, None when it has no messages."""
    starts, ends = [], []
    for mpath in mcap_files(path):
        idx = _index(mpath)
        if idx.start_ns is not None:
            starts.append(idx.start_ns)
            ends.append(idx.end_ns)
    return (min(starts), max(ends)) if starts else None


def read_definitions(path: Path) -> dict[str, tuple[str, str]]:
    """type name -> (schema encoding, definition text) of every schema in the bag."""
    out: dict[str, tuple[str, str]] = {}
    for mpath in mcap_files(path):
        for s in _index(mpath).schemas.values():
            out.setdefault(s.name, (s.encoding, s.data.decode()))
    return out


def read_run_parameters(path: Path) -> dict[str, str]:
    """The 'run_parameters' MCAP metadata record (empty when there is none)."""
    for mpath in mcap_files(path):
        for m in _index(mpath).metadata:
            if m.name == RUN_PARAMETERS:
                return dict(m.metadata)
    return {}


GLOBAL_TOPICS = ("/rosout", "/parameter_events")   # shared by every stack on a domain: never namespaced


def stack_namespace(path: Path) -> str:
    """The ROS namespace of the stack a bag recorded (run parameter ``namespace``; ``/`` when
    there is none: older bags and single stacks)."""
    try:
        ns = read_run_parameters(path).get("namespace", "/")
    except BagError:
        return "/"
    return ns if isinstance(ns, str) and ns.startswith("/") else "/"


def stack_topic(name: str, namespace: str) -> str:
    """A recorded topic name as the stack's code names it: ``/asv2/asv/odom`` -> ``/asv/odom``
    (``/asv2/clock`` -> ``/clock``); a name outside the namespace stays as it is."""
    if namespace == "/" or not name.startswith(namespace + "/"):
        return name
    return name[len(namespace):]


def wire_topic(name: str, namespace: str) -> str:
    """The inverse of :func:`stack_topic`: ``/asv/odom`` -> ``/asv2/asv/odom`` (global topics stay)."""
    if namespace == "/" or name in GLOBAL_TOPICS:
        return name
    return namespace + name


def _file_messages(mcap_path: Path, topics: set[str] | None, start_ns: int | None,
                   stop_ns: int | None) -> Iterator[BagMessage]:
    def keep(ch: Channel, msg: Message) -> bool:
        return ((topics is None or ch.topic in topics)
                and (start_ns is None or msg.log_time >= start_ns)
                and (stop_ns is None or msg.log_time < stop_ns))

    if is_finished(mcap_path):
        try:
            with open(mcap_path, "rb") as f:
                reader = make_reader(f)
                for schema, ch, msg in reader.iter_messages(
                        topics=None if topics is None else sorted(topics), log_time_order=True,
                        starting_at=start_ns, ending_before=stop_ns):
                    yield BagMessage(ch.topic, schema.name if schema else "", msg.log_time,
                                     msg.publish_time, msg.sequence, msg.data)
            return
        except (McapError, struct.error) as exc:
            raise BagError(f"cannot read {mcap_path}: {exc}") from exc
    # unfinished file (recorder killed): scan what is there, then sort by log time
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    found: list[tuple[int, int, BagMessage]] = []
    for rec in iter_records(mcap_path):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message) and rec.channel_id in channels:
            ch = channels[rec.channel_id]
            if keep(ch, rec):
                schema = schemas.get(ch.schema_id)
                found.append((rec.log_time, len(found), BagMessage(
                    ch.topic, schema.name if schema else "", rec.log_time, rec.publish_time,
                    rec.sequence, rec.data)))
    found.sort(key=lambda x: (x[0], x[1]))
    for _, _, m in found:
        yield m


def iter_messages(path: Path, topics: Iterable[str] | None = None, start_ns: int | None = None,
                  stop_ns: int | None = None) -> Iterator[BagMessage]:
    """Messages of a bag (directory or .mcap, finished or not) in log_time order."""
    topic_set = None if topics is None else set(topics)
    files = mcap_files(path)
    streams = [_file_messages(p, topic_set, start_ns, stop_ns) for p in files]
    if len(streams) == 1:
        yield from streams[0]
    else:
        yield from heapq.merge(*streams, key=lambda m: m.log_time_ns)


def repair_bag(bag_dir: Path, out_dir: Path) -> dict:
    """Rewrite a (possibly killed) bag as a finished one in out_dir (like ``ros2 bag reindex``).

    Returns the new metadata mapping. Messages of chunks that were not written are gone.
    """
    topics = read_topics(bag_dir)
    defs = read_definitions(bag_dir)
    writer = BagWriter(out_dir, custom_data=read_run_parameters(bag_dir))
    cids = {t.name: writer.add_topic(t.name, t.type, t.offered_qos_profiles, t.type_description_hash,
                                     definition=defs.get(t.type, ("", "")))
            for t in topics.values()}
    for m in iter_messages(bag_dir):
        writer.write(cids[m.topic], m.log_time_ns, m.data, m.publish_time_ns)
    writer.close()
    return writer.info()["rosbag2_bagfile_information"]
