"""ROS 2 bags (rosbag2) -> JointLog: MCAP or sqlite3 (.db3) storage, a bag folder with or without
``metadata.yaml``, one storage file or several (a split bag).

Storage access: MCAP files through our scan (``mcap_scan``: integrity checks, the vectorised
JointState reader of ``mcap_io``, and the complete chunks of a file cut short by a killed
recorder); sqlite3 files through ``rosbags``. Messages of both are CDR, decoded by ``cdr``.
Joint readings come from one sensor_msgs/JointState topic; the base orientation from a
sensor_msgs/Imu topic or from /tf (a transform whose child is the base frame), when there is one.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dataset_tools.clips import cdr
from dataset_tools.clips.mcap_io import (
    JOINT_STATE_TYPES,
    TF_TYPES,
    JointStateLog,
    decode_joint_state_messages,
    read_joint_states,
)
from dataset_tools.files import InputError
from dataset_tools.logs.joint_log import JointLog

IMU_TYPES = ("sensor_msgs/msg/Imu", "sensor_msgs/Imu")
STORAGE_SUFFIXES = {".mcap": "mcap", ".db3": "sqlite3"}


@dataclass
class _Topic:
    name: str
    type: str
    encoding: str


@dataclass
class _StorageFile:
    """One storage file of a bag: its topics and a way to get a topic's (log_time, bytes)."""

    path: Path
    storage: str  # "mcap" or "sqlite3"
    topics: dict[str, _Topic] = field(default_factory=dict)
    truncated: bool = False
    scan: object | None = None  # McapScan for mcap files


def bag_files(path: Path) -> tuple[list[Path], str]:
    """The storage files of a bag and how they were found ("metadata.yaml", "folder", "file")."""
    if path.is_file() and path.name == "metadata.yaml":
        path = path.parent
    if path.is_dir():
        meta = path / "metadata.yaml"
        if meta.exists():
            files = _files_from_metadata(meta)
            return files, "metadata.yaml"
        files = [p for p in path.iterdir() if p.suffix in STORAGE_SUFFIXES and p.is_file()]
        if not files:
            raise InputError("folder holds no metadata.yaml and no .mcap or .db3 storage file", path)
        return sorted(files, key=_natural_key), "folder"
    if path.suffix not in STORAGE_SUFFIXES:
        raise InputError(f"not a ROS 2 bag (expected a bag folder, .mcap or .db3, got '{path.suffix}')", path)
    return [path], "file"


def _natural_key(p: Path):
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", p.name)]


def _files_from_metadata(meta: Path) -> list[Path]:
    from ruamel.yaml import YAML, YAMLError

    try:
        doc = YAML(typ="safe").load(meta.read_text())
        info = doc["rosbag2_bagfile_information"]
        rel = info.get("relative_file_paths") or [f["path"] for f in info.get("files", [])]
    except (YAMLError, KeyError, TypeError, AttributeError) as exc:
        raise InputError(f"metadata.yaml is not rosbag2 bag information ({type(exc).__name__})", meta) from None
    files = []
    for name in rel:
        p = meta.parent / Path(str(name)).name
        if not p.exists():
            raise InputError(f"metadata.yaml lists '{name}', which is not in the bag folder", meta)
        files.append(p)
    if not files:
        raise InputError("metadata.yaml lists no storage files", meta)
    return files


def _open(path: Path) -> _StorageFile:
    storage = STORAGE_SUFFIXES.get(path.suffix)
    if storage == "mcap":
        from dataset_tools.clips.mcap_scan import scan

        s = scan(path)
        fatal = s.fatal
        truncated = fatal is not None and fatal.id == "container.truncated" and bool(s.chunks)
        if fatal is not None and not truncated:
            raise InputError(fatal.message, path)
        f = _StorageFile(path, storage, truncated=truncated, scan=s)
        for ch in s.channels.values():
            sch = s.schema_of(ch)
            f.topics.setdefault(ch.topic, _Topic(ch.topic, sch.name if sch else "?", ch.message_encoding))
        return f
    if storage == "sqlite3":
        f = _StorageFile(path, storage)
        with _sqlite_reader(path) as reader:
            for c in reader.connections:
                f.topics.setdefault(c.topic, _Topic(c.topic, c.msgtype, getattr(c.ext, "serialization_format", "cdr")))
        return f
    raise InputError(f"unknown storage file type '{path.suffix}'", path)


class _sqlite_reader:
    """rosbags' reader on one .db3 file, with its errors as InputError."""

    def __init__(self, path: Path):
        self.path = path

    def __enter__(self):
        import sqlite3

        from rosbags.rosbag2 import Reader, ReaderError

        try:
            self.reader = Reader(self.path)
            self.reader.open()
        except (ReaderError, sqlite3.DatabaseError, OSError, KeyError, ValueError) as exc:
            raise InputError(f"cannot read as a rosbag2 sqlite3 file: {exc}", self.path) from None
        return self.reader

    def __exit__(self, *exc):
        self.reader.close()


def _messages(f: _StorageFile, topic: str):
    """(log_time ns, CDR bytes) of a topic in one storage file, in file order."""
    if f.storage == "mcap":
        s = f.scan
        ids = {ch.id for ch in s.channels.values() if ch.topic == topic}
        for chunk in s.chunks:
            t = chunk.table
            for i in np.flatnonzero(np.isin(t.channel_id, list(ids))):
                o, n = int(t.data_offset[i]), int(t.data_length[i])
                yield int(t.log_time[i]), chunk.records[o : o + n]
        return
    import sqlite3

    with _sqlite_reader(f.path) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        try:
            for _, timestamp, data in reader.messages(connections=conns):
                yield int(timestamp), bytes(data)
        except sqlite3.DatabaseError as exc:
            raise InputError(f"sqlite3 storage is damaged: {exc}", f.path) from None


def _joint_states(f: _StorageFile, topic: str) -> JointStateLog:
    if f.storage == "mcap":
        return read_joint_states(f.path, topic, scanned=f.scan, allow_truncated=True)
    try:
        return decode_joint_state_messages(topic, _messages(f, topic))
    except InputError as exc:
        raise InputError(exc.problem, f.path) from None


def _merge(logs: list[JointStateLog]) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    names: dict[str, int] = {}
    for log in logs:
        for n in log.names:
            names.setdefault(n, len(names))
    if len(logs) == 1:
        return logs[0].t_ns, logs[0].names, logs[0].position
    T = sum(log.t_ns.size for log in logs)
    pos = np.full((T, len(names)), np.nan)
    row = 0
    for log in logs:
        cols = [names[n] for n in log.names]
        pos[row : row + log.t_ns.size, cols] = log.position
        row += log.t_ns.size
    return np.concatenate([log.t_ns for log in logs]), tuple(names), pos


def _choose(candidates: list[str], wanted: str | None, what: str, path: Path, listing: str) -> str:
    if wanted is not None:
        if wanted not in candidates:
            raise InputError(
                f"no {what} topic '{wanted}'; {what} topics: {', '.join(candidates) or 'none'}; {listing}", path
            )
        return wanted
    if not candidates:
        raise InputError(f"no {what} topic; topics: {listing}", path)
    if len(candidates) > 1:
        raise InputError(f"several {what} topics ({', '.join(candidates)}): choose one with --topic", path)
    return candidates[0]


def read_rosbag(
    path: str | Path,
    *,
    topic: str | None = None,
    orientation: str = "auto",
    base_frame: str = "base_link",
) -> JointLog:
    """Joint readings (one JointState topic) and the base orientation of a ROS 2 bag.

    ``orientation``: "auto" (the one Imu topic, else /tf transforms to ``base_frame``, else
    none), "none", or a topic name (an Imu topic or a TFMessage topic)."""
    path = Path(path)
    if not path.exists():
        raise InputError("no such file or folder", path)
    files, found_by = bag_files(path)
    opened = [_open(p) for p in files]
    topics: dict[str, _Topic] = {}
    for f in opened:
        for name, tp in f.topics.items():
            topics.setdefault(name, tp)
    listing = ", ".join(f"{t.name} ({t.type})" for t in topics.values()) or "none (empty bag)"
    js_topics = [t.name for t in topics.values() if t.type in JOINT_STATE_TYPES]
    js_topic = _choose(js_topics, topic, "sensor_msgs/msg/JointState", path, listing)
    if topics[js_topic].encoding != "cdr":
        raise InputError(f"{js_topic} has serialization '{topics[js_topic].encoding}', not cdr", path)
    logs = [_joint_states(f, js_topic) for f in opened if js_topic in f.topics]
    t_ns, names, position = _merge(logs)
    if t_ns.size == 0:
        raise InputError(f"{js_topic} has no messages", path)
    storage = {f.storage for f in opened}
    log = JointLog(
        path=str(path),
        format="rosbag2-" + "+".join(sorted(storage)),
        t_ns=t_ns,
        names=names,
        position=position,
        units="rad",  # sensor_msgs/JointState: position in rad (REP 103 units)
        details={
            "topic": js_topic,
            "files": [p.name for p in files],
            "files_found_by": found_by,
            "messages": int(t_ns.size),
            "names_vary": any(x.names_vary for x in logs) or len({x.names for x in logs}) > 1,
        },
    )
    for f in opened:
        if f.truncated:
            log.notes.append(f"{f.path.name} ends early (no summary): read its complete chunks only")
            log.details.setdefault("truncated_files", []).append(f.path.name)
    _add_orientation(log, opened, topics, orientation, base_frame, path)
    return log


def _add_orientation(log, opened, topics, orientation, base_frame, path) -> None:
    imu = [t.name for t in topics.values() if t.type in IMU_TYPES]
    tf = [t.name for t in topics.values() if t.type in TF_TYPES]
    if orientation == "none":
        return
    if orientation == "auto":
        if len(imu) > 1:
            raise InputError(f"several Imu topics ({', '.join(imu)}): choose one with --orientation", path)
        chosen = imu[0] if imu else ("/tf" if "/tf" in tf else None)
        if chosen is None:
            return
    else:
        chosen = orientation
        if chosen not in imu and chosen not in tf:
            cands = ", ".join(imu + tf) or "none"
            raise InputError(
                f"orientation topic '{chosen}' is not an Imu or TFMessage topic here (candidates: {cands})", path
            )
    stamps, quats = [], []
    is_imu = chosen in imu
    for f in opened:
        if chosen not in f.topics:
            continue
        fast = _fast_imu(f, chosen) if is_imu else None
        if fast is not None:
            stamps.append(fast[0])
            quats.append(fast[1])
            continue
        for k, (_, data) in enumerate(_messages(f, chosen)):
            try:
                if is_imu:
                    st, q, _, _ = cdr.decode_imu_orientation(data)
                    stamps.append(np.array([st], dtype=np.int64))
                    quats.append(q[None])
                else:
                    transforms, _ = cdr.decode_tf_message(data)
                    for tr in transforms:
                        if tr.child == base_frame:
                            stamps.append(np.array([tr.stamp_ns], dtype=np.int64))
                            quats.append(tr.rotation_xyzw[None])
            except cdr.CdrError as exc:
                raise InputError(f"{chosen} message {k} does not decode: {exc}", f.path) from None
    if not stamps:
        if orientation != "auto":
            what = "messages" if is_imu else f"transforms to '{base_frame}'"
            raise InputError(f"orientation topic {chosen} has no {what}", path)
        return
    log.base_t_ns = np.concatenate(stamps).astype(np.int64)
    log.base_quat_xyzw = np.concatenate(quats).astype(np.float64).reshape(-1, 4)
    log.base_source = f"{chosen} ({topics[chosen].type}" + ("" if is_imu else f", child {base_frame}") + ")"


def _fast_imu(f: _StorageFile, topic: str) -> tuple[np.ndarray, np.ndarray] | None:
    """Stamps (K,) and orientations (K, 4) of an Imu topic in an MCAP file, all at once, when its
    messages share one length and one frame id (so the orientation sits at one offset); else None."""
    from dataset_tools.clips.mcap_io import _columns, _constant_except, _fixed_rows, _stamps

    if f.storage != "mcap":
        return None
    ids = [ch.id for ch in f.scan.channels.values() if ch.topic == topic]
    if len(ids) != 1:
        return None
    fixed = _fixed_rows(f.scan, ids[0])
    if fixed is None:
        return None
    blocks, _ = fixed
    try:
        _, _, off, le = cdr.decode_imu_orientation(blocks[0][0].tobytes())
    except cdr.CdrError:
        return None
    width = blocks[0].shape[1]
    # the header up to the orientation (encapsulation, frame id) is the same in every message
    if not le or not _constant_except(blocks, [(4, 12), (off, width)]):
        return None
    return _stamps(blocks, 4), _columns(blocks, off, off + 32, "<f8").astype(np.float64)
