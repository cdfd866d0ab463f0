"""Offscreen rendering of chosen environments to MP4 (``MUJOCO_GL=egl`` renders on the CPU).

The training model has no visual meshes, so frames are drawn from the robot's visual model (same
joints, same terrain) with the chosen environments' states copied in; several environments are
tiled side by side, each with a camera that follows its base. Encoding: OpenCV's VideoWriter
("mp4v", a project dependency; it works offline) for ``.mp4``, Pillow for ``.gif`` (frames held in
memory until the end). The file is written to a temporary name in the same folder and renamed
when complete, so an interrupted recording leaves no half-written video.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path

import mujoco
import numpy as np
import torch

from dataset_tools.files import InputError

CAMERA_DISTANCE = 1.3  # m from the base
CAMERA_AZIMUTH = 135.0  # deg: front-left three-quarter view
CAMERA_ELEVATION = -15.0  # deg


class VideoRecorder:
    """Records frames of ``env_ids`` of a SkillEnv; call ``capture()`` after each step, then ``close()``.
    ``every``: keep one frame in that many (a GIF at half the control rate is half the size)."""

    def __init__(
        self,
        env,
        env_ids: Sequence[int],
        path: str | Path,
        width: int = 480,
        height: int = 360,
        fps: float | None = None,
        shadows: bool = False,
        every: int = 1,
    ):
        import cv2

        self.env = env
        self.ids = [int(i) for i in env_ids]
        if not self.ids or any(not 0 <= i < env.num_envs for i in self.ids):
            raise InputError(f"env_ids {list(env_ids)} must be a non-empty subset of 0..{env.num_envs - 1}")
        self.path = Path(path)
        self.model = env.robot.mujoco_model(terrain=env.cfg.terrain, visual=True)
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
        self.datas = [mujoco.MjData(self.model) for _ in self.ids]
        self.renderer = mujoco.Renderer(self.model, height, width)
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.distance, self.camera.azimuth, self.camera.elevation = (
            CAMERA_DISTANCE,
            CAMERA_AZIMUTH,
            CAMERA_ELEVATION,
        )
        self.shadows = shadows  # shadows and reflections cost 5x per frame with CPU (Mesa) rendering
        self.every = max(1, int(every))
        self.fps = fps or 1.0 / (env.dt * self.every)
        self.size = (width * len(self.ids), height)
        self.tmp = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix or '.mp4'}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.gif_frames: list[np.ndarray] | None = [] if self.path.suffix.lower() == ".gif" else None
        self.writer = None
        if self.gif_frames is None:
            self.writer = cv2.VideoWriter(str(self.tmp), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, self.size)
            if not self.writer.isOpened():
                raise OSError(f"{self.path}: OpenCV cannot open an MP4 writer")
        self.calls = 0
        self.frames = 0

    def render_frame(self) -> np.ndarray:
        """The current frame, (height, width x len(env_ids), 3) uint8 RGB."""
        qpos = self.env.backend.qpos[self.ids].cpu().numpy()
        tiles = []
        for k, data in enumerate(self.datas):
            data.qpos[:] = qpos[k]
            mujoco.mj_forward(self.model, data)
            self.camera.lookat[:] = data.qpos[:3]
            self.renderer.update_scene(data, self.camera)
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.shadows
            tiles.append(self.renderer.render())
        return np.concatenate(tiles, axis=1)

    def capture(self) -> None:
        self.calls += 1
        if (self.calls - 1) % self.every:
            return
        if self.gif_frames is not None:
            self.gif_frames.append(self.render_frame())
        else:
            self.writer.write(np.ascontiguousarray(self.render_frame()[:, :, ::-1]))  # RGB -> BGR
        self.frames += 1

    def close(self) -> Path:
        self._release()
        if self.frames == 0:
            self.tmp.unlink(missing_ok=True)
            raise ValueError(f"{self.path}: no frames captured")
        if self.gif_frames is not None:
            from dataset_tools.render.preview import write_gif

            write_gif(self.gif_frames, self.tmp, self.fps)
            self.gif_frames = None
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        self._release()
        self.tmp.unlink(missing_ok=True)

    def _release(self) -> None:
        if self.writer is not None:
            self.writer.release()
        self.renderer.close()


def record(
    env,
    policy: Callable[[object], torch.Tensor],
    steps: int,
    path: str | Path,
    env_ids: Sequence[int] = (0,),
    width: int = 480,
    height: int = 360,
    progress: bool = True,
    every: int = 1,
) -> Path:
    """Run ``policy(obs) -> actions`` for ``steps`` policy steps and save the chosen environments
    (every ``every``-th frame)."""
    from tqdm import tqdm

    recorder = VideoRecorder(env, env_ids, path, width, height, every=every)
    try:
        obs = env.get_observations()
        recorder.capture()
        with torch.inference_mode():
            for _ in tqdm(range(steps), desc=f"render {Path(path).name}", disable=not progress):
                obs, _, _, _ = env.step(policy(obs))
                recorder.capture()
    except BaseException:
        recorder.abort()
        raise
    return recorder.close()
