"""Which reader opens a log: a small table of source readers, tried in order.

Each entry says what it reads, how to recognise its input (suffix, folder, or a sniff of the
first bytes) and the reader. Other sources (keypoints, BVH, keyframes) add their entries here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from dataset_tools.errors import InputError

MCAP_MAGIC = b"\x89MCAP"
SQLITE_MAGIC = b"SQLite format 3\x00"


@dataclass(frozen=True)
class SourceReader:
    name: str  # short format name, as --format takes it
    description: str
    matches: Callable[[Path], bool]
    read: Callable[..., object]  # read(path, **options) -> JointLog (or the source's own output type)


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


SOURCE_READERS: list[SourceReader] = [
    SourceReader("rosbag", "ROS 2 bag: folder (with or without metadata.yaml), .mcap or .db3", _is_bag, _read_bag),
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
