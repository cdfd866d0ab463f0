"""JointLog: what a log source reader produces (the input of mapping and processing)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from dataset_tools.files import InputError


@dataclass
class JointLog:
    """Joint readings of one log, as stored: sample order, names and units of the source.

    Samples may be out of order or repeat a stamp (``processing`` sorts and dedupes); values may
    be NaN where a message did not carry a joint. The base orientation, when the log has one,
    comes at its own times.
    """

    path: str  # the log (file or bag folder)
    format: str  # source format, e.g. "rosbag2-mcap", "rosbag2-sqlite3", "csv", "npz"
    t_ns: np.ndarray  # (T,) int64 sample stamps (source clock; any origin)
    names: tuple[str, ...]  # (m,) source joint names
    position: np.ndarray  # (T, m) float64, source units (rad for ROS JointState)
    units: str | None = None  # "rad"/"deg" when the source says so, None when unknown (CSV, NPZ)
    base_t_ns: np.ndarray | None = None  # (K,) int64 stamps of the base orientation
    base_quat_xyzw: np.ndarray | None = None  # (K, 4) float64 base orientation, x y z w
    base_source: str | None = None  # where the orientation came from, e.g. "/imu (sensor_msgs/msg/Imu)"
    details: dict = field(default_factory=dict)  # reader facts for provenance (topic, files, ...)
    notes: list[str] = field(default_factory=list)  # things the user should know (e.g. a truncated file)

    def __post_init__(self) -> None:
        self.t_ns = np.asarray(self.t_ns, dtype=np.int64)
        self.names = tuple(str(n) for n in self.names)
        self.position = np.asarray(self.position, dtype=np.float64)
        T = self.t_ns.shape[0]
        if self.position.shape != (T, len(self.names)):
            raise InputError(
                f"log arrays disagree: {T} stamps, positions {self.position.shape}, {len(self.names)} names", self.path
            )
        if len(set(self.names)) != len(self.names):
            raise InputError(f"joint names repeat: {list(self.names)}", self.path)
        if (self.base_t_ns is None) != (self.base_quat_xyzw is None):
            raise InputError("base orientation needs both stamps and quaternions", self.path)
        if self.base_t_ns is not None:
            self.base_t_ns = np.asarray(self.base_t_ns, dtype=np.int64)
            self.base_quat_xyzw = np.asarray(self.base_quat_xyzw, dtype=np.float64)
            if self.base_quat_xyzw.shape != (self.base_t_ns.shape[0], 4):
                raise InputError(
                    f"base orientation: {self.base_t_ns.shape[0]} stamps but quaternions {self.base_quat_xyzw.shape}",
                    self.path,
                )

    @property
    def num_samples(self) -> int:
        return int(self.t_ns.shape[0])
