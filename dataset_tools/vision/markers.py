"""Classical marker tracking (no learned weights): ArUco markers fixed on the robot -> 2D keypoints.

Each marker id maps to a keypoint name; the keypoint is the marker's centre, found as the
intersection of the diagonals of its four refined corners (exact under perspective, unlike the
mean of the corners). Confidence per detection: 1 for a marker at least ``full_side_px`` wide
in the image, falling linearly to 0 at ``min_side_px``; 0 (and NaN position) when the marker is
not found or its id is seen twice in one frame.

Coloured markers (balls or stickers of a distinct colour) are optional: each has an HSV range
(OpenCV scale: hue 0-179, saturation and value 0-255; a hue range with low > high wraps through
red); the keypoint is the centroid of the largest blob in range. Confidence: 1 from
``full_area_px``, falling to 0 at ``min_area_px``; 0 when a second blob of at least half the
largest one's area makes the detection ambiguous.

A marker map file (TOML)::

    dictionary = "4x4_50"
    [markers]
    FL_FOOT = 0
    BASE_FRONT = 4
    [colours]
    NOSE = { low = [0, 120, 60], high = [10, 255, 255] }
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dataset_tools.files import InputError, read_toml
from dataset_tools.retarget.keypoints import Keypoints2D
from dataset_tools.vision.boards import aruco_dictionary, dictionary_name
from dataset_tools.vision.video import FrameSource


@dataclass(frozen=True)
class MarkerMap:
    """Which ArUco ids are tracked and the keypoint name of each."""

    names: dict[int, str]
    dictionary: str = "4x4_50"
    colours: dict[str, tuple[tuple[int, int, int], tuple[int, int, int]]] = field(default_factory=dict)  # name -> HSV low, high

    def __post_init__(self):
        try:
            object.__setattr__(self, "dictionary", dictionary_name(self.dictionary))
        except ValueError as exc:
            raise InputError(str(exc)) from None
        if len(set(self.names.values())) != len(self.names):
            raise InputError("marker map: two ids share a keypoint name")
        clash = set(self.names.values()) & set(self.colours)
        if clash:
            raise InputError(f"marker map: {sorted(clash)} named both as ArUco and as colour markers")
        for name, (low, high) in self.colours.items():
            if len(low) != 3 or len(high) != 3 or not all(0 <= v <= 255 for v in (*low, *high)):
                raise InputError(f"colour marker '{name}': low and high must be 3 HSV values in 0-255")

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        """ArUco markers in id order, then colour markers in map order."""
        return tuple(self.names[i] for i in sorted(self.names)) + tuple(self.colours)

    @classmethod
    def load(cls, path: Path | str) -> MarkerMap:
        path = Path(path)
        raw = read_toml(path, "marker map")
        table = raw.get("markers", {})
        colour_table = raw.get("colours", {})
        if not isinstance(table, dict) or not isinstance(colour_table, dict) or not (table or colour_table):
            raise InputError("no [markers] table (name = aruco id) or [colours] table (name = {low, high})", path)
        colours = {}
        for name, spec in colour_table.items():
            if not isinstance(spec, dict) or "low" not in spec or "high" not in spec:
                raise InputError(f"colour marker '{name}': expected {{ low = [h, s, v], high = [h, s, v] }}", path)
            colours[name] = (tuple(int(v) for v in spec["low"]), tuple(int(v) for v in spec["high"]))
        names = {}
        for name, mid in table.items():
            if not isinstance(mid, int) or mid < 0:
                raise InputError(f"marker '{name}': id must be a non-negative integer, got {mid!r}", path)
            if mid in names:
                raise InputError(f"markers '{names[mid]}' and '{name}' share id {mid}", path)
            names[mid] = name
        try:
            return cls(names, str(raw.get("dictionary", "4x4_50")), colours)
        except InputError as exc:
            raise InputError(exc.problem, path) from None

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
    min_area_px: float = 12.0  # colour blobs smaller than this are noise
    full_area_px: float = 60.0  # colour blobs this large get full confidence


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
        n_aruco = len(self._order)
        xy = np.full((n_aruco + len(self.map.colours), 2), np.nan)
        conf = np.zeros(n_aruco + len(self.map.colours))
        if self.map.colours:
            if image.ndim != 3:
                raise InputError("colour markers need colour images")
            xy[n_aruco:], conf[n_aruco:] = self._colour_blobs(image)
        if not self._order:
            return xy, conf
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


    def _colour_blobs(self, bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import cv2

        hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
        c = self.config
        xy = np.full((len(self.map.colours), 2), np.nan)
        conf = np.zeros(len(self.map.colours))
        for j, (low, high) in enumerate(self.map.colours.values()):
            if low[0] <= high[0]:
                mask = cv2.inRange(hsv, np.array(low, np.uint8), np.array(high, np.uint8))
            else:  # hue wraps through red
                mask = cv2.inRange(hsv, np.array(low, np.uint8), np.array([179, *high[1:]], np.uint8)) | cv2.inRange(
                    hsv, np.array([0, *low[1:]], np.uint8), np.array(high, np.uint8))
            n, _, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
            if n < 2:
                continue
            areas = stats[1:, cv2.CC_STAT_AREA].astype(float)
            order = np.argsort(areas)[::-1]
            best = areas[order[0]]
            if len(order) > 1 and areas[order[1]] >= 0.5 * best:
                continue  # two similar blobs: which one is the marker?
            w = float(np.clip((best - c.min_area_px) / (c.full_area_px - c.min_area_px), 0.0, 1.0))
            if w > 0:
                xy[j] = centroids[1 + order[0]]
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
    prov = {"method": "aruco" + (" + colour blobs" if marker_map.colours else ""), "dictionary": marker_map.dictionary,
            "ids": {n: i for i, n in marker_map.names.items()},
            "colours": {n: [list(lo), list(hi)] for n, (lo, hi) in marker_map.colours.items()}}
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
