"""Which reader opens a log: a small table of source readers, tried in order.

Each entry says what it reads, how to recognise its input (suffix, folder, or a sniff of the
first bytes) and the reader. ``kind`` says which converter takes the source: "log" (joint logs:
``logs.log_to_clips.convert_log``), "keyframes" (``keyframes.convert_keyframes``) or "motion" (keypoints
and motion capture: ``retarget.motion_to_clip.convert_motion``, ``read`` returns None there).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from dataset_tools.files import InputError

MCAP_MAGIC = b"\x89MCAP"
SQLITE_MAGIC = b"SQLite format 3\x00"


@dataclass(frozen=True)
class SourceReader:
    name: str  # short format name, as --format takes it
    description: str
    matches: Callable[[Path], bool]
    read: Callable[..., object]  # read(path, **options) -> JointLog (or the source's own output type)
    kind: str = "log"  # which converter: "log", "keyframes" or "motion"


def _head(path: Path, n: int = 16) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(n)
    except OSError:
        return b""


def _is_bag(path: Path) -> bool:
    if path.is_dir():
        return (path / "metadata.yaml").exists() or any(p.suffix in (".mcap", ".db3") for p in path.iterdir())
    if path.name == "metadata.yaml":
        return True
    return path.suffix in (".mcap", ".db3") or _head(path).startswith((MCAP_MAGIC, SQLITE_MAGIC))


def _read_bag(path, *, topic=None, orientation="auto", **_):
    from dataset_tools.logs.rosbag import read_rosbag

    return read_rosbag(path, topic=topic, orientation=orientation)


def _read_csv(path, *, fps=None, time_column=None, **_):
    from dataset_tools.logs.csv_log import read_csv

    return read_csv(path, fps=fps, time_column=time_column)


def _read_npz(path, *, fps=None, **_):
    from dataset_tools.logs.npz_log import read_npz

    return read_npz(path, fps=fps)


def _toml_tables(path: Path) -> set[str]:
    import tomllib

    try:
        return set(tomllib.loads(path.read_text()))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return set()


def _is_keyframes(path: Path) -> bool:
    """A keyframe file (dataset_tools/keyframes/source.py): TOML with [clip], [gait] and [[pose]]."""
    return path.is_file() and path.suffix.lower() == ".toml" and {"clip", "gait", "pose"} <= _toml_tables(path)


def _csv_header(path: Path) -> list[str]:
    try:
        with open(path, errors="replace") as fh:
            return [h.strip() for h in fh.readline().split(",")]
    except OSError:
        return []


def _is_points_csv(path: Path) -> bool:
    """CSV of 3D points: NAME_x, NAME_y, NAME_z column triples."""
    if not (path.is_file() and path.suffix.lower() == ".csv"):
        return False
    head = set(_csv_header(path))
    return any(h.endswith("_x") and f"{h[:-2]}_y" in head and f"{h[:-2]}_z" in head for h in head)


def _npz_kind(path: Path) -> str | None:
    import json

    import numpy as np

    if not (path.is_file() and _head(path, 4) == b"PK\x03\x04"):
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            return json.loads(str(data["meta"])).get("kind") if "meta" in data.files else None
    except (OSError, ValueError, KeyError):
        return None


def _is_keypoints2d(path: Path) -> bool:
    """2D keypoints: Keypoints2D .npz, DeepLabCut/SLEAP .h5, DeepLabCut CSV or the plain keypoint CSV."""
    if not path.is_file():
        return False
    suffix = path.suffix.lower()
    if suffix == ".npz":
        return _npz_kind(path) == "keypoints2d"
    if suffix in (".h5", ".hdf5"):
        return True
    if suffix == ".csv":
        head = _csv_header(path)
        return bool(head) and (head[0].lower() == "scorer" or any(h.endswith("_confidence") for h in head))
    return False


SOURCE_READERS: list[SourceReader] = [
    SourceReader("rosbag", "ROS 2 bag: folder (with or without metadata.yaml), .mcap or .db3", _is_bag, _read_bag),
    SourceReader("keyframes", "keyframe TOML ([clip], [gait], [[pose]])", _is_keyframes, lambda p, **_: None, "keyframes"),
    SourceReader("bvh", "BVH motion capture (--mapping: skeleton map with units and up axis)",
                 lambda p: p.is_file() and (p.suffix.lower() == ".bvh" or _head(p, 9) == b"HIERARCHY"),
                 lambda p, **_: None, "motion"),
    SourceReader("points-csv", "CSV of 3D points (NAME_x, NAME_y, NAME_z; --mapping)", _is_points_csv,
                 lambda p, **_: None, "motion"),
    SourceReader("keypoints3d", "KeypointSeq .npz (triangulated keypoints; --mapping)",
                 lambda p: p.suffix.lower() == ".npz" and _npz_kind(p) == "keypoints3d", lambda p, **_: None, "motion"),
    SourceReader("keypoints2d", "2D keypoints of a robot (.npz, DeepLabCut, SLEAP, keypoint CSV; --camera)",
                 _is_keypoints2d, lambda p, **_: None, "motion"),
    SourceReader(
        "csv",
        "CSV log with a header of joint names (and a time column or --fps)",
        lambda p: p.suffix.lower() in (".csv", ".tsv", ".txt"),
        _read_csv,
    ),
    SourceReader(
        "npz",
        "NumPy .npz log (names, position, t/t_ns or fps)",
        lambda p: p.suffix.lower() == ".npz" or _head(p, 4) == b"PK\x03\x04",
        _read_npz,
    ),
]


def find_reader(path: str | Path, format: str | None = None) -> SourceReader:
    path = Path(path)
    if format is not None:
        for r in SOURCE_READERS:
            if r.name == format:
                return r
        raise InputError(f"unknown input format '{format}' (known: {', '.join(r.name for r in SOURCE_READERS)})")
    if not path.exists():
        raise InputError("no such file or folder", path)
    for r in SOURCE_READERS:
        if r.matches(path):
            return r
    known = "; ".join(f"{r.name}: {r.description}" for r in SOURCE_READERS)
    raise InputError(f"unknown log type (known: {known}); name it with --format", path)


def read_log(path: str | Path, format: str | None = None, **options):
    """Open ``path`` with the reader that matches it (or the one named by ``format``)."""
    return find_reader(path, format).read(Path(path), **options)
