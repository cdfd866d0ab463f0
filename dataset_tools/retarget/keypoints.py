"""Keypoint sequences: the output of the video path and the input of retargeting.

Two types with one job each:

- ``Keypoints2D``: one camera's detections, pixel coordinates per frame (from a marker tracker,
  DeepLabCut, SLEAP or a plain CSV).
- ``KeypointSeq``: 3D keypoints in a z-up world frame, metres (from triangulation, motion capture
  or a monocular fit); what ``dataset_tools.retarget`` consumes.

Missing points are NaN in the coordinates and 0 in the confidence. Both types check their
shapes on construction and save to / load from ``.npz`` (written atomically).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dataset_tools.files import InputError, write_atomic


def _check_common(names: tuple[str, ...], t: np.ndarray, confidence: np.ndarray, what: str) -> None:
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise InputError(f"{what}: duplicate keypoint names {dup}")
    if t.ndim != 1:
        raise InputError(f"{what}: t must be (T,), got shape {t.shape}")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise InputError(f"{what}: times must increase strictly")
    if confidence.shape != (t.size, len(names)):
        raise InputError(f"{what}: confidence must be (T, J) = ({t.size}, {len(names)}), got {confidence.shape}")


def _save_npz(path: Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    path = Path(path)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)

    write_atomic(path, write)


def _load_npz(path: Path, kind: str) -> tuple[dict[str, Any], Any]:
    path = Path(path)
    try:
        data = np.load(path, allow_pickle=False)
        meta = json.loads(str(data["meta"]))
    except FileNotFoundError:
        raise InputError("file not found", path) from None
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"not a keypoint file ({exc})", path) from None
    if meta.get("kind") != kind:
        raise InputError(f"holds '{meta.get('kind')}', expected '{kind}'", path)
    return meta, data


@dataclass(frozen=True)
class Keypoints2D:
    """One camera's 2D keypoints.

    names: (J,) keypoint names; t: (T,) s; xy: (T, J, 2) px, OpenCV pixel convention (centre of
    the top-left pixel at (0, 0)), NaN where missing; confidence: (T, J) in [0, 1], 0 where missing.
    """

    names: tuple[str, ...]
    t: np.ndarray
    xy: np.ndarray
    confidence: np.ndarray
    camera: str = ""
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "t", np.asarray(self.t, dtype=float))
        object.__setattr__(self, "xy", np.asarray(self.xy, dtype=float))
        object.__setattr__(self, "confidence", np.asarray(self.confidence, dtype=float))
        _check_common(self.names, self.t, self.confidence, "Keypoints2D")
        if self.xy.shape != (self.t.size, len(self.names), 2):
            raise InputError(f"Keypoints2D: xy must be (T, J, 2) = ({self.t.size}, {len(self.names)}, 2), got {self.xy.shape}")

    @property
    def num_frames(self) -> int:
        return self.t.size

    def select(self, names: list[str] | tuple[str, ...]) -> Keypoints2D:
        """The same detections restricted to (and ordered as) ``names``; unknown names are missing."""
        idx = {n: i for i, n in enumerate(self.names)}
        xy = np.full((self.num_frames, len(names), 2), np.nan)
        conf = np.zeros((self.num_frames, len(names)))
        for j, n in enumerate(names):
            if n in idx:
                xy[:, j] = self.xy[:, idx[n]]
                conf[:, j] = self.confidence[:, idx[n]]
        return Keypoints2D(tuple(names), self.t, xy, conf, self.camera, dict(self.provenance))

    def save(self, path: Path | str) -> None:
        meta = {"kind": "keypoints2d", "names": list(self.names), "camera": self.camera, "provenance": self.provenance}
        _save_npz(Path(path), {"t": self.t, "xy": self.xy, "confidence": self.confidence}, meta)

    @classmethod
    def load(cls, path: Path | str) -> Keypoints2D:
        meta, data = _load_npz(Path(path), "keypoints2d")
        return cls(tuple(meta["names"]), data["t"], data["xy"], data["confidence"], meta["camera"], meta["provenance"])


@dataclass(frozen=True)
class KeypointSeq:
    """3D keypoints over time.

    names: (J,) keypoint names; t: (T,) s; positions: (T, J, 3) m in a z-up world frame, NaN where
    missing; confidence: (T, J) in [0, 1], 0 where missing; provenance: where the data came from
    (source files, calibration, method, errors), JSON-serialisable.
    """

    names: tuple[str, ...]
    t: np.ndarray
    positions: np.ndarray
    confidence: np.ndarray
    provenance: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "t", np.asarray(self.t, dtype=float))
        object.__setattr__(self, "positions", np.asarray(self.positions, dtype=float))
        object.__setattr__(self, "confidence", np.asarray(self.confidence, dtype=float))
        _check_common(self.names, self.t, self.confidence, "KeypointSeq")
        if self.positions.shape != (self.t.size, len(self.names), 3):
            raise InputError(
                f"KeypointSeq: positions must be (T, J, 3) = ({self.t.size}, {len(self.names)}, 3), got {self.positions.shape}"
            )

    @property
    def num_frames(self) -> int:
        return self.t.size

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise InputError(f"no keypoint '{name}' (have: {', '.join(self.names)})") from None

    def position(self, name: str) -> np.ndarray:
        """(T, 3) m trajectory of one keypoint."""
        return self.positions[:, self.index(name)]

    def save(self, path: Path | str) -> None:
        meta = {"kind": "keypoints3d", "names": list(self.names), "provenance": self.provenance}
        _save_npz(Path(path), {"t": self.t, "positions": self.positions, "confidence": self.confidence}, meta)

    @classmethod
    def load(cls, path: Path | str) -> KeypointSeq:
        meta, data = _load_npz(Path(path), "keypoints3d")
        return cls(tuple(meta["names"]), data["t"], data["positions"], data["confidence"], meta["provenance"])
