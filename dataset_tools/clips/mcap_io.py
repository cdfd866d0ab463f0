"""Clips as MCAP files in the ROS 2 profile: the one place that knows the clip layout.

Layout (profile ``ros2``, CDR messages, ``ros2msg`` schemas, zstd chunks):

- ``/robot_description`` std_msgs/msg/String, once at the first frame, transient-local QoS: the URDF.
- ``/joint_states`` sensor_msgs/msg/JointState, one per frame, names in robot order, positions in
  rad (velocity and effort empty: clips are joint-position only), header stamp = log time.
- ``/tf`` tf2_msgs/msg/TFMessage, one per frame: odom -> base_link with the base quaternion and a
  zero translation, then (unless written without, ``link_tf=False``) one transform per URDF
  joint, parent link -> child link, from Pinocchio forward kinematics (``link_poses``): a
  viewer with the URDF shows the legs move without robot_state_publisher.
- Channel metadata ``offered_qos_profiles`` as rosbag2 writes it (YAML list).
- Metadata record ``smsl.clip`` (see ``clip_record``), the URDF as an attachment.

The container is written by ``mcap_frames.write_framed_mcap`` (all message records of a chunk
built at once with numpy).

Readers: a vectorised fast path for the fixed per-frame layout our writer produces (all frames
decoded at once with numpy), and a generic per-message path for JointState/TF files that other
tools wrote (names in any order, per-message name sets, big-endian CDR). ``load_clip`` uses the
fast path when the file has the fixed layout and the generic one otherwise; both give the same
arrays.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.records import Attachment, Channel, Metadata, Schema

from dataset_tools.clips import cdr
from dataset_tools.clips.clip import PROVENANCE_KEYS, Clip
from dataset_tools.clips.mcap_frames import LeadMessage, write_framed_mcap
from dataset_tools.clips.mcap_scan import McapScan, scan
from dataset_tools.files import InputError, write_atomic

TOPIC_JOINT_STATES = "/joint_states"
TOPIC_TF = "/tf"
TOPIC_ROBOT_DESCRIPTION = "/robot_description"
ODOM_FRAME = "odom"
METADATA_NAME = "smsl.clip"
SCHEMA_VERSION = 1
QUATERNION_ORDER = "xyzw"
URDF_MEDIA_TYPE = "application/xml"

JOINT_STATE_TYPES = ("sensor_msgs/msg/JointState", "sensor_msgs/JointState")  # ROS 2 name, old-style name
TF_TYPES = ("tf2_msgs/msg/TFMessage", "tf2_msgs/TFMessage")
STRING_TYPES = ("std_msgs/msg/String", "std_msgs/String")

_SEP = "=" * 80
_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
# ros2msg schemas: the type's fields, then each dependency after a separator line (rosbag2's form).
SCHEMAS = {
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
        f"{_SEP}\nMSG: std_msgs/Header\n{_HEADER}{_SEP}\nMSG: builtin_interfaces/Time\n{_TIME}"
    ),
    "tf2_msgs/msg/TFMessage": (
        "geometry_msgs/TransformStamped[] transforms\n"
        f"{_SEP}\nMSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/Transform transform\n"
        f"{_SEP}\nMSG: std_msgs/Header\n{_HEADER}{_SEP}\nMSG: builtin_interfaces/Time\n{_TIME}"
        f"{_SEP}\nMSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"
        f"{_SEP}\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
        f"{_SEP}\nMSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    ),
    "std_msgs/msg/String": "string data\n",
}

_INFINITE = "    sec: 9223372036\n    nsec: 854775807\n"  # rmw's "infinite" duration


# A clip's channels, in id order (mcap's Writer numbers them from 1): topic, schema, QoS history
# depth, transient local (latched: a late subscriber still gets the one description message).
_CLIP_CHANNELS = (
    (TOPIC_ROBOT_DESCRIPTION, "std_msgs/msg/String", 1, True),
    (TOPIC_JOINT_STATES, "sensor_msgs/msg/JointState", 10, False),
    (TOPIC_TF, "tf2_msgs/msg/TFMessage", 100, False),
)


def offered_qos_profiles(depth: int, transient_local: bool) -> str:
    """A one-publisher ``offered_qos_profiles`` YAML as rosbag2 writes it (rmw enum numbers:
    history 1 keep-last, reliability 1 reliable, durability 1 transient-local / 2 volatile,
    liveliness 1 automatic)."""
    return (
        f"- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: {1 if transient_local else 2}\n"
        f"  deadline:\n{_INFINITE}  lifespan:\n{_INFINITE}  liveliness: 1\n"
        f"  liveliness_lease_duration:\n{_INFINITE}  avoid_ros_namespace_conventions: false"
    )


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("smsl")
    except PackageNotFoundError:
        return "0+unknown"


# ---------------------------------------------------------------- metadata record


def clip_record(*, robot, joint_names, fps, t_ns, skill, meta, urdf_sha256, base_frame) -> dict[str, str]:
    """The ``smsl.clip`` metadata record (all values strings; JSON where structured)."""
    meta = dict(meta or {})
    for key in ("licence", "converter", "converter_version"):
        if key in meta and not isinstance(meta[key], str):
            raise InputError(f"clip meta['{key}'] must be a string, got {type(meta[key]).__name__}")
    for key in ("source", "quality"):
        if key in meta and not isinstance(meta[key], dict):
            raise InputError(f"clip meta['{key}'] must be a dict, got {type(meta[key]).__name__}")
    source_file = meta.get("source", {}).get("file")
    if source_file is not None and (os.sep in str(source_file) or "/" in str(source_file)):
        raise InputError(f"clip meta['source']['file'] must be a file name without directories, got {source_file!r}")
    record = {
        "schema_version": str(SCHEMA_VERSION),
        "robot": robot,
        "joint_names": json.dumps(list(joint_names)),
        "fps": repr(float(fps)),
        "frame_count": str(len(t_ns)),
        "start_time_ns": str(int(t_ns[0])) if len(t_ns) else "0",
        "end_time_ns": str(int(t_ns[-1])) if len(t_ns) else "0",
        "quaternion_order": QUATERNION_ORDER,
        "base_frame": base_frame,
        "urdf_sha256": urdf_sha256,
        "writer": f"smsl-dataset {_version()}",
    }
    if skill is not None:
        record["skill"] = skill
    for key in ("licence", "converter", "converter_version"):
        if key in meta:
            record[key] = meta.pop(key)
    for key in ("source", "quality"):
        if key in meta:
            record[key] = _json(meta.pop(key))
    if meta:
        record["extra"] = _json(meta)
    return record


def _json(value) -> str:
    def default(obj):
        if isinstance(obj, np.generic | np.ndarray):
            return obj.tolist()
        raise TypeError(f"{type(obj).__name__} is not JSON-compatible")

    try:
        return json.dumps(value, default=default, allow_nan=True, sort_keys=False)
    except (TypeError, ValueError) as exc:
        raise InputError(f"clip meta is not JSON-compatible: {exc}") from None


def record_meta(record: dict[str, str]) -> dict:
    """Clip.meta from an ``smsl.clip`` record (inverse of clip_record)."""
    meta: dict = {}
    for key in PROVENANCE_KEYS:
        if key in record:
            meta[key] = json.loads(record[key]) if key in ("source", "quality") else record[key]
    if "extra" in record:
        meta.update(json.loads(record["extra"]))
    return meta


# ---------------------------------------------------------------- writer


def write_clip(
    path: str | Path,
    *,
    robot: str,
    joint_names,
    fps: float,
    t_ns: np.ndarray,
    q: np.ndarray,
    base_quat_xyzw: np.ndarray,
    urdf_text: str,
    urdf_name: str = "robot.urdf",
    urdf_sha256: str | None = None,
    skill: str | None = None,
    meta: dict | None = None,
    base_frame: str = "base_link",
    chunk_size: int = 1 << 20,
    links=None,
) -> None:
    """Write the arrays in the clip layout, atomically (temporary file in the same folder, then
    rename). No plausibility checks: ``save_clip`` is the checked entry point; this one also
    writes the defective files that the validator's tests need. ``links``: a
    ``link_poses.LinkTransforms`` of the same frames, written after the base transform on /tf."""
    import hashlib

    path = Path(path)
    t_ns = np.asarray(t_ns, dtype=np.int64)
    q = np.asarray(q, dtype=np.float64)
    quat = np.asarray(base_quat_xyzw, dtype=np.float64)
    T, n = q.shape
    if t_ns.shape != (T,) or quat.shape != (T, 4) or len(joint_names) != n:
        raise InputError(
            f"clip arrays disagree: t_ns {t_ns.shape}, q {q.shape}, quat {quat.shape}, {len(joint_names)} names"
        )
    if T and (t_ns.min() < 0 or t_ns.max() >= 2**31 * 1_000_000_000):
        raise InputError("clip timestamps must lie in [0, 2^31) s (ROS time, int32 seconds)")
    urdf_bytes = urdf_text.encode()
    digest = urdf_sha256 or hashlib.sha256(urdf_bytes).hexdigest()
    record = clip_record(
        robot=robot,
        joint_names=joint_names,
        fps=fps,
        t_ns=t_ns,
        skill=skill,
        meta=meta,
        urdf_sha256=digest,
        base_frame=base_frame,
    )
    js_layout = cdr.joint_state_layout(tuple(joint_names))
    js = fill_message_rows(js_layout.template, T, t_ns, js_layout.stamp_offset, js_layout.position_offset, q)
    if links is None:
        tf_layout = cdr.transform_layout(ODOM_FRAME, base_frame)
        tf = fill_message_rows(tf_layout.template, T, t_ns, tf_layout.stamp_offset, tf_layout.rotation_offset, quat)
    else:
        if links.translation.shape[0] != T:
            raise InputError(f"link transforms have {links.translation.shape[0]} frames, the clip {T}")
        tf = _tf_rows(((ODOM_FRAME, base_frame), *links.edges), t_ns, quat, links)
    t0 = int(t_ns[0]) if T else 0

    # ids as mcap's Writer numbers them (from 1, in registration order)
    schemas = [
        Schema(id=i + 1, name=name, encoding="ros2msg", data=text.encode())
        for i, (name, text) in enumerate(SCHEMAS.items())
    ]
    sid = {sch.name: sch.id for sch in schemas}
    channels = [
        Channel(
            id=i + 1,
            topic=topic,
            message_encoding="cdr",
            schema_id=sid[schema],
            metadata={"offered_qos_profiles": offered_qos_profiles(depth, transient_local=latched)},
        )
        for i, (topic, schema, depth, latched) in enumerate(_CLIP_CHANNELS)
    ]
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            write_framed_mcap(
                fh,
                profile="ros2",
                library=f"smsl-dataset {_version()}",
                schemas=schemas,
                channels=channels,
                metadata=[Metadata(name=METADATA_NAME, metadata=record)],
                attachments=[
                    Attachment(create_time=0, log_time=t0, name=urdf_name, media_type=URDF_MEDIA_TYPE, data=urdf_bytes)
                ],
                lead=[LeadMessage(1, t0, cdr.encode_string(urdf_text), 0)],
                frame_channels=[2, 3],
                frame_rows=[js, tf],
                t_ns=t_ns,
                chunk_size=chunk_size,
            )
            fh.flush()
            os.fsync(fh.fileno())

    write_atomic(path, write)


def _tf_rows(pairs, t_ns: np.ndarray, base_quat: np.ndarray, links) -> np.ndarray:
    """(T, L) uint8 TFMessages: the base rotation (zero translation), then each link edge's pose."""
    layout = cdr.transforms_layout(pairs)
    T = t_ns.shape[0]
    rows = np.tile(np.frombuffer(layout.template, dtype=np.uint8), (T, 1))
    sec, nsec = cdr.split_ns(t_ns)
    stamp = np.concatenate([sec.view(np.uint8).reshape(T, 4), nsec.view(np.uint8).reshape(T, 4)], axis=1)
    for off in layout.stamp_offsets:
        rows[:, off : off + 8] = stamp
    r0 = layout.rotation_offsets[0]
    rows[:, r0 : r0 + 32] = np.ascontiguousarray(base_quat, dtype="<f8").view(np.uint8).reshape(T, 32)
    values = np.concatenate([links.translation, links.quat_xyzw], axis=2)  # (T, E, 7): translation, rotation
    v = np.ascontiguousarray(values, dtype="<f8").view(np.uint8).reshape(T, -1, 56)
    for e, off in enumerate(layout.rotation_offsets[1:]):
        rows[:, off - 24 : off + 32] = v[:, e]
    return rows


def fill_message_rows(
    template: bytes, T: int, t_ns: np.ndarray, stamp_off: int, values_off: int, values: np.ndarray
) -> np.ndarray:
    """(T, len(template)) uint8: the template with each frame's stamp and float64 values."""
    rows = np.tile(np.frombuffer(template, dtype=np.uint8), (T, 1))
    sec, nsec = cdr.split_ns(t_ns)
    rows[:, stamp_off : stamp_off + 4] = sec.view(np.uint8).reshape(T, 4)
    rows[:, stamp_off + 4 : stamp_off + 8] = nsec.view(np.uint8).reshape(T, 4)
    v = np.ascontiguousarray(values, dtype="<f8")
    rows[:, values_off : values_off + v.shape[1] * 8] = v.view(np.uint8).reshape(T, -1)
    return rows


def save_clip(clip: Clip, path: str | Path, *, link_tf: bool = True) -> None:
    """Write ``clip`` to ``path`` (MCAP, ROS 2 profile), atomically.

    The robot must be known to ``robots.load`` and the clip's joint names must be its joint names
    in its order; the URDF goes in as an attachment and on ``/robot_description``. ``link_tf``:
    each URDF link's pose on /tf as well (Pinocchio forward kinematics of the clip's joints)."""
    import robots

    if not isinstance(clip, Clip):
        raise InputError(f"save_clip needs a Clip, got {type(clip).__name__}")
    spec = robots.load(clip.robot)
    if tuple(clip.joint_names) != spec.joint_names:
        raise InputError(
            f"clip joint names {list(clip.joint_names)} are not {spec.name}'s joint order {list(spec.joint_names)}"
        )
    links = None
    if link_tf:
        from dataset_tools.clips.link_poses import link_transforms

        links = link_transforms(spec.pinocchio_model(), spec.urdf_text, clip.q, clip.joint_names)
    write_clip(
        path,
        links=links,
        robot=clip.robot,
        joint_names=clip.joint_names,
        fps=clip.fps,
        t_ns=clip.t_ns,
        q=clip.q,
        base_quat_xyzw=clip.base_quat_xyzw,
        urdf_text=spec.urdf_text,
        urdf_name=spec.urdf_path.name,
        urdf_sha256=spec.urdf_sha256,
        skill=clip.skill,
        meta=clip.meta,
        base_frame=spec.base_link,
    )


# ---------------------------------------------------------------- readers


@dataclass
class JointStateLog:
    """JointState messages of one topic, in file order. Names are the union over messages in
    first-seen order; a value is NaN where a message does not carry that joint."""

    topic: str
    t_ns: np.ndarray  # (T,) int64, header stamps
    log_time_ns: np.ndarray  # (T,) int64, MCAP log times
    names: tuple[str, ...]  # (m,)
    position: np.ndarray  # (T, m) float64 rad
    velocity: np.ndarray | None  # (T, m) rad/s, None when no message carries velocities
    effort: np.ndarray | None  # (T, m), None when no message carries efforts
    names_vary: bool = False  # not every message carries the same names in the same order
    first_name_change: int | None = None  # first frame whose names differ from frame 0's
    reader: str = "generic"  # "fast" or "generic"


@dataclass
class BaseLog:
    """odom -> base transforms of /tf, in file order."""

    t_ns: np.ndarray  # (T,) int64 header stamps
    quat_xyzw: np.ndarray  # (T, 4) float64
    translation: np.ndarray  # (T, 3) float64 m
    parent: str
    child: str


@dataclass
class JointMatch:
    """How a log's joint names map onto a robot's joint order."""

    index: np.ndarray  # (n,) column in the log for each robot joint, -1 when missing
    missing: tuple[str, ...]
    extra: tuple[str, ...]
    reordered: bool

    @property
    def complete(self) -> bool:
        return not self.missing

    def describe(self) -> str:
        parts = []
        if self.missing:
            parts.append(f"missing {', '.join(self.missing)}")
        if self.extra:
            parts.append(f"extra (ignored) {', '.join(self.extra)}")
        if self.reordered:
            parts.append("in a different order (reordered)")
        return "; ".join(parts) or "names match"


def match_joint_names(log_names, robot_names) -> JointMatch:
    pos = {name: i for i, name in enumerate(log_names)}
    index = np.array([pos.get(name, -1) for name in robot_names], dtype=np.int64)
    missing = tuple(n for n in robot_names if n not in pos)
    extra = tuple(n for n in log_names if n not in set(robot_names))
    present = [i for i in index if i >= 0]
    return JointMatch(index, missing, extra, reordered=present != sorted(present))


def select_joints(log: JointStateLog, robot_names) -> tuple[np.ndarray, JointMatch]:
    """q (T, n) in ``robot_names`` order (NaN columns for missing joints) and the match."""
    match = match_joint_names(log.names, robot_names)
    q = np.full((log.position.shape[0], len(robot_names)), np.nan)
    ok = match.index >= 0
    q[:, ok] = log.position[:, match.index[ok]]
    return q, match


@dataclass
class ClipFile:
    """What a clip file holds, decoded but not yet checked (``validate`` looks at this)."""

    path: Path
    scan: McapScan
    record: dict[str, str] | None  # smsl.clip metadata
    joint_states: JointStateLog | None
    base: BaseLog | None
    robot_description: str | None
    decode_problems: list[tuple[str, str]] = field(default_factory=list)  # (topic, problem)


def _channel_kind(scan: McapScan, topic: str, types: tuple[str, ...]):
    for ch in scan.topic_channels(topic):
        sch = scan.schema_of(ch)
        if sch is not None and sch.name in types and ch.message_encoding == "cdr":
            return ch
    return None


def _messages(scan: McapScan, channel_id: int):
    """(log_time, data bytes) of a channel, in file order (generic, one per message)."""
    for chunk in scan.chunks:
        t = chunk.table
        for i in np.flatnonzero(t.channel_id == channel_id):
            o, n = int(t.data_offset[i]), int(t.data_length[i])
            yield int(t.log_time[i]), chunk.records[o : o + n]


def _fixed_rows(scan: McapScan, channel_id: int) -> tuple[list[np.ndarray], np.ndarray] | None:
    """All messages of a channel as (T_i, L) uint8 matrices, one per chunk, when they share one
    length L. Messages at a constant stride in a chunk (the usual case) are a zero-copy view."""
    if scan.unchunked_messages:
        return None
    blocks, times, length = [], [], None
    for chunk in scan.chunks:
        t = chunk.table
        sel = t.channel_id == channel_id
        if not sel.any():
            continue
        lens = t.data_length[sel]
        if length is None:
            length = int(lens[0])
        if np.any(lens != length):
            return None
        off = t.data_offset[sel]
        step = np.diff(off)
        if off.size > 1 and np.all(step == step[0]):
            view = np.lib.stride_tricks.as_strided(
                t.buf[off[0] :], shape=(off.size, length), strides=(int(step[0]), 1), writeable=False
            )
        else:
            view = t.buf[off[:, None] + np.arange(length)]
        blocks.append(view)
        times.append(t.log_time[sel])
    if not blocks:
        return None
    return blocks, np.concatenate(times)


def _constant_except(blocks: list[np.ndarray], variable: list[tuple[int, int]]) -> bool:
    """Whether every row equals the first one outside the ``variable`` byte ranges."""
    first = blocks[0][0]
    fixed = np.ones(first.size, bool)
    for a, b in variable:
        fixed[a:b] = False
    # One comparison over whole rows (a message with many transforms has many short constant runs).
    return not any(bool(np.any((block != first)[:, fixed])) for block in blocks)


def _columns(blocks: list[np.ndarray], a: int, b: int, dtype: str) -> np.ndarray:
    """Bytes a:b of every row, as ``dtype`` values (T, (b - a) / itemsize)."""
    return np.concatenate([np.ascontiguousarray(block[:, a:b]) for block in blocks]).view(dtype)


def _stamps(blocks: list[np.ndarray], off: int) -> np.ndarray:
    sec = _columns(blocks, off, off + 4, "<i4").ravel().astype(np.int64)
    nsec = _columns(blocks, off + 4, off + 8, "<u4").ravel().astype(np.int64)
    return sec * 1_000_000_000 + nsec


def _fast_joint_states(scan: McapScan, channel, topic: str) -> JointStateLog | None:
    fixed = _fixed_rows(scan, channel.id)
    if fixed is None:
        return None
    blocks, log_time = fixed
    try:
        first = cdr.decode_joint_state(blocks[0][0].tobytes())
    except cdr.CdrError:
        return None  # the generic path reports the message
    if not first.little_endian or first.velocity.size or first.effort.size:
        return None
    layout = cdr.joint_state_layout(first.names, first.frame_id)
    n = len(first.names)
    if len(layout.template) != blocks[0].shape[1] or layout.position_offset != first.position_offset:
        return None
    po, so = layout.position_offset, layout.stamp_offset
    if not _constant_except(blocks, [(so, so + 8), (po, po + 8 * n)]):
        return None
    q = _columns(blocks, po, po + 8 * n, "<f8").astype(np.float64)
    return JointStateLog(topic, _stamps(blocks, so), log_time, tuple(first.names), q, None, None, reader="fast")


def _generic_joint_states(scan: McapScan, channel, topic: str) -> JointStateLog:
    return decode_joint_state_messages(topic, _messages(scan, channel.id))


def decode_joint_state_messages(topic: str, messages) -> JointStateLog:
    """A JointStateLog from (log_time ns, CDR bytes) pairs in file order, one message at a time
    (the generic path; also used for messages that come from other containers, e.g. sqlite3 bags)."""
    index: dict[str, int] = {}
    stamps, logs, rows = [], [], []
    first_names, first_change = None, None
    any_vel = any_eff = False
    for k, (log_time, data) in enumerate(messages):
        try:
            msg = cdr.decode_joint_state(data)
        except cdr.CdrError as exc:
            raise InputError(f"{topic} message {k} does not decode as JointState: {exc}") from None
        if first_names is None:
            first_names = msg.names
        elif first_change is None and msg.names != first_names:
            first_change = k
        cols = [index.setdefault(name, len(index)) for name in msg.names]
        for label, arr in (("position", msg.position), ("velocity", msg.velocity), ("effort", msg.effort)):
            if arr.size not in (0, len(cols)):
                raise InputError(f"{topic} message {k}: {len(cols)} names but {arr.size} {label} values")
        any_vel |= msg.velocity.size > 0
        any_eff |= msg.effort.size > 0
        stamps.append(msg.stamp_ns)
        logs.append(log_time)
        rows.append((cols, msg.position, msg.velocity, msg.effort))
    m = len(index)
    T = len(rows)
    pos = np.full((T, m), np.nan)
    vel = np.full((T, m), np.nan) if any_vel else None
    eff = np.full((T, m), np.nan) if any_eff else None
    for i, (cols, p, v, e) in enumerate(rows):
        if p.size:
            pos[i, cols] = p
        if v.size and vel is not None:
            vel[i, cols] = v
        if e.size and eff is not None:
            eff[i, cols] = e
    return JointStateLog(
        topic,
        np.array(stamps, dtype=np.int64),
        np.array(logs, dtype=np.int64),
        tuple(index),
        pos,
        vel,
        eff,
        names_vary=first_change is not None,
        first_name_change=first_change,
        reader="generic",
    )


def _fast_base(scan: McapScan, channel) -> BaseLog | None:
    fixed = _fixed_rows(scan, channel.id)
    if fixed is None:
        return None
    blocks, _ = fixed
    try:
        transforms, le = cdr.decode_tf_message(blocks[0][0].tobytes())
    except cdr.CdrError:
        return None
    if not le or not transforms:
        return None
    tr = transforms[0]
    layout = cdr.transforms_layout([(t.parent, t.child) for t in transforms])
    ro, so = layout.rotation_offsets[0], layout.stamp_offsets[0]
    if len(layout.template) != blocks[0].shape[1] or list(layout.rotation_offsets) != [t.rotation_offset for t in transforms]:
        return None
    # Only the base transform is read: every message must lay out the transform count and the base
    # transform (frame ids) as the first one does; the link transforms after it may vary.
    if not _constant_except([block[:, : ro + 32] for block in blocks], [(so, so + 8), (ro - 24, ro + 32)]):
        return None
    quat = _columns(blocks, ro, ro + 32, "<f8").astype(np.float64)
    trans = _columns(blocks, ro - 24, ro, "<f8").astype(np.float64)
    return BaseLog(_stamps(blocks, so), quat, trans, tr.parent, tr.child)


def _generic_base(scan: McapScan, channel, base_frame: str) -> BaseLog:
    stamps, quats, trans, parent = [], [], [], ODOM_FRAME
    for k, (_, data) in enumerate(_messages(scan, channel.id)):
        try:
            transforms, _ = cdr.decode_tf_message(data, until_child=base_frame)
        except cdr.CdrError as exc:
            raise InputError(f"{TOPIC_TF} message {k} does not decode as TFMessage: {exc}") from None
        for tr in transforms:
            if tr.child == base_frame:
                parent = tr.parent
                stamps.append(tr.stamp_ns)
                quats.append(tr.rotation_xyzw)
                trans.append(tr.translation)
    return BaseLog(
        np.array(stamps, dtype=np.int64),
        np.array(quats, dtype=np.float64).reshape(-1, 4),
        np.array(trans, dtype=np.float64).reshape(-1, 3),
        parent,
        base_frame,
    )


def read_clip_file(path: str | Path, scanned: McapScan | None = None, fast: bool = True) -> ClipFile:
    """Decode a clip file's topics and metadata without judging them (raises InputError only when
    the container cannot be read at all). ``fast=False`` forces the generic per-message path."""
    path = Path(path)
    s = scanned if scanned is not None else scan(path)
    if s.fatal:
        raise InputError(s.fatal.message, path)
    record = s.metadata_record(METADATA_NAME)
    base_frame = (record or {}).get("base_frame", "base_link")
    problems: list[tuple[str, str]] = []
    js = base = desc = None
    ch = _channel_kind(s, TOPIC_JOINT_STATES, JOINT_STATE_TYPES)
    if ch is not None:
        try:
            js = (fast and _fast_joint_states(s, ch, TOPIC_JOINT_STATES)) or _generic_joint_states(
                s, ch, TOPIC_JOINT_STATES
            )
        except InputError as exc:
            problems.append((TOPIC_JOINT_STATES, exc.problem))
    ch = _channel_kind(s, TOPIC_TF, TF_TYPES)
    if ch is not None:
        try:
            quick = _fast_base(s, ch) if fast else None
            base = quick if quick is not None and quick.child == base_frame else _generic_base(s, ch, base_frame)
        except InputError as exc:
            problems.append((TOPIC_TF, exc.problem))
    ch = _channel_kind(s, TOPIC_ROBOT_DESCRIPTION, STRING_TYPES)
    if ch is not None:
        for _, data in _messages(s, ch.id):
            try:
                desc = cdr.decode_string(data)
            except cdr.CdrError as exc:
                problems.append((TOPIC_ROBOT_DESCRIPTION, f"does not decode as String: {exc}"))
            break
    return ClipFile(path, s, record, js, base, desc, problems)


def read_joint_states(
    path: str | Path,
    topic: str | None = None,
    *,
    scanned: McapScan | None = None,
    allow_truncated: bool = False,
) -> JointStateLog:
    """The JointState messages of an MCAP file that any ROS 2 tool wrote (generic reader).

    ``topic`` defaults to the one JointState topic in the file (``/joint_states`` if several).
    Raises InputError with the reason when the file has no usable JointState topic.
    ``allow_truncated``: a file cut short (a recorder killed before it wrote its summary) gives
    the messages of its complete chunks instead of an error."""
    path = Path(path)
    s = scanned if scanned is not None else scan(path)
    fatal = s.fatal
    if fatal and not (allow_truncated and fatal.id == "container.truncated" and s.chunks):
        raise InputError(fatal.message, path)
    found = []
    for ch in s.channels.values():
        sch = s.schema_of(ch)
        if sch is not None and sch.name in JOINT_STATE_TYPES and (topic is None or ch.topic == topic):
            found.append(ch)
    if not found:
        listing = (
            ", ".join(
                f"{c.topic} ({s.schema_of(c).name if s.schema_of(c) else 'no schema'})" for c in s.channels.values()
            )
            or "none"
        )
        want = f"topic {topic}" if topic else "sensor_msgs/msg/JointState topic"
        raise InputError(f"no {want}; topics: {listing}", path)
    if len(found) > 1:
        named = [c for c in found if c.topic == TOPIC_JOINT_STATES]
        if not named:
            raise InputError(f"several JointState topics ({', '.join(c.topic for c in found)}): choose one", path)
        found = named
    ch = found[0]
    if ch.message_encoding != "cdr":
        raise InputError(f"{ch.topic} has message encoding '{ch.message_encoding}', not cdr", path)
    if s.unchunked_messages:
        raise InputError("messages outside chunks are not supported", path)
    try:
        return _fast_joint_states(s, ch, ch.topic) or _generic_joint_states(s, ch, ch.topic)
    except InputError as exc:
        raise InputError(exc.problem, path) from None


def load_clip(path: str | Path, *, fast: bool = True) -> Clip:
    """Read a clip written by ``save_clip`` (or any file in the clip layout).

    Raises InputError naming the file and the problem when it cannot be used as a clip; run
    ``smsl-dataset validate`` for the full list of findings. ``fast=False`` decodes message by
    message (the generic path; same result, for comparison and benchmarks)."""
    path = Path(path)
    cf = read_clip_file(path, fast=fast)
    rec = cf.record
    if rec is None:
        has_js = any(
            (sch := cf.scan.schema_of(c)) is not None and sch.name in JOINT_STATE_TYPES
            for c in cf.scan.channels.values()
        )
        hint = "; it has a JointState topic: convert it as a robot log" if has_js else " and no JointState topic"
        raise InputError(f"not an smsl clip: no '{METADATA_NAME}' metadata record{hint}", path)
    for topic, problem in cf.decode_problems:
        raise InputError(f"{topic}: {problem}", path)
    try:
        version = int(rec.get("schema_version", "0"))
        joint_names = tuple(json.loads(rec["joint_names"]))
        fps = float(rec["fps"])
        robot = rec["robot"]
        meta = record_meta(rec)
    except (KeyError, ValueError, TypeError) as exc:
        raise InputError(f"'{METADATA_NAME}' metadata record is incomplete or malformed ({exc!r})", path) from None
    if not 1 <= version <= SCHEMA_VERSION:
        raise InputError(
            f"clip schema version {version} is not supported (this reader knows 1..{SCHEMA_VERSION})", path
        )
    if rec.get("quaternion_order", QUATERNION_ORDER) != QUATERNION_ORDER:
        raise InputError(f"quaternion order '{rec['quaternion_order']}' is not {QUATERNION_ORDER}", path)
    import robots

    try:
        spec = robots.load(robot)
    except robots.RobotDescriptionError as exc:
        raise InputError(str(exc), path) from None
    if joint_names != spec.joint_names:
        match = match_joint_names(joint_names, spec.joint_names)
        raise InputError(
            f"clip joint names are not {spec.name}'s {len(spec.joint_names)} joints in order: {match.describe()}", path
        )
    js, base = cf.joint_states, cf.base
    if js is None:
        raise InputError(f"no {TOPIC_JOINT_STATES} topic (sensor_msgs/msg/JointState, cdr)", path)
    if base is None:
        raise InputError(f"no {TOPIC_TF} topic (tf2_msgs/msg/TFMessage, cdr)", path)
    q, match = select_joints(js, joint_names)
    if not match.complete:
        raise InputError(f"{TOPIC_JOINT_STATES} lacks joints of the clip: {match.describe()}", path)
    if base.t_ns.shape != js.t_ns.shape or np.any(base.t_ns != js.t_ns):
        raise InputError(
            f"{TOPIC_TF} has {base.t_ns.size} {base.parent}->{base.child} transforms that do not match the "
            f"{js.t_ns.size} joint states one to one",
            path,
        )
    try:
        return Clip(
            robot=robot,
            joint_names=joint_names,
            fps=fps,
            t_ns=js.t_ns,
            q=q,
            base_quat_xyzw=base.quat_xyzw,
            skill=rec.get("skill"),
            meta=meta,
        )
    except InputError as exc:
        raise InputError(exc.problem, path) from None
