"""Frames from a video file or a folder of images, with clear errors for unreadable input."""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dataset_tools.files import InputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True)
class FrameSource:
    """A video file or an image folder. Frames are keyed by index (video) or file stem (images)."""

    path: Path

    @property
    def is_folder(self) -> bool:
        return self.path.is_dir()

    def _images(self) -> list[Path]:
        files = sorted(p for p in self.path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise InputError(f"no images ({', '.join(IMAGE_SUFFIXES)}) in the folder", self.path)
        return files

    def _open(self):
        # FFmpeg only: OpenCV's fallback AVI parser prints to stderr; FFmpeg's log is silenced
        # (read when a capture opens) so that a bad file gives our one-line error alone.
        os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
        import cv2

        if not self.path.exists():
            raise InputError("file not found", self.path)
        level = cv2.utils.logging.getLogLevel()
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)  # no WARN line for a bad file
        try:
            cap = cv2.VideoCapture(str(self.path), cv2.CAP_FFMPEG)
        finally:
            cv2.utils.logging.setLogLevel(level)
        if not cap.isOpened():
            raise InputError("cannot be read as a video (OpenCV cannot open it)", self.path)
        return cap

    def fps(self) -> float | None:
        """Frame rate from the container, or None for an image folder or an unknown rate."""
        import cv2

        if self.is_folder:
            return None
        cap = self._open()
        fps = cap.get(cv2.CAP_PROP_FPS)
        cap.release()
        return float(fps) if fps and np.isfinite(fps) and 0 < fps < 10_000 else None

    def claimed_count(self) -> int | None:
        """The container's frame count (cheap, may be wrong), or the number of images."""
        import cv2

        if self.is_folder:
            return len(self._images())
        cap = self._open()
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        cap.release()
        return n if n > 0 else None

    def count(self) -> int:
        """Number of frames (decoded, not the container's claim)."""
        if self.is_folder:
            return len(self._images())
        cap = self._open()
        n = 0
        while cap.grab():
            n += 1
        cap.release()
        if n == 0:
            raise InputError("video has no decodable frames", self.path)
        return n

    def frames(self, every: int = 1, limit: int | None = None) -> Iterator[tuple[str, np.ndarray]]:
        """(key, image (H, W, 3) uint8 BGR) for every ``every``-th frame, at most ``limit`` of them."""
        import cv2

        if every < 1:
            raise InputError(f"frame step must be >= 1, got {every}")
        yielded = 0
        if self.is_folder:
            for i, f in enumerate(self._images()):
                if i % every:
                    continue
                img = cv2.imread(str(f), cv2.IMREAD_COLOR)
                if img is None:
                    raise InputError("cannot be read as an image", f)
                yield f.stem, img
                yielded += 1
                if limit is not None and yielded >= limit:
                    return
            return
        cap = self._open()
        i = 0
        try:
            while True:
                if i % every:
                    if not cap.grab():
                        break
                else:
                    ok, img = cap.read()
                    if not ok:
                        break
                    yield f"{i:06d}", img
                    yielded += 1
                    if limit is not None and yielded >= limit:
                        return
                i += 1
        finally:
            cap.release()
        if i == 0:
            raise InputError("video has no decodable frames", self.path)


def check_same_frame_count(sources: dict[str, FrameSource]) -> int:
    """The common frame count of synchronised cameras; InputError naming each count otherwise."""
    counts = {name: src.count() for name, src in sources.items()}
    if len(set(counts.values())) > 1:
        listing = ", ".join(f"{n} ({sources[n].path}): {c}" for n, c in counts.items())
        raise InputError(f"cameras have different frame counts ({listing}); synchronised views need equal counts")
    return next(iter(counts.values()))
