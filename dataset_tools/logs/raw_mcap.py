"""Raw robot logs as ROS 2 MCAP: /joint_states (sensor_msgs/msg/JointState) at the recorded rate
and, when the source has one, /imu (sensor_msgs/msg/Imu, orientation only).

This is what ``smsl-dataset record`` writes and what ``convert`` reads like any other bag. The
incremental writer flushes a chunk at least every ``flush_s`` so that a killed recorder loses
at most that much; a file cut short that way has no summary, and the readers take its complete
chunks (``mcap_io.read_joint_states(..., allow_truncated=True)``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from dataset_tools.clips import cdr
from dataset_tools.clips.mcap_io import SCHEMAS, TOPIC_JOINT_STATES, _version, fill_message_rows, offered_qos_profiles
from dataset_tools.files import InputError, write_atomic

TOPIC_IMU = "/imu"
IMU_TYPE = "sensor_msgs/msg/Imu"
RAW_METADATA_NAME = "smsl.raw_log"
_SEP = "=" * 80
IMU_SCHEMA = (
    "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\n"
    "geometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\n"
    "geometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n"
    f"{_SEP}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
    f"{_SEP}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
    f"{_SEP}\nMSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    f"{_SEP}\nMSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
)
MAX_STAMP_NS = 2**31 * 1_000_000_000  # builtin_interfaces/Time has int32 seconds


class RawLogWriter:
    """Append joint readings to a raw-log MCAP as they arrive (``record``).

    Chunks are small and flushed to the OS at least every ``flush_s`` seconds, so a process
    killed with SIGKILL leaves every sample older than that readable. ``close()`` writes the
    summary; use it as a context manager."""

    def __init__(self, path: str | Path, *, source: str = "", flush_s: float = 0.25, chunk_size: int = 64 << 10):
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")
        self._w = Writer(self._fh, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_data_crcs=True)
        self._w.start(profile="ros2", library=f"smsl-dataset {_version()}")
        self._js_schema = self._w.register_schema(
            "sensor_msgs/msg/JointState", "ros2msg", SCHEMAS["sensor_msgs/msg/JointState"].encode()
        )
        self._js = self._w.register_channel(
            TOPIC_JOINT_STATES, "cdr", self._js_schema, {"offered_qos_profiles": offered_qos_profiles(10, False)}
        )
        self._imu: int | None = None
        self._json_channels: dict[str, int] = {}
        self._imu_layout = cdr.imu_layout()
        self._w.add_metadata(RAW_METADATA_NAME, {"source": source, "writer": f"smsl-dataset {_version()}"})
        self.flush_s = flush_s
        self._last_flush = time.monotonic()
        self.count = 0
        self._pending = False
        self.closed = False

    def add(self, t_ns: int, names, position, *, quat_xyzw=None, velocity=(), log_time_ns: int | None = None) -> None:
        """One sample: stamp (ns, sensor clock), names, positions rad, optional base quaternion."""
        if not 0 <= t_ns < MAX_STAMP_NS:
            raise InputError(f"sample stamp {t_ns} ns is outside ROS time [0, 2^31 s)", self.path)
        log_time = int(t_ns if log_time_ns is None else log_time_ns)
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        data = cdr.encode_joint_state(sec, nsec, list(names), position, velocity)
        self._w.add_message(self._js, log_time=log_time, data=data, publish_time=log_time, sequence=self.count)
        if quat_xyzw is not None:
            if self._imu is None:
                sid = self._w.register_schema(IMU_TYPE, "ros2msg", IMU_SCHEMA.encode())
                self._imu = self._w.register_channel(
                    TOPIC_IMU, "cdr", sid, {"offered_qos_profiles": offered_qos_profiles(10, False)}
                )
            self._w.add_message(
                self._imu,
                log_time=log_time,
                data=_imu_bytes(self._imu_layout, t_ns, quat_xyzw),
                publish_time=log_time,
                sequence=self.count,
            )
        self.count += 1
        self._pending = True
        self.flush_if_due(time.monotonic())

    def add_json(self, topic: str, t_ns: int, obj: dict) -> None:
        """A JSON message on a schemaless side channel (e.g. the deploy runtime's per-cycle record
        beside its sensor readings); ``convert`` reads /joint_states and /imu and ignores it."""
        import json

        if topic not in self._json_channels:
            self._json_channels[topic] = self._w.register_channel(topic, "json", 0)
        data = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
        self._w.add_message(self._json_channels[topic], log_time=int(t_ns), data=data, publish_time=int(t_ns),
                            sequence=self.count)
        self._pending = True

    def flush_if_due(self, now: float) -> None:
        """Flush when samples have waited ``flush_s`` (call it also while no samples arrive)."""
        if self._pending and now - self._last_flush >= self.flush_s:
            self.flush()
            self._last_flush = now

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the OS (survives a SIGKILL)."""
        self._w.flush()
        self._pending = False

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self._w.finish()
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()

    def __enter__(self) -> RawLogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _imu_bytes(layout: cdr.ImuLayout, t_ns: int, quat_xyzw) -> bytes:
    buf = bytearray(layout.template)
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    buf[layout.stamp_offset : layout.stamp_offset + 8] = (
        np.array([sec], "<i4").tobytes() + np.array([nsec], "<u4").tobytes()
    )
    o = layout.orientation_offset
    buf[o : o + 32] = np.asarray(quat_xyzw, dtype="<f8").tobytes()
    return bytes(buf)


def write_raw_log(
    path: str | Path,
    t_ns: np.ndarray,
    names,
    position: np.ndarray,
    *,
    quat_xyzw: np.ndarray | None = None,
    chunk_size: int = 1 << 20,
) -> None:
    """Write a whole raw log at once (tests, benchmarks): t_ns (T,) int64, position (T, m) rad,
    optional quat_xyzw (T, 4) on /imu at the same stamps. Atomic (temporary file, then rename)."""
    from mcap.writer import CompressionType, Writer

    path = Path(path)
    t_ns = np.asarray(t_ns, dtype=np.int64)
    position = np.asarray(position, dtype=np.float64)
    T = t_ns.shape[0]
    if position.shape != (T, len(names)):
        raise InputError(f"raw log arrays disagree: {T} stamps, positions {position.shape}, {len(names)} names")
    if T and (t_ns.min() < 0 or t_ns.max() >= MAX_STAMP_NS):
        raise InputError("raw log stamps must lie in [0, 2^31) s (ROS time, int32 seconds)")
    js_layout = cdr.joint_state_layout(tuple(names))
    rows = fill_message_rows(js_layout.template, T, t_ns, js_layout.stamp_offset, js_layout.position_offset, position)
    imu_rows = None
    if quat_xyzw is not None:
        lay = cdr.imu_layout()
        imu_rows = fill_message_rows(lay.template, T, t_ns, lay.stamp_offset, lay.orientation_offset, quat_xyzw)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            w = Writer(fh, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_data_crcs=True)
            w.start(profile="ros2", library=f"smsl-dataset {_version()}")
            sid = w.register_schema(
                "sensor_msgs/msg/JointState", "ros2msg", SCHEMAS["sensor_msgs/msg/JointState"].encode()
            )
            ch = w.register_channel(
                TOPIC_JOINT_STATES, "cdr", sid, {"offered_qos_profiles": offered_qos_profiles(10, False)}
            )
            ch_imu = None
            if imu_rows is not None:
                sid = w.register_schema(IMU_TYPE, "ros2msg", IMU_SCHEMA.encode())
                ch_imu = w.register_channel(
                    TOPIC_IMU, "cdr", sid, {"offered_qos_profiles": offered_qos_profiles(10, False)}
                )
            w.add_metadata(RAW_METADATA_NAME, {"source": "write_raw_log", "writer": f"smsl-dataset {_version()}"})
            add = w.add_message
            for i, t in enumerate(t_ns.tolist()):
                add(ch, log_time=t, data=rows[i].tobytes(), publish_time=t, sequence=i)
                if ch_imu is not None:
                    add(ch_imu, log_time=t, data=imu_rows[i].tobytes(), publish_time=t, sequence=i)
            w.finish()

    write_atomic(path, write)
