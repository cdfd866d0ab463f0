"""Pinhole cameras with lens distortion, and the anipose-style ``calibration.toml`` that holds them.

Conventions (OpenCV's, which anipose also uses):
- ``matrix`` K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels, the centre of the top-left pixel
  at (0, 0); ``distortion`` (k1, k2, p1, p2, k3).
- ``rvec`` (Rodrigues) and ``tvec`` (m) map world to camera: X_cam = R(rvec) X_world + tvec; the
  camera looks along its +z, x right, y down.

File layout (anipose's): one table per camera ``[cam_0]``, ``[cam_1]``... with ``name``,
``size = [width, height]``, ``matrix``, ``distortions``, ``rotation``, ``translation``, and a
``[metadata]`` table (we write ``error`` (RMS px), per-camera errors and the world frame).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from dataset_tools.files import InputError, read_toml, write_text_atomic


def rodrigues(rvec: np.ndarray) -> np.ndarray:
    """(3,) rotation vector -> (3, 3) rotation matrix."""
    rvec = np.asarray(rvec, dtype=float)
    theta = np.linalg.norm(rvec)
    if theta < 1e-12:
        return np.eye(3)
    k = rvec / theta
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(theta) * kx + (1 - math.cos(theta)) * kx @ kx


def rotation_vector(rot: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix -> (3,) rotation vector (the inverse of ``rodrigues``)."""
    import cv2

    rvec, _ = cv2.Rodrigues(np.asarray(rot, dtype=float))
    return rvec.ravel()


def rotation_angle_deg(r_a: np.ndarray, r_b: np.ndarray) -> float:
    """Angle of the rotation that takes ``r_a`` to ``r_b``, degrees."""
    c = (np.trace(r_a.T @ r_b) - 1) / 2
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


@dataclass(frozen=True)
class CameraModel:
    """One calibrated camera. size: (width, height) px; matrix: (3, 3); distortion: (5,);
    rvec, tvec: (3,) world -> camera (tvec in m); error: RMS reprojection error, px (NaN if unknown)."""

    name: str
    size: tuple[int, int]
    matrix: np.ndarray
    distortion: np.ndarray = field(default_factory=lambda: np.zeros(5))
    rvec: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tvec: np.ndarray = field(default_factory=lambda: np.zeros(3))
    error: float = float("nan")

    def __post_init__(self):
        object.__setattr__(self, "size", (int(self.size[0]), int(self.size[1])))
        object.__setattr__(self, "matrix", np.asarray(self.matrix, dtype=float).reshape(3, 3))
        dist = np.zeros(5)
        d = np.asarray(self.distortion, dtype=float).ravel()
        dist[: min(5, d.size)] = d[:5]
        object.__setattr__(self, "distortion", dist)
        object.__setattr__(self, "rvec", np.asarray(self.rvec, dtype=float).reshape(3))
        object.__setattr__(self, "tvec", np.asarray(self.tvec, dtype=float).reshape(3))

    @property
    def fx(self) -> float:
        return float(self.matrix[0, 0])

    @property
    def fy(self) -> float:
        return float(self.matrix[1, 1])

    @property
    def cx(self) -> float:
        return float(self.matrix[0, 2])

    @property
    def cy(self) -> float:
        return float(self.matrix[1, 2])

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) world -> camera rotation."""
        return rodrigues(self.rvec)

    @property
    def centre(self) -> np.ndarray:
        """(3,) camera centre in the world frame, m."""
        return -self.rotation.T @ self.tvec

    def projection(self) -> np.ndarray:
        """(3, 4) projection matrix K [R | t] (distortion not included)."""
        return self.matrix @ np.hstack([self.rotation, self.tvec[:, None]])

    def with_pose(self, rot: np.ndarray, tvec: np.ndarray) -> CameraModel:
        return replace(self, rvec=rotation_vector(rot), tvec=np.asarray(tvec, dtype=float))

    def project(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) m -> pixels (..., 2), with distortion."""
        import cv2

        pts = np.asarray(points, dtype=float)
        flat = pts.reshape(-1, 3)
        px, _ = cv2.projectPoints(flat, self.rvec, self.tvec, self.matrix, self.distortion)
        return px.reshape(*pts.shape[:-1], 2)

    def undistort_points(self, xy: np.ndarray) -> np.ndarray:
        """Distorted pixels (..., 2) -> ideal pixels (..., 2) of the same K without distortion.
        NaN stays NaN."""
        import cv2

        xy = np.asarray(xy, dtype=float)
        if not np.any(self.distortion):
            return xy.copy()
        flat = xy.reshape(-1, 1, 2)
        ok = np.isfinite(flat).all(axis=2).ravel()
        out = np.full(flat.shape, np.nan)
        if ok.any():
            out[ok] = cv2.undistortPoints(flat[ok], self.matrix, self.distortion, P=self.matrix)
        return out.reshape(xy.shape)

    def undistort_image(self, image: np.ndarray) -> np.ndarray:
        """The image as the same K would see it without lens distortion."""
        import cv2

        return cv2.undistort(image, self.matrix, self.distortion)

    def plausibility_problems(self) -> list[str]:
        """Parameters no real camera has: what is wrong, one phrase each (empty when fine)."""
        w, h = self.size
        probs = []
        if not (np.isfinite(self.matrix).all() and np.isfinite(self.distortion).all()):
            return ["non-finite parameters"]
        if self.fx <= 0 or self.fy <= 0:
            probs.append(f"focal length not positive (fx {self.fx:.1f}, fy {self.fy:.1f})")
        else:
            if not 0.8 < self.fx / self.fy < 1.25:  # pixels are square within a few % on real sensors
                probs.append(f"fx/fy = {self.fx / self.fy:.2f} (pixels far from square)")
            # Horizontal field of view between ~5 deg (long tele) and ~170 deg (fisheye).
            if not 0.04 * w < self.fx < 12 * w:
                probs.append(f"fx {self.fx:.1f} px implausible for a {w} px wide image")
        if not (0.2 * w < self.cx < 0.8 * w and 0.2 * h < self.cy < 0.8 * h):
            probs.append(f"principal point ({self.cx:.1f}, {self.cy:.1f}) far from the image centre")
        if np.abs(self.distortion[:2]).max() > 5.0:
            probs.append(f"radial distortion k1, k2 = {self.distortion[0]:.2f}, {self.distortion[1]:.2f} implausibly large")
        return probs


@dataclass(frozen=True)
class CameraSet:
    """Several calibrated cameras sharing one world frame (z up when ``world`` says so)."""

    cameras: tuple[CameraModel, ...]
    world: str = "camera 0"  # what the world frame is, e.g. "board in view 0 (z up)"
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "cameras", tuple(self.cameras))
        names = [c.name for c in self.cameras]
        if len(set(names)) != len(names):
            raise InputError(f"duplicate camera names {names}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cameras)

    def __len__(self) -> int:
        return len(self.cameras)

    def __getitem__(self, name: str) -> CameraModel:
        for c in self.cameras:
            if c.name == name:
                return c
        raise InputError(f"no camera '{name}' in the calibration (have: {', '.join(self.names)})")

    def projections(self) -> np.ndarray:
        """(C, 3, 4) projection matrices in camera order."""
        return np.stack([c.projection() for c in self.cameras])

    def save(self, path: Path | str) -> None:
        write_calibration(self, path)

    @classmethod
    def load(cls, path: Path | str) -> CameraSet:
        return read_calibration(path)


# ----------------------------------------------------------------------------- calibration.toml


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        v = float(value)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, np.ndarray):
        return _toml_value(value.tolist())
    if isinstance(value, list | tuple):
        return "[ " + ", ".join(_toml_value(v) for v in value) + ",]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def calibration_toml(cams: CameraSet) -> str:
    """The anipose-style text for ``cams``."""
    lines = []
    for i, c in enumerate(cams.cameras):
        lines += [
            f"[cam_{i}]",
            f"name = {_toml_value(c.name)}",
            f"size = {_toml_value(list(c.size))}",
            f"matrix = {_toml_value(c.matrix)}",
            f"distortions = {_toml_value(c.distortion)}",
            f"rotation = {_toml_value(c.rvec)}",
            f"translation = {_toml_value(c.tvec)}",
            "",
        ]
    errors = [c.error for c in cams.cameras]
    finite = [e for e in errors if math.isfinite(e)]
    lines += [
        "[metadata]",
        "adjusted = false",
        f"error = {_toml_value(float(np.sqrt(np.mean(np.square(finite)))) if finite else float('nan'))}",
        f"camera_errors = {_toml_value([float(e) for e in errors])}",
        f"world = {_toml_value(cams.world)}",
    ]
    for key, value in cams.metadata.items():
        if key not in {"adjusted", "error", "camera_errors", "world"}:
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def write_calibration(cams: CameraSet, path: Path | str) -> None:
    """Write ``calibration.toml`` atomically (a temporary file in the same folder, then rename)."""
    path = Path(path)
    write_text_atomic(path, calibration_toml(cams))


def _array(table: dict, key: str, shape: tuple[int, ...], path: Path, cam: str) -> np.ndarray:
    if key not in table:
        raise InputError(f"camera table [{cam}] has no '{key}'", path)
    try:
        arr = np.asarray(table[key], dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"[{cam}].{key} is not numeric", path) from None
    if key == "distortions" and arr.ndim == 1 and 1 <= arr.size <= 5:
        return arr
    if arr.shape != shape:
        raise InputError(f"[{cam}].{key} has shape {arr.shape}, expected {shape}", path)
    if not np.isfinite(arr).all():
        raise InputError(f"[{cam}].{key} holds NaN or infinity", path)
    return arr


def read_calibration(path: Path | str) -> CameraSet:
    """Read an anipose-style ``calibration.toml`` (ours or anipose's)."""
    path = Path(path)
    raw = read_toml(path, "calibration")
    keys = sorted((k for k in raw if k.startswith("cam_")), key=lambda k: (len(k), k))
    if not keys:
        raise InputError("no [cam_N] tables", path)
    meta = dict(raw.get("metadata", {}))
    errors = meta.pop("camera_errors", [float("nan")] * len(keys))
    cams = []
    for i, key in enumerate(keys):
        table = raw[key]
        size = _array(table, "size", (2,), path, key)
        cams.append(
            CameraModel(
                name=str(table.get("name", key)),
                size=(int(size[0]), int(size[1])),
                matrix=_array(table, "matrix", (3, 3), path, key),
                distortion=_array(table, "distortions", (5,), path, key),
                rvec=_array(table, "rotation", (3,), path, key),
                tvec=_array(table, "translation", (3,), path, key),
                error=float(errors[i]) if i < len(errors) else float("nan"),
            )
        )
    world = str(meta.pop("world", "camera 0"))
    for k in ("adjusted", "error"):
        meta.pop(k, None)
    return CameraSet(tuple(cams), world=world, metadata=meta)
