"""Classical marker tracking (no learned weights): ArUco markers fixed on the robot -> 2D keypoints.

Each marker id maps to a keypoint name; the keypoint is the marker's centre, found as the
intersection of the diagonals of its four refined corners (exact under perspective, unlike the
mean of the corners). Confidence per detection: 1 for a marker at least ``full_side_px`` wide
in the image, falling linearly to 0 at ``min_side_px``; 0 (and NaN position) when the marker is
not found or its id is seen twice in one frame.

A marker map file (TOML)::

    dictionary = "4x4_50"
    [markers]
    FL_FOOT = 0
    BASE_FRONT = 4
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dataset_tools.errors import InputError
from dataset_tools.keypoints import Keypoints2D
from dataset_tools.vision.boards import ARUCO_DICTS, aruco_dictionary
from dataset_tools.vision.video import FrameSource


@dataclass(frozen=True)
class MarkerMap:
    """Which ArUco ids are tracked and the keypoint name of each."""

    names: dict[int, str]
    dictionary: str = "4x4_50"

    def __post_init__(self):
        if self.dictionary not in ARUCO_DICTS:
            raise InputError(f"unknown ArUco dictionary '{self.dictionary}' (known: {', '.join(ARUCO_DICTS)})")
        if len(set(self.names.values())) != len(self.names):
            raise InputError("marker map: two ids share a keypoint name")

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        return tuple(self.names[i] for i in sorted(self.names))

    @classmethod
    def load(cls, path: Path | str) -> MarkerMap:
        path = Path(path)
        try:
            raw = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise InputError("marker map not found", path) from None
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise InputError(f"not a readable marker map TOML ({exc})", path) from None
        table = raw.get("markers")
        if not isinstance(table, dict) or not table:
            raise InputError("no [markers] table (name = aruco id)", path)
        names = {}
        for name, mid in table.items():
            if not isinstance(mid, int) or mid < 0:
                raise InputError(f"marker '{name}': id must be a non-negative integer, got {mid!r}", path)
            if mid in names:
                raise InputError(f"markers '{names[mid]}' and '{name}' share id {mid}", path)
            names[mid] = name
        return cls(names, str(raw.get("dictionary", "4x4_50")))

    @classmethod
    def solo8_rig(cls) -> MarkerMap:
        """The layout of the render rig's Solo8 markers (``render_rig.solo8_markers``)."""
        from dataset_tools.vision.render_rig import solo8_markers

        return cls({m.aruco_id: m.name for m in solo8_markers()}, "4x4_50")


def quad_centre(corners: np.ndarray) -> np.ndarray:
    """(..., 4, 2) corners in order -> (..., 2) intersection of the diagonals 0-2 and 1-3."""
    p0, p1, p2, p3 = (corners[..., i, :] for i in range(4))
    d1, d2 = p2 - p0, p3 - p1
    r = p1 - p0
    den = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    s = (r[..., 0] * d2[..., 1] - r[..., 1] * d2[..., 0]) / np.where(np.abs(den) < 1e-12, np.nan, den)
    return p0 + s[..., None] * d1


@dataclass(frozen=True)
class TrackerConfig:
    min_side_px: float = 6.0  # below this a 4x4 marker's cells are under 1 px: not trusted
    full_side_px: float = 16.0  # at and above this the detection gets full confidence
    refine: str = "subpix"  # corner refinement: subpix (sharp images), contour, apriltag or none


class ArucoTracker:
    """Finds the mapped markers in single images."""

    def __init__(self, marker_map: MarkerMap, config: TrackerConfig = TrackerConfig()):
        import cv2

        self.map = marker_map
        self.config = config
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = {
            "subpix": cv2.aruco.CORNER_REFINE_SUBPIX, "contour": cv2.aruco.CORNER_REFINE_CONTOUR,
            "apriltag": cv2.aruco.CORNER_REFINE_APRILTAG, "none": cv2.aruco.CORNER_REFINE_NONE,
        }[config.refine]  # fmt: skip
        params.cornerRefinementWinSize = 3
        params.cornerRefinementMinAccuracy = 0.01
        self._detector = cv2.aruco.ArucoDetector(aruco_dictionary(marker_map.dictionary), params)
        self._order = {mid: j for j, mid in enumerate(sorted(marker_map.names))}

    def detect(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One image (grey or BGR) -> xy (J, 2) px (NaN when missing), confidence (J,)."""
        import cv2

        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        n = len(self._order)
        xy = np.full((n, 2), np.nan)
        conf = np.zeros(n)
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return xy, conf
        ids = ids.ravel()
        counts = {int(i): int(c) for i, c in zip(*np.unique(ids, return_counts=True), strict=True)}
        c = self.config
        for quad, mid in zip(corners, ids, strict=True):
            j = self._order.get(int(mid))
            if j is None or counts[int(mid)] > 1:
                continue  # not tracked, or ambiguous (the same id twice in one frame)
            q = quad.reshape(4, 2).astype(float)
            side = float(np.mean(np.linalg.norm(q - np.roll(q, 1, axis=0), axis=1)))
            w = float(np.clip((side - c.min_side_px) / (c.full_side_px - c.min_side_px), 0.0, 1.0))
            if w <= 0:
                continue
            xy[j] = quad_centre(q)
            conf[j] = w
        return xy, conf


def track_frames(frames: Iterable[np.ndarray], marker_map: MarkerMap, fps: float, camera: str = "",
                 config: TrackerConfig = TrackerConfig(), progress: bool = False, total: int | None = None,
                 provenance: dict | None = None) -> Keypoints2D:
    """Track markers in a sequence of images (BGR or grey) taken at ``fps``."""
    from tqdm import tqdm

    tracker = ArucoTracker(marker_map, config)
    xys, confs = [], []
    for img in tqdm(frames, desc=f"track {camera}".strip(), disable=not progress, total=total, unit="frame"):
        xy, conf = tracker.detect(img)
        xys.append(xy)
        confs.append(conf)
    if not xys:
        raise InputError("no frames to track")
    t = np.arange(len(xys)) / float(fps)
    prov = {"method": "aruco", "dictionary": marker_map.dictionary, "ids": {n: i for i, n in marker_map.names.items()}}
    prov.update(provenance or {})
    return Keypoints2D(marker_map.keypoint_names, t, np.stack(xys), np.stack(confs), camera, prov)


def track_video(path: Path | str, marker_map: MarkerMap, fps: float | None = None, camera: str | None = None,
                config: TrackerConfig = TrackerConfig(), progress: bool = True) -> Keypoints2D:
    """Track markers in every frame of a video file (or image folder). The frame rate comes from
    ``fps`` or else the video; InputError when neither gives one."""
    src = FrameSource(Path(path))
    rate = fps or src.fps()
    if not rate:
        raise InputError("no frame rate in the video: pass one (--fps)", src.path)
    total = src.claimed_count()  # for the progress bar only
    frames = (img for _, img in src.frames())
    cam = camera if camera is not None else src.path.stem
    return track_frames(frames, marker_map, rate, cam, config, progress, total,
                        {"source": str(src.path), "fps": rate})
