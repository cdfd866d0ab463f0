"""The clips' phi by kinematic playback, expert transitions (phi(s), phi(s')) and expert resets.

A clip carries joint positions and the base orientation only; the rest of Cassi's full features
is derived from its kinematic playback (``dataset_tools.render.playback``: the base above the origin at
the height where the lowest foot touches the floor):
  - planted feet: a keyframe clip's stance schedule (``meta["gait"]``: period, per foot touchdown
    phase and duty), else the feet within 1 mm of the floor;
  - base height: the playback height while a foot is planted; in a flight phase (no foot planted,
    the leap) the ballistic arc from the lift-off height to the touchdown height (gravity 9.81),
    where the lowest-foot rule would put a swinging foot on the floor;
  - base linear velocity: horizontally, minus the mean velocity (relative to the base) of the feet
    planted over a frame interval (a planted foot stands still in the world), carried over
    intervals without a planted foot (a flight phase keeps its horizontal speed); vertically,
    the height's rate of change;
  - base angular velocity from consecutive quaternions, joint velocities from q (both central
    differences inside the clip, one-sided at its ends), projected gravity from the quaternion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from smsl_train.cassi.features import features_from_parts
from smsl_train.env.resets import ExpertMotion, ExpertResetSource
from smsl_train.env.rotations import angular_velocity_body, quat_rotate_inverse, xyzw_to_wxyz
from smsl_train.trainer.expert_data import frames_at, sampling_weights

CONTACT_M = 1e-3  # a foot sphere's bottom this close to the floor is planted (clips put stance feet at 0)


@dataclass
class ClipKinematics:
    """Per-frame quantities of one clip's playback (T rows), float64."""

    joint_pos: torch.Tensor  # (T, J) rad
    joint_vel: torch.Tensor  # (T, J) rad/s
    quat_wxyz: torch.Tensor  # (T, 4)
    base_lin_vel_world: torch.Tensor  # (T, 3) m/s
    base_lin_vel: torch.Tensor  # (T, 3) m/s, base frame
    base_ang_vel: torch.Tensor  # (T, 3) rad/s, base frame
    base_height: torch.Tensor  # (T,) m
    planted: np.ndarray  # (T, L) bool, feet on the floor

    def features(self, features: str) -> torch.Tensor:
        return features_from_parts(features, self.joint_pos, self.joint_vel, self.quat_wxyz, self.base_lin_vel,
                                   self.base_ang_vel, self.base_height)


def _central(forward: np.ndarray) -> np.ndarray:
    """Per-frame values (T, ...) from per-interval values (T-1, ...): the mean of the two
    neighbouring intervals inside, the one interval at the ends."""
    out = np.empty((len(forward) + 1, *forward.shape[1:]))
    out[0], out[-1] = forward[0], forward[-1]
    out[1:-1] = 0.5 * (forward[:-1] + forward[1:])
    return out


def stance_schedule(motion: ExpertMotion, num_frames: int, legs: Sequence[str]) -> np.ndarray | None:
    """(T, L) bool planted feet of a keyframe clip from its ``meta["gait"]`` (the keyframe
    converter's schedule, ``dataset_tools.keyframes``), None for a clip without one."""
    gait = motion.gait
    if not gait or "period_s" not in gait or not isinstance(gait.get("stance"), dict):
        return None
    phase = np.mod(np.arange(num_frames) / motion.fps / float(gait["period_s"]), 1.0)
    out = np.zeros((num_frames, len(legs)), dtype=bool)
    eps = 1e-9
    for k, leg in enumerate(legs):
        if leg not in gait["stance"]:
            continue
        td, duty = gait["stance"][leg]
        u = np.mod(phase - td, 1.0)
        u = np.where(u > 1 - 1e-6, 0.0, u)
        out[:, k] = u <= duty + 1e-6 + eps
    return out


def ballistic_flights(height: np.ndarray, planted_any: np.ndarray, dt: float, g: float = 9.81) -> np.ndarray:
    """``height`` (T,) with every run of frames without a planted foot (between two frames with
    one) replaced by the ballistic arc from the frame before to the frame after."""
    out = height.copy()
    t = 0
    while t < len(out):
        if planted_any[t]:
            t += 1
            continue
        end = t
        while end < len(out) and not planted_any[end]:
            end += 1
        if t > 0 and end < len(out):
            a, b = t - 1, end
            s = np.arange(a, b + 1) * dt
            line = np.interp(s, [s[0], s[-1]], [out[a], out[b]])
            out[a:b + 1] = line + 0.5 * g * (s - s[0]) * (s[-1] - s)
        t = end
    return out


def clip_kinematics(motion: ExpertMotion, robot) -> ClipKinematics:
    """Kinematic playback of one clip (see the module docstring)."""
    q = np.asarray(motion.q, dtype=np.float64)
    if len(q) < 2:
        raise ValueError(f"clip {motion.name}: needs at least 2 frames")
    dt = 1.0 / motion.fps
    qx = np.asarray(motion.base_quat_xyzw, dtype=np.float64)
    qw = xyzw_to_wxyz(torch.as_tensor(qx / np.linalg.norm(qx, axis=1, keepdims=True)))
    flips = torch.where((qw[1:] * qw[:-1]).sum(-1) < 0, -1.0, 1.0).double()
    qw[1:] *= torch.cumprod(flips, 0)[:, None]
    model = robot.mujoco_model(visual=False)
    data = mujoco.MjData(model)
    sites = [model.site(f).id for f in robot.foot_frames]
    feet = np.empty((len(q), len(sites), 3))
    height = np.empty(len(q))
    for t in range(len(q)):
        data.qpos[:] = 0.0
        data.qpos[3:7] = qw[t].numpy()
        data.qpos[7:] = q[t]
        mujoco.mj_kinematics(model, data)
        feet[t] = data.site_xpos[sites]
        height[t] = robot.foot_radius - feet[t, :, 2].min()
    planted = stance_schedule(motion, len(q), robot.leg_names)
    if planted is None:
        planted = feet[:, :, 2] + height[:, None] - robot.foot_radius < CONTACT_M
    height = ballistic_flights(height, planted.any(axis=1), dt)
    both = planted[1:] & planted[:-1]
    step = np.diff(feet[:, :, :2], axis=0)  # (T-1, L, 2) foot displacement relative to the base
    horizontal = np.zeros((len(q) - 1, 2))
    last = np.zeros(2)
    for t in range(len(q) - 1):
        if both[t].any():
            last = -step[t, both[t]].mean(axis=0) / dt
        horizontal[t] = last
    # Intervals before the first planted one take its velocity (a clip that starts in flight).
    first = np.flatnonzero(both.any(axis=1))
    if first.size:
        horizontal[: first[0]] = horizontal[first[0]]
    lin_world = np.concatenate([_central(horizontal), np.gradient(height, dt)[:, None]], axis=1)
    w = angular_velocity_body(qw[:-1], qw[1:], dt).numpy()
    lin_world_t = torch.as_tensor(lin_world)
    return ClipKinematics(
        joint_pos=torch.as_tensor(q),
        joint_vel=torch.as_tensor(np.gradient(q, dt, axis=0)),
        quat_wxyz=qw,
        base_lin_vel_world=lin_world_t,
        base_lin_vel=quat_rotate_inverse(qw, lin_world_t),
        base_ang_vel=torch.as_tensor(_central(w)),
        base_height=torch.as_tensor(height),
        planted=planted,
    )


class ExpertFeatureTransitions:
    """Expert (phi(s), phi(s')) pairs one policy step apart, drawn as ``trainer.expert_data``'s
    joint-position pairs are (clip by weight, time uniform, linear between frames); the same
    ``sample`` / ``sample_labeled`` interface, so AMPPPO's discriminator update takes it as is.
    The clips are unlabelled for Cassi: ``sample_labeled``'s labels are the env skill of every
    clip (all the same)."""

    def __init__(self, motions: Sequence[ExpertMotion], robot, dt: float, features: str,
                 weights: Sequence[float] | None = None):
        if not motions:
            raise ValueError("expert features: no clips")
        self.dt = dt
        self.phi: list[torch.Tensor] = []
        self.fps: list[float] = []
        durations = []
        for m in motions:
            phi = clip_kinematics(m, robot).features(features).float()
            duration = (len(phi) - 1) / float(m.fps)
            if duration <= dt:
                raise ValueError(f"clip {m.name}: {duration:.3f} s long, shorter than one policy step ({dt} s)")
            self.phi.append(phi)
            self.fps.append(float(m.fps))
            durations.append(duration)
        self.durations = torch.tensor(durations)
        self.weights = sampling_weights(weights, len(motions))
        self.state_dim = self.phi[0].shape[1]

    def _at(self, clip: int, t: torch.Tensor) -> torch.Tensor:
        return frames_at(self.phi[clip], self.fps[clip], t)

    def sample(self, n: int, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        s, s_next, _ = self.sample_labeled(n, generator)
        return s, s_next

    def sample_labeled(self, n: int, generator: torch.Generator | None = None):
        clips = torch.multinomial(self.weights, n, replacement=True, generator=generator)
        u = torch.rand(n, generator=generator)
        s = torch.empty(n, self.state_dim)
        s_next = torch.empty(n, self.state_dim)
        for c in torch.unique(clips).tolist():
            rows = torch.nonzero(clips == c).flatten()
            t = u[rows] * (self.durations[c] - self.dt)
            s[rows] = self._at(c, t)
            s_next[rows] = self._at(c, t + self.dt)
        return s, s_next, torch.ones(n, dtype=torch.long)  # QUADRUPED: the one env skill of every gait


def expert_reset_source(motions: Sequence[ExpertMotion], robot, velocities: bool) -> ExpertResetSource:
    """The env's expert reset source over every frame of the clips, with the playback's base
    twist and joint velocities (``velocities``: Cassi's full dataset) or with none at all (the pos
    dataset has no velocities: those episodes start at rest)."""
    source = ExpertResetSource(list(motions), robot)
    if velocities:
        kin = [clip_kinematics(m, robot) for m in motions]
        source.base_lin_vel = torch.cat([k.base_lin_vel_world for k in kin]).float()
    else:
        source.joint_vel.zero_()
        source.base_lin_vel.zero_()
        source.base_ang_vel.zero_()
    return source


