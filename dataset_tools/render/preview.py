"""``smsl-dataset preview``: render a clip offscreen with MuJoCo (``MUJOCO_GL=egl``), kinematically.

The robot's visual model (URDF meshes, checker floor, a shadow-casting light) is posed frame by
frame from the clip (``dataset_tools.render.playback``: the base above the origin, turned by the clip's
quaternion, lowest foot on the floor; clips carry no base position, so the robot walks on the
spot and its stance feet slide over the floor at the walking speed). Output by suffix:

- ``.mp4``: OpenCV VideoWriter ("mp4v", a project dependency), every frame (or ``fps``);
- ``.gif``: Pillow (installed with matplotlib), 25 frames/s by default to keep files small;
- ``.png``: a strip of frames side by side (``strip_times``; 256-colour palette), for documentation.

Files are written to a temporary name in the same folder and renamed when complete.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dataset_tools.clips.clip import Clip
from dataset_tools.files import InputError, write_atomic

SUFFIXES = (".mp4", ".gif", ".png")


@dataclass(frozen=True)
class PreviewConfig:
    width: int = 320  # px; modest: a CPU (Mesa llvmpipe) frame with shadows takes ~0.2-0.4 s here
    height: int = 240  # px
    shadows: bool = True
    distance: float | None = None  # m, camera to the look-at point; None: 0.8 m + 0.8 x mean base height
    azimuth: float = 120.0  # deg: a front-left three-quarter view of a robot heading along +x
    elevation: float = -12.0  # deg
    gif_fps: float = 25.0  # frames per second kept in a GIF (every other frame of a 50 Hz clip)


def _frame_indices(clip: Clip, fps: float | None, start_s: float, end_s: float | None) -> np.ndarray:
    t = clip.t_s
    end = t[-1] if end_s is None else end_s
    if start_s < 0 or end < start_s:
        raise InputError(f"time range [{start_s}, {end}] s is not inside the clip (0 to {t[-1]:.3f} s)")
    keep = np.flatnonzero((t >= start_s - 1e-9) & (t <= end + 1e-9))
    if fps is not None and fps < clip.fps:
        wanted = np.arange(t[keep[0]], t[keep[-1]] + 1e-9, 1.0 / fps) if keep.size else []
        keep = np.unique(np.searchsorted(t, np.asarray(wanted) - 1e-9))
    if not len(keep):
        raise InputError(f"no frame in [{start_s}, {end}] s")
    return keep


class ClipRenderer:
    """Renders frames of one clip: ``frame(i) -> (height, width, 3) uint8 RGB``."""

    def __init__(self, clip: Clip, robot=None, config: PreviewConfig | None = None):
        import mujoco

        import robots
        from dataset_tools.render.playback import playback_qpos

        self.cfg = config or PreviewConfig()
        self.robot = robot or robots.load(clip.robot)
        self.model = self.robot.mujoco_model(visual=True)
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, self.cfg.width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, self.cfg.height)
        self.qpos = playback_qpos(clip, self.robot, self.model)
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, self.cfg.height, self.cfg.width)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        mean_height = float(np.mean(self.qpos[:, 2]))
        self.camera.distance = self.cfg.distance or 0.8 + 0.8 * mean_height
        self.camera.azimuth = self.cfg.azimuth
        self.camera.elevation = self.cfg.elevation
        # A fixed look-at point so that the floor does not bob: 0.6 x the mean base height is about
        # the middle of the robot both standing on four legs and upright on two.
        self.camera.lookat[:] = [0.0, 0.0, 0.6 * mean_height]
        self._mujoco = mujoco

    def frame(self, i: int) -> np.ndarray:
        mj = self._mujoco
        self.data.qpos[:] = self.qpos[i]
        mj.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, self.camera)
        self.renderer.scene.flags[mj.mjtRndFlag.mjRND_SHADOW] = self.cfg.shadows
        self.renderer.scene.flags[mj.mjtRndFlag.mjRND_REFLECTION] = self.cfg.shadows
        return self.renderer.render().copy()

    def frames(self, indices: Sequence[int], progress: bool = True, desc: str = "render") -> Iterator[np.ndarray]:
        from tqdm import tqdm

        for i in tqdm(indices, desc=desc, unit="frame", disable=not progress):
            yield self.frame(int(i))

    def close(self) -> None:
        self.renderer.close()


def render_clip(
    clip: Clip,
    out: str | Path,
    config: PreviewConfig | None = None,
    fps: float | None = None,
    start_s: float = 0.0,
    end_s: float | None = None,
    strip_times: Sequence[float] | None = None,
    progress: bool = True,
    robot=None,
) -> Path:
    """Render ``clip`` to ``out`` (.mp4, .gif or .png strip); returns the path."""
    out = Path(out)
    suffix = out.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(f"output must end in {', '.join(SUFFIXES)}", out)
    cfg = config or PreviewConfig()
    if suffix == ".png":
        times = list(strip_times) if strip_times else list(np.linspace(0, clip.t_s[-1], 4))
        indices = [int(np.argmin(np.abs(clip.t_s - t))) for t in times]
    else:
        rate = fps if fps is not None else (cfg.gif_fps if suffix == ".gif" else None)
        indices = list(_frame_indices(clip, rate, start_s, end_s))
    play_fps = clip.fps if len(indices) < 2 else 1.0 / float(np.median(np.diff(clip.t_s[indices])))
    out.parent.mkdir(parents=True, exist_ok=True)
    renderer = ClipRenderer(clip, robot, cfg)

    def write(tmp: Path) -> None:
        frames = renderer.frames(indices, progress=progress, desc=f"preview {out.name}")
        if suffix == ".mp4":
            _write_mp4(frames, tmp, play_fps, (cfg.width, cfg.height))
        elif suffix == ".gif":
            write_gif(frames, tmp, play_fps)
        else:
            _write_png_strip(frames, tmp)

    try:
        return write_atomic(out, write, suffix=suffix)
    finally:
        renderer.close()


def _write_mp4(frames: Iterator[np.ndarray], path: Path, fps: float, size: tuple[int, int]) -> None:
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    if not writer.isOpened():
        raise InputError("OpenCV cannot open an MP4 writer", path)
    try:
        for rgb in frames:
            writer.write(np.ascontiguousarray(rgb[:, :, ::-1]))  # RGB -> BGR
    finally:
        writer.release()


def write_gif(frames: Iterable[np.ndarray], path: Path, fps: float) -> None:
    """An endlessly looping GIF of RGB frames, 128 colours each: a few MB for a 10-s robot video at 320 x 240."""
    from PIL import Image

    images = [Image.fromarray(rgb).quantize(colors=128, method=Image.Quantize.MEDIANCUT) for rgb in frames]
    duration_ms = int(round(1000.0 / fps))
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=duration_ms, loop=0)


def _write_png_strip(frames: Iterator[np.ndarray], path: Path) -> None:
    from PIL import Image

    strip = np.concatenate(list(frames), axis=1)
    # A 256-colour palette keeps documentation pictures at a few tens of KB.
    image = Image.fromarray(strip).quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    image.save(path, format="PNG", optimize=True)
