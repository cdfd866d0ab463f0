"""3D motion sources -> ``KeypointSeq`` (source units and axes, converted by the skeleton map).

- BVH (``read_bvh``): the hierarchy's joints (and non-zero End Sites, named ``<parent>_End``) as
  points, by forward kinematics of every frame. Joints may have 3 or 6 channels in any order;
  a joint with position channels takes them as its translation (they replace the OFFSET, as in
  the exporters that write 6 channels per joint), otherwise its OFFSET. Rotation channels
  compose in the order listed (intrinsic: R = R_1 R_2 R_3). BVH declares no unit and no up axis:
  both come from the skeleton map (``units``, ``up``).
- CSV of 3D points (``read_points_csv``): a header row with ``NAME_x, NAME_y, NAME_z`` column
  triples, an optional time column (``time``, ``t``, ``time_s``, ``timestamp``; seconds), else
  ``fps``; empty or NaN cells are missing points.

The readers return positions in the file's own units and axes; ``to_metres_z_up`` converts.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dataset_tools.files import InputError, number_cells
from dataset_tools.retarget.keypoints import KeypointSeq

UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254, "dm": 0.1}  # metres per unit
# Right-handed rotations that take the source up axis to +z (applied as p_new = M @ p).
UP_AXES = {
    "z": np.eye(3),
    "y": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),  # +90 deg about x: y -> z
    "x": np.array([[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]]),  # -90 deg about y: x -> z
    "-z": np.diag([1.0, -1.0, -1.0]),
    "-y": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),
}
TIME_COLUMNS = ("time", "t", "time_s", "timestamp", "t_s")


def unit_scale(units: str | None, path) -> float:
    if units is None:
        raise InputError(
            f"the source unit is unknown (a BVH or point file does not declare it): set units = one of "
            f"{', '.join(UNIT_SCALE)} in the skeleton map", path)
    if units not in UNIT_SCALE:
        raise InputError(f"unknown unit '{units}' (known: {', '.join(UNIT_SCALE)})", path)
    return UNIT_SCALE[units]


def to_metres_z_up(seq: KeypointSeq, units: str | None, up: str, path) -> KeypointSeq:
    """The same points in metres with z up; ``up`` names the source's up axis (z, y, x, -y, -z)."""
    if up not in UP_AXES:
        raise InputError(f"unknown up axis '{up}' (known: {', '.join(UP_AXES)})", path)
    pos = seq.positions * unit_scale(units, path) @ UP_AXES[up].T
    prov = dict(seq.provenance) | {"units": units, "up_axis": up}
    return KeypointSeq(seq.names, seq.t, pos, seq.confidence, prov)


@dataclass
class _Joint:
    name: str
    parent: int
    offset: np.ndarray
    channels: list[str]


_AXIS = {"X": 0, "Y": 1, "Z": 2}


def _rot(axis: int, angle: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations about a coordinate axis by angle (T,) rad."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros((angle.size, 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[:, axis, axis] = 1.0
    out[:, i, i], out[:, j, j] = c, c
    out[:, i, j], out[:, j, i] = -s, s
    return out


def _parse_bvh(path: Path) -> tuple[list[_Joint], float, np.ndarray]:
    try:
        text = path.read_text(errors="strict")
    except FileNotFoundError:
        raise InputError("file not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"not a readable BVH text file ({exc})", path) from None
    tokens = text.split()
    if not tokens or tokens[0] != "HIERARCHY":
        raise InputError("not a BVH file (no HIERARCHY header)", path)
    joints: list[_Joint] = []
    stack: list[int] = []
    k, pending = 1, None
    try:
        while tokens[k] != "MOTION":
            tok = tokens[k]
            if tok in ("ROOT", "JOINT"):
                pending = _Joint(tokens[k + 1], stack[-1] if stack else -1, np.zeros(3), [])
                k += 2
            elif tok == "End":  # End Site
                pending = _Joint(f"{joints[stack[-1]].name}_End", stack[-1], np.zeros(3), [])
                k += 2
            elif tok == "{":
                joints.append(pending)
                stack.append(len(joints) - 1)
                k += 1
            elif tok == "}":
                stack.pop()
                k += 1
            elif tok == "OFFSET":
                joints[stack[-1]].offset = np.array([float(v) for v in tokens[k + 1 : k + 4]])
                k += 4
            elif tok == "CHANNELS":
                n = int(tokens[k + 1])
                joints[stack[-1]].channels = tokens[k + 2 : k + 2 + n]
                k += 2 + n
            else:
                raise InputError(f"unexpected token '{tok}' in the BVH hierarchy", path)
        if tokens[k + 1] != "Frames:" or tokens[k + 3:k + 5] != ["Frame", "Time:"]:
            raise InputError("BVH MOTION section lacks 'Frames:' / 'Frame Time:'", path)
        n_frames, frame_time = int(tokens[k + 2]), float(tokens[k + 5])
        values = tokens[k + 6 :]
    except (IndexError, ValueError) as exc:
        raise InputError(f"malformed BVH hierarchy ({exc})", path) from None
    if stack:
        raise InputError("BVH hierarchy braces do not balance", path)
    n_ch = sum(len(j.channels) for j in joints)
    for j in joints:
        bad = [c for c in j.channels if c[1:] not in ("position", "rotation") or c[0] not in "XYZ"]
        if bad:
            raise InputError(f"joint {j.name}: unknown channel(s) {bad}", path)
    if not (frame_time > 0 and math.isfinite(frame_time)):
        raise InputError(f"Frame Time {frame_time} is not a positive duration", path)
    if len(values) < n_frames * n_ch:
        raise InputError(f"truncated BVH: {len(values) // max(n_ch, 1)} complete frames of {n_frames} declared", path)
    try:
        motion = np.array(values[: n_frames * n_ch], dtype=float).reshape(n_frames, n_ch)
    except ValueError:
        raise InputError("non-numeric value in the BVH MOTION data", path) from None
    if not np.isfinite(motion).all():
        raise InputError("NaN or infinite value in the BVH MOTION data", path)
    return joints, frame_time, motion


def read_bvh(path: str | Path) -> KeypointSeq:
    """Joint (and End Site) world positions of every frame, in the file's units and axes."""
    path = Path(path)
    joints, frame_time, motion = _parse_bvh(path)
    n_t = motion.shape[0]
    rot_w = np.empty((len(joints), n_t, 3, 3))
    pos_w = np.empty((len(joints), n_t, 3))
    col = 0
    for idx, j in enumerate(joints):
        trans = np.tile(j.offset, (n_t, 1))
        rot = np.tile(np.eye(3), (n_t, 1, 1))
        for ch in j.channels:
            v = motion[:, col]
            col += 1
            if ch.endswith("position"):
                trans[:, _AXIS[ch[0]]] = v
            else:
                rot = rot @ _rot(_AXIS[ch[0]], np.radians(v))
        if j.parent < 0:
            rot_w[idx], pos_w[idx] = rot, trans
        else:
            rot_w[idx] = rot_w[j.parent] @ rot
            pos_w[idx] = pos_w[j.parent] + np.einsum("tij,tj->ti", rot_w[j.parent], trans)
    keep = [i for i, j in enumerate(joints) if j.channels or np.any(j.offset != 0)]
    names = tuple(joints[i].name for i in keep)
    positions = pos_w[keep].transpose(1, 0, 2)
    t = np.arange(n_t) * frame_time
    prov = {"format": "bvh", "frame_time_s": frame_time, "frames": n_t, "joints": len(joints)}
    return KeypointSeq(names, t, positions, np.ones((n_t, len(names))), prov)


def read_points_csv(path: str | Path, fps: float | None = None) -> KeypointSeq:
    """CSV of 3D points (NAME_x, NAME_y, NAME_z columns, optional time column in s)."""
    path = Path(path)
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise InputError("file not found", path) from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"not a readable CSV file ({exc})", path) from None
    if len(rows) < 2:
        raise InputError("CSV of 3D points needs a header row and at least one data row", path)
    header = [h.strip() for h in rows[0]]
    tcol = next((i for i, h in enumerate(header) if h.lower() in TIME_COLUMNS), None)
    names: list[str] = []
    cols: list[tuple[int, int, int]] = []
    index = {h: i for i, h in enumerate(header)}
    for h in header:
        if h.endswith("_x") and h[:-2] not in names:
            base = h[:-2]
            if f"{base}_y" not in index or f"{base}_z" not in index:
                raise InputError(f"point '{base}' has an _x column but no _y/_z columns", path)
            names.append(base)
            cols.append((index[f"{base}_x"], index[f"{base}_y"], index[f"{base}_z"]))
    if not names:
        raise InputError("no NAME_x, NAME_y, NAME_z column triples in the header", path)
    width = len(header)
    data = number_cells(rows[1:], width, path, first_row=2, column_label=lambda i: f"'{header[i]}'")
    if tcol is not None:
        t = data[:, tcol]
        if not np.isfinite(t).all():
            raise InputError(f"time column '{header[tcol]}' has empty cells", path)
    elif fps:
        t = np.arange(data.shape[0]) / float(fps)
    else:
        raise InputError("no time column (time, t, time_s, timestamp): give --fps", path)
    pos = np.stack([data[:, list(c)] for c in cols], axis=1)
    conf = np.isfinite(pos).all(axis=2).astype(float)
    if np.any(np.diff(t) <= 0):
        raise InputError("times must increase strictly", path)
    return KeypointSeq(tuple(names), t, pos, conf, {"format": "points-csv"})
