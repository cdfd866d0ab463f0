"""Ground-truth robot logs for the log tests: known joint and base motion, written as ROS 2 bags
(rosbags' own writer, MCAP or sqlite3), CSV or NPZ, with the defects the converter must handle."""

from __future__ import annotations

from pathlib import Path

import numpy as np

SOLO8 = ("FL_HFE", "FL_KFE", "FR_HFE", "FR_KFE", "HL_HFE", "HL_KFE", "HR_HFE", "HR_KFE")
T0_NS = 1_700_000_000 * 10**9  # epoch stamps, as a real robot computer writes them
DEFAULT = np.array([0.8, -1.5, 0.8, -1.5, -0.8, 1.5, -0.8, 1.5])  # a standing pose inside the limits
AXIS = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])


def q_true(t_s: np.ndarray) -> np.ndarray:
    """(T, 8) rad: each joint a sinusoid around the standing pose (moving from t = 0)."""
    t = np.asarray(t_s, dtype=np.float64)[:, None]
    k = np.arange(8)
    return DEFAULT + 0.3 * np.sin(2 * np.pi * (0.7 + 0.1 * k) * t + 0.5 + k)


def quat_true(t_s: np.ndarray) -> np.ndarray:
    """(T, 4) x y z w: rotation about a fixed axis at a constant rate (slerp is exact on it)."""
    angle = 0.1 + 0.2 * np.asarray(t_s, dtype=np.float64)
    s = np.sin(angle / 2)[:, None]
    return np.hstack([AXIS * s, np.cos(angle / 2)[:, None]])


def _stamp(typestore, ns: int):
    Time = typestore.types["builtin_interfaces/msg/Time"]
    return Time(sec=int(ns // 10**9), nanosec=int(ns % 10**9))


def write_bag(
    path: Path,
    storage: str = "mcap",
    *,
    duration_s: float = 6.0,
    rate_hz: float = 500.0,
    gap_s: tuple[float, float] | None = (3.0, 3.5),
    duplicates: int = 7,
    swaps: int = 5,
    imu_hz: float | None = 100.0,
    extra_joint_topic: bool = False,
    joint_topic: str = "/joint_states",
    times: tuple[float, float] | None = None,
) -> dict:
    """A rosbag2 bag (folder with metadata.yaml) of joints at ``rate_hz`` with names in a shuffled
    order per message, ``swaps`` pairs of messages written out of order, ``duplicates`` messages
    written twice, no samples in ``gap_s``, and an Imu topic. Returns the facts for the checks."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Imu = ts.types["sensor_msgs/msg/Imu"]
    Quaternion = ts.types["geometry_msgs/msg/Quaternion"]
    Vector3 = ts.types["geometry_msgs/msg/Vector3"]
    rng = np.random.default_rng(4)
    a, b = times if times is not None else (0.0, duration_s)
    k = np.arange(int(round(a * rate_hz)), int(round(b * rate_hz)) + 1)
    t_rel_ns = np.round(k * (1e9 / rate_hz)).astype(np.int64)
    if gap_s is not None:
        t_rel_ns = t_rel_ns[(t_rel_ns < gap_s[0] * 1e9) | (t_rel_ns >= gap_s[1] * 1e9)]
    q = q_true(t_rel_ns * 1e-9)
    order = list(range(t_rel_ns.size))
    for i in rng.choice(np.arange(10, t_rel_ns.size - 10), swaps, replace=False):
        order[i], order[i + 1] = order[i + 1], order[i]
    dups = sorted(rng.choice(np.arange(10, t_rel_ns.size - 10), duplicates, replace=False).tolist())
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conn = w.add_connection(joint_topic, "sensor_msgs/msg/JointState", typestore=ts)
        conn2 = (
            w.add_connection("/other_joints", "sensor_msgs/msg/JointState", typestore=ts) if extra_joint_topic else None
        )
        imu = w.add_connection("/imu/data", "sensor_msgs/msg/Imu", typestore=ts) if imu_hz else None
        w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        for n, i in enumerate(order + dups):
            perm = rng.permutation(8)
            ns = T0_NS + int(t_rel_ns[i])
            msg = JointState(
                header=Header(stamp=_stamp(ts, ns), frame_id=""),
                name=[SOLO8[j] for j in perm],
                position=q[i, perm].copy(),
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            data = ts.serialize_cdr(msg, "sensor_msgs/msg/JointState")
            log_ns = T0_NS + int(round(a * 1e9)) + n * int(1e9 / rate_hz) + 150_000  # arrival order
            w.write(conn, log_ns, data)
            if conn2 is not None:
                w.write(conn2, log_ns, data)
        if imu_hz:
            ki = np.arange(int(round(a * imu_hz)), int(round(b * imu_hz)) + 1)
            ti = np.round(ki * (1e9 / imu_hz)).astype(np.int64)
            qi = quat_true(ti * 1e-9)
            zero = Vector3(x=0.0, y=0.0, z=0.0)
            for j in range(ti.size):
                ns = T0_NS + int(ti[j])
                x, y, z, wq = qi[j]
                m = Imu(
                    header=Header(stamp=_stamp(ts, ns), frame_id="imu"),
                    orientation=Quaternion(x=x, y=y, z=z, w=wq),
                    orientation_covariance=np.zeros(9),
                    angular_velocity=zero,
                    angular_velocity_covariance=np.zeros(9),
                    linear_acceleration=zero,
                    linear_acceleration_covariance=np.zeros(9),
                )
                w.write(imu, ns, ts.serialize_cdr(m, "sensor_msgs/msg/Imu"))
    return {"t_rel_ns": t_rel_ns, "q": q, "duplicates": duplicates, "swaps": swaps}


def write_csv(path: Path, t_s: np.ndarray | None, names, values: np.ndarray, time_name: str = "time") -> Path:
    cols = ([time_name] if t_s is not None else []) + list(names)
    lines = [",".join(cols)]
    for i in range(values.shape[0]):
        row = ([repr(float(t_s[i]))] if t_s is not None else []) + [repr(float(v)) for v in values[i]]
        lines.append(",".join(row))
    path.write_text("\n".join(lines) + "\n")
    return path
