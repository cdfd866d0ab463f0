"""CDR (XCDR1, as ROS 2 serialises messages) for the three message types a clip carries.

Alignment is relative to the byte after the 4-byte encapsulation header; strings carry their
terminating NUL in the length. The encoders return a byte template plus the offsets of the fields
that change from frame to frame, so that the MCAP writer and the fast reader can fill or read
those fields for all frames at once with numpy.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

ENCAPSULATION_LE = b"\x00\x01\x00\x00"  # CDR_LE representation identifier + options
ENCAPSULATION_BE = b"\x00\x00\x00\x00"  # CDR_BE


class CdrError(ValueError):
    """A message whose bytes do not decode as the expected type."""


class _Writer:
    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION_LE)

    @property
    def offset(self) -> int:  # absolute offset in the message bytes
        return len(self.buf)

    def align(self, n: int) -> None:
        self.buf.extend(b"\x00" * (-(len(self.buf) - 4) % n))

    def u32(self, v: int) -> None:
        self.align(4)
        self.buf.extend(struct.pack("<I", v))

    def i32(self, v: int) -> None:
        self.align(4)
        self.buf.extend(struct.pack("<i", v))

    def string(self, s: str) -> None:
        raw = s.encode() + b"\x00"
        self.u32(len(raw))
        self.buf.extend(raw)

    def f64s(self, values) -> int:
        values = np.asarray(values, dtype="<f8")
        if values.size:  # CDR pads before the first element only
            self.align(8)
        start = self.offset
        self.buf.extend(values.tobytes())
        return start


class _Reader:
    def __init__(self, data: bytes | memoryview) -> None:
        data = bytes(data)
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise CdrError(f"unknown CDR encapsulation {data[:4].hex()}")
        self.data = data
        self.le = data[1] == 1
        self.e = "<" if self.le else ">"
        self.pos = 4

    def align(self, n: int) -> None:
        self.pos += -(self.pos - 4) % n

    def _take(self, fmt: str, size: int):
        self.align(size)
        if self.pos + size > len(self.data):
            raise CdrError("message ends early")
        (v,) = struct.unpack_from(self.e + fmt, self.data, self.pos)
        self.pos += size
        return v

    def u32(self) -> int:
        return self._take("I", 4)

    def i32(self) -> int:
        return self._take("i", 4)

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > len(self.data):
            raise CdrError("bad string length")
        raw = self.data[self.pos : self.pos + n - 1]
        self.pos += n
        return raw.decode("utf-8", errors="replace")

    def f64s(self, count: int) -> tuple[np.ndarray, int]:
        if count:  # CDR pads before the first element only
            self.align(8)
        start = self.pos
        end = start + 8 * count
        if end > len(self.data):
            raise CdrError("float64 sequence runs past the message end")
        self.pos = end
        return np.frombuffer(self.data, dtype=self.e + "f8", count=count, offset=start).astype(np.float64), start

    def seq_len(self, item_size: int) -> int:
        n = self.u32()
        if n * item_size > len(self.data) - self.pos:
            raise CdrError(f"sequence length {n} exceeds the message")
        return n


# ---------------------------------------------------------------- sensor_msgs/msg/JointState


@dataclass(frozen=True)
class JointStateLayout:
    """Byte template of a JointState with fixed names and positions only (velocity, effort empty)."""

    template: bytes
    stamp_offset: int  # int32 sec, then uint32 nanosec
    position_offset: int  # n float64
    n: int


def joint_state_layout(names: tuple[str, ...] | list[str], frame_id: str = "") -> JointStateLayout:
    w = _Writer()
    stamp = w.offset
    w.i32(0)
    w.u32(0)
    w.string(frame_id)
    w.u32(len(names))
    for name in names:
        w.string(name)
    w.u32(len(names))
    pos = w.f64s(np.zeros(len(names)))
    w.u32(0)  # velocity: empty (clips are joint-position only)
    w.u32(0)  # effort: empty
    return JointStateLayout(bytes(w.buf), stamp, pos, len(names))


def encode_joint_state(sec: int, nanosec: int, names, position, velocity=(), effort=(), frame_id: str = "") -> bytes:
    """One JointState message (general form, used by tests and foreign-file fixtures)."""
    w = _Writer()
    w.i32(sec)
    w.u32(nanosec)
    w.string(frame_id)
    w.u32(len(names))
    for name in names:
        w.string(name)
    for values in (position, velocity, effort):
        w.u32(len(values))
        if len(values):
            w.f64s(values)
    return bytes(w.buf)


@dataclass
class JointStateMessage:
    sec: int
    nanosec: int
    frame_id: str
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    position_offset: int  # byte offset of position[0] in the message
    little_endian: bool

    @property
    def stamp_ns(self) -> int:
        return self.sec * 1_000_000_000 + self.nanosec


def decode_joint_state(data: bytes | memoryview) -> JointStateMessage:
    r = _Reader(data)
    sec, nanosec = r.i32(), r.u32()
    frame_id = r.string()
    names = [r.string() for _ in range(r.seq_len(5))]
    position, pos_off = r.f64s(r.seq_len(8))
    velocity, _ = r.f64s(r.seq_len(8))
    effort, _ = r.f64s(r.seq_len(8))
    return JointStateMessage(sec, nanosec, frame_id, names, position, velocity, effort, pos_off, r.le)


# ---------------------------------------------------------------- tf2_msgs/msg/TFMessage


@dataclass(frozen=True)
class TransformLayout:
    """Byte template of a TFMessage with one transform and zero translation."""

    template: bytes
    stamp_offset: int
    rotation_offset: int  # 4 float64, x y z w


def transform_layout(parent: str, child: str) -> TransformLayout:
    w = _Writer()
    w.u32(1)
    stamp = w.offset
    w.i32(0)
    w.u32(0)
    w.string(parent)
    w.string(child)
    w.f64s(np.zeros(3))  # translation: the clip has no base position
    rot = w.f64s(np.array([0.0, 0.0, 0.0, 1.0]))
    return TransformLayout(bytes(w.buf), stamp, rot)


@dataclass(frozen=True)
class TransformsLayout:
    """Byte template of a TFMessage with several transforms (identity), and where each one's
    stamp and rotation lie; its translation is the 3 float64 just before its rotation."""

    template: bytes
    stamp_offsets: tuple[int, ...]
    rotation_offsets: tuple[int, ...]  # 4 float64 each, x y z w


def transforms_layout(pairs: list[tuple[str, str]] | tuple[tuple[str, str], ...]) -> TransformsLayout:
    """(parent, child) frame ids, in message order."""
    w = _Writer()
    w.u32(len(pairs))
    stamps, rots = [], []
    for parent, child in pairs:
        w.align(4)
        stamps.append(w.offset)
        w.i32(0)
        w.u32(0)
        w.string(parent)
        w.string(child)
        w.f64s(np.zeros(3))
        rots.append(w.f64s(np.array([0.0, 0.0, 0.0, 1.0])))
    return TransformsLayout(bytes(w.buf), tuple(stamps), tuple(rots))


@dataclass
class TransformMessage:
    sec: int
    nanosec: int
    parent: str
    child: str
    translation: np.ndarray  # (3,)
    rotation_xyzw: np.ndarray  # (4,)
    rotation_offset: int

    @property
    def stamp_ns(self) -> int:
        return self.sec * 1_000_000_000 + self.nanosec


def decode_tf_message(data: bytes | memoryview, until_child: str | None = None) -> tuple[list[TransformMessage], bool]:
    """The transforms of a TFMessage and whether it is little-endian; with ``until_child``, those
    up to the first one whose child frame it is (a clip's base transform comes first)."""
    r = _Reader(data)
    out = []
    for _ in range(r.seq_len(4)):
        sec, nanosec = r.i32(), r.u32()
        parent = r.string()
        child = r.string()
        translation, _ = r.f64s(3)
        rotation, rot_off = r.f64s(4)
        out.append(TransformMessage(sec, nanosec, parent, child, translation, rotation, rot_off))
        if child == until_child:
            break
    return out, r.le


# ---------------------------------------------------------------- sensor_msgs/msg/Imu


@dataclass(frozen=True)
class ImuLayout:
    """Byte template of an Imu carrying an orientation only (angular velocity and linear
    acceleration marked absent: covariance[0] = -1, the message's convention)."""

    template: bytes
    stamp_offset: int
    orientation_offset: int  # 4 float64, x y z w


def imu_layout(frame_id: str = "imu_link") -> ImuLayout:
    w = _Writer()
    stamp = w.offset
    w.i32(0)
    w.u32(0)
    w.string(frame_id)
    rot = w.f64s(np.array([0.0, 0.0, 0.0, 1.0]))
    w.f64s(np.zeros(9))  # orientation covariance: unknown
    for _ in range(2):  # angular velocity, linear acceleration: not provided
        w.f64s(np.zeros(3))
        w.f64s(np.r_[-1.0, np.zeros(8)])
    return ImuLayout(bytes(w.buf), stamp, rot)


def decode_imu_orientation(data: bytes | memoryview) -> tuple[int, np.ndarray, int, bool]:
    """(header stamp ns, orientation (4,) x y z w, byte offset of the orientation, little-endian)
    of a sensor_msgs/msg/Imu."""
    r = _Reader(data)
    sec, nanosec = r.i32(), r.u32()
    r.string()
    quat, offset = r.f64s(4)
    r.f64s(9 + 3 + 9 + 3 + 9)  # the rest must be there
    return sec * 1_000_000_000 + nanosec, quat, offset, r.le


# ---------------------------------------------------------------- std_msgs/msg/String


def encode_string(text: str) -> bytes:
    w = _Writer()
    w.string(text)
    return bytes(w.buf)


def decode_string(data: bytes | memoryview) -> str:
    return _Reader(data).string()


def split_ns(t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """builtin_interfaces/Time (sec int32, nanosec uint32) from int64 nanoseconds (T,)."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    return (t_ns // 1_000_000_000).astype("<i4"), (t_ns % 1_000_000_000).astype("<u4")
