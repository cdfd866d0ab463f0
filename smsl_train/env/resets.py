"""Where episodes start: expert clip frames, a state-sampler hook (STA) or random poses.

Paper section 4.1: an episode starts from the expert dataset with probability 1 - p and from the
STA buffer with probability p (Table 2: p = 0.3). Every source gives joint positions, the base
orientation and velocities; the height is never taken from a source: the robot is placed so
that its lowest foot touches the ground under it (MuJoCo kinematics through the backend, so the
rule holds on the rough terrain too). A random yaw is applied on top of every orientation
(commands are relative to the heading, so clips' yaw carries no meaning here).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import torch

from dataset_tools.files import InputError
from robots.floor import base_height_on_floor
from robots.spec import RobotSpec
from smsl_train.env.backend import PhysicsBackend
from smsl_train.env.config import SKILLS, ResetConfig
from smsl_train.env.rotations import angular_velocity_body, quat_mul, quat_rotate, xyzw_to_wxyz, yaw_quat


@dataclass
class ResetStates:
    """Start states for n environments (height left to the lowest-foot rule)."""

    joint_pos: torch.Tensor  # (n, J) rad
    base_quat: torch.Tensor  # (n, 4) wxyz
    joint_vel: torch.Tensor  # (n, J) rad/s
    base_lin_vel: torch.Tensor  # (n, 3) m/s, world
    base_ang_vel: torch.Tensor  # (n, 3) rad/s, base frame

    def __len__(self) -> int:
        return self.joint_pos.shape[0]

    @staticmethod
    def from_robot_state(state: Any, ids: torch.Tensor | None = None) -> ResetStates:
        """The start states that reproduce rows ``ids`` of a RobotState (what an STA buffer keeps)."""
        rows = slice(None) if ids is None else ids
        return ResetStates(
            state.joint_pos[rows].clone(),
            state.base_quat[rows].clone(),
            state.joint_vel[rows].clone(),
            state.base_lin_vel_world[rows].clone(),
            state.base_ang_vel[rows].clone(),
        )

    @staticmethod
    def merge(n: int, parts: list[tuple[torch.Tensor, ResetStates]]) -> ResetStates:
        """Scatter each part's rows (positions ``rows`` in 0..n-1) into one batch of n."""
        first = parts[0][1]
        out = ResetStates(
            *(
                torch.empty((n, *t.shape[1:]), dtype=t.dtype, device=t.device)
                for t in (first.joint_pos, first.base_quat, first.joint_vel, first.base_lin_vel, first.base_ang_vel)
            )
        )
        for rows, part in parts:
            for name in ("joint_pos", "base_quat", "joint_vel", "base_lin_vel", "base_ang_vel"):
                getattr(out, name)[rows] = getattr(part, name).to(getattr(out, name).dtype)
        return out


class StateSampler(Protocol):
    """Hook for the STA buffer (trainer issue): start states for n environments, or None when it
    has none yet (those environments then start from the expert clips)."""

    def sample(self, n: int, skills: torch.Tensor, generator: torch.Generator) -> ResetStates | None: ...


@dataclass(frozen=True)
class ExpertMotion:
    """One expert clip as plain arrays: what ``dataset_tools.Clip`` carries."""

    q: np.ndarray  # (T, n) rad, joint positions in robot joint order
    base_quat_xyzw: np.ndarray  # (T, 4)
    fps: float  # frames per second
    skill: int | str  # index into config.SKILLS or one of its names
    name: str = ""
    joint_names: tuple[str, ...] | None = None  # checked against the robot's joint order when given
    # A keyframe clip's stance schedule (meta["gait"]: period_s, stance {leg: [touchdown, duty]}),
    # None for other clips; the Cassi baseline's playback features use it (smsl_train/cassi/expert.py).
    gait: dict | None = None

    @classmethod
    def from_clip(cls, clip: Any, skill: int | str | None = None, name: str | None = None) -> ExpertMotion:
        """From a ``dataset_tools.Clip`` (fields q, base_quat_xyzw, fps, skill, joint_names, meta);
        ``skill`` overrides the clip's label (e.g. to map "trot" to "quadruped")."""
        meta = getattr(clip, "meta", None) or {}
        return cls(
            q=np.asarray(clip.q),
            base_quat_xyzw=np.asarray(clip.base_quat_xyzw),
            fps=float(clip.fps),
            skill=clip.skill if skill is None else skill,
            name=name or str(meta.get("name", "") if isinstance(meta, dict) else ""),
            joint_names=tuple(clip.joint_names) if getattr(clip, "joint_names", None) is not None else None,
            gait=meta.get("gait") if isinstance(meta, dict) and isinstance(meta.get("gait"), dict) else None,
        )


def skill_index(skill: int | str, where: str) -> int:
    if isinstance(skill, str):
        if skill not in SKILLS:
            raise ValueError(f"{where}: unknown skill '{skill}' (known: {', '.join(SKILLS)})")
        return SKILLS.index(skill)
    if not 0 <= int(skill) < len(SKILLS):
        raise ValueError(f"{where}: skill index {skill} out of range 0..{len(SKILLS) - 1}")
    return int(skill)


class ExpertResetSource:
    """Start states drawn uniformly from the frames of the expert clips of the commanded skill.

    Velocities by finite differences (central inside a clip, one-sided at its ends): joint
    velocities from q, the base angular velocity from consecutive quaternions, the vertical base
    velocity from the lowest-foot height of consecutive frames; the horizontal base velocity is
    zero (clips carry no base position). A skill without clips falls back to all frames.
    """

    def __init__(self, motions: Sequence[ExpertMotion], robot: RobotSpec):
        if not motions:
            raise ValueError("expert reset source: no clips")
        n = robot.num_joints
        pos, quat, jvel, lvel, avel, skill = [], [], [], [], [], []
        for k, m in enumerate(motions):
            where = f"clip {m.name or k}"
            q = np.asarray(m.q, dtype=np.float64)
            qx = np.asarray(m.base_quat_xyzw, dtype=np.float64)
            if m.joint_names is not None and tuple(m.joint_names) != robot.joint_names:
                raise InputError(  # a clip of another robot or joint order: the user's file
                    f"{where}: joint order {list(m.joint_names)} differs from the robot's {list(robot.joint_names)}"
                )
            if q.ndim != 2 or q.shape[1] != n:
                raise ValueError(f"{where}: q has shape {q.shape}, expected (T, {n})")
            if qx.shape != (len(q), 4):
                raise ValueError(f"{where}: base_quat_xyzw has shape {qx.shape}, expected ({len(q)}, 4)")
            if len(q) < 2:
                raise ValueError(f"{where}: needs at least 2 frames, has {len(q)}")
            if not (np.isfinite(q).all() and np.isfinite(qx).all()):
                raise ValueError(f"{where}: contains NaN or Inf")
            if not m.fps > 0:
                raise ValueError(f"{where}: fps must be positive, is {m.fps}")
            norm = np.linalg.norm(qx, axis=1, keepdims=True)
            if (norm < 1e-6).any():
                raise ValueError(f"{where}: zero quaternion")
            qw = xyzw_to_wxyz(torch.as_tensor(qx / norm))
            # consecutive quaternions on the same hemisphere, so differences are short rotations
            flips = torch.where((qw[1:] * qw[:-1]).sum(-1) < 0, -1.0, 1.0).double()
            qw[1:] *= torch.cumprod(flips, 0)[:, None]
            dt = 1.0 / m.fps
            w_fwd = angular_velocity_body(qw[:-1], qw[1:], dt)  # (T-1, 3), between frames t and t+1
            w = torch.empty(len(qw), 3, dtype=torch.float64)
            w[0], w[-1] = w_fwd[0], w_fwd[-1]
            w[1:-1] = 0.5 * (w_fwd[:-1] + w_fwd[1:])
            height = base_height_on_floor(robot, q, qw.numpy())
            vz = np.gradient(height, dt)
            pos.append(torch.as_tensor(q))
            quat.append(qw)
            jvel.append(torch.as_tensor(np.gradient(q, dt, axis=0)))
            lvel.append(torch.as_tensor(np.stack([np.zeros_like(vz), np.zeros_like(vz), vz], axis=1)))
            avel.append(w)
            skill.append(torch.full((len(q),), skill_index(m.skill, where), dtype=torch.long))
        self.joint_pos = torch.cat(pos).float()
        self.base_quat = torch.cat(quat).float()
        self.joint_vel = torch.cat(jvel).float()
        self.base_lin_vel = torch.cat(lvel).float()
        self.base_ang_vel = torch.cat(avel).float()
        self.frame_skill = torch.cat(skill)
        self.frames_of_skill = [torch.nonzero(self.frame_skill == s).flatten() for s in range(len(SKILLS))]
        self.num_frames = len(self.frame_skill)

    def sample(self, skills: torch.Tensor, generator: torch.Generator) -> ResetStates:
        frames = torch.empty(len(skills), dtype=torch.long)
        skills_cpu = skills.cpu()
        for s in range(len(SKILLS)):
            rows = torch.nonzero(skills_cpu == s).flatten()
            if len(rows) == 0:
                continue
            pool = self.frames_of_skill[s]
            if len(pool) == 0:
                pool = torch.arange(self.num_frames)
            frames[rows] = pool[torch.randint(len(pool), (len(rows),), generator=generator)]
        return ResetStates(
            self.joint_pos[frames],
            self.base_quat[frames],
            self.joint_vel[frames],
            self.base_lin_vel[frames],
            self.base_ang_vel[frames],
        )


class RandomResetSource:
    """Default pose plus uniform joint noise (clipped to the training limits), level base, at rest."""

    def __init__(self, robot: RobotSpec, joint_noise: float):
        self.default = torch.as_tensor(robot.default_pose, dtype=torch.float32)
        self.lower = torch.as_tensor(robot.joint_limits.lower, dtype=torch.float32)
        self.upper = torch.as_tensor(robot.joint_limits.upper, dtype=torch.float32)
        self.noise = joint_noise

    def sample(self, skills: torch.Tensor, generator: torch.Generator) -> ResetStates:
        n, j = len(skills), len(self.default)
        noise = (2 * torch.rand((n, j), generator=generator) - 1) * self.noise
        q = torch.maximum(torch.minimum(self.default + noise, self.upper), self.lower)
        quat = torch.zeros(n, 4)
        quat[:, 0] = 1.0
        return ResetStates(q, quat, torch.zeros(n, j), torch.zeros(n, 3), torch.zeros(n, 3))


SOURCE_EXPERT, SOURCE_STATE_SAMPLER, SOURCE_RANDOM = 0, 1, 2
PROBE_HEIGHT = 10.0  # m, base height of the kinematics-only pass of place_on_ground


class ResetManager:
    """Chooses a source per environment, draws the states, places them on the ground."""

    def __init__(
        self,
        cfg: ResetConfig,
        robot: RobotSpec,
        expert: ExpertResetSource | None = None,
        state_sampler: StateSampler | None = None,
    ):
        self.cfg = cfg
        self.expert = expert
        self.state_sampler = state_sampler
        self.random = RandomResetSource(robot, cfg.random_joint_noise)

    def draw(self, skills: torch.Tensor, generator: torch.Generator) -> tuple[ResetStates, torch.Tensor]:
        """States for len(skills) environments and the source used for each (SOURCE_*)."""
        n = len(skills)
        u = torch.rand(n, generator=generator)
        source = torch.full((n,), SOURCE_EXPERT, dtype=torch.long)
        if self.state_sampler is not None:
            source[u < self.cfg.p_state_sampler] = SOURCE_STATE_SAMPLER
        p0 = self.cfg.p_state_sampler if self.state_sampler is not None else 0.0
        source[(u >= p0) & (u < p0 + self.cfg.p_random)] = SOURCE_RANDOM
        if self.expert is None:
            source[source == SOURCE_EXPERT] = SOURCE_RANDOM
        parts = []
        rows = torch.nonzero(source == SOURCE_STATE_SAMPLER).flatten()
        if len(rows):
            states = self.state_sampler.sample(len(rows), skills[rows], generator)
            if states is None:  # empty buffer: these start from the clips (or at random)
                source[rows] = SOURCE_EXPERT if self.expert is not None else SOURCE_RANDOM
            else:
                if len(states) != len(rows):
                    raise ValueError(f"state sampler returned {len(states)} states for {len(rows)} environments")
                parts.append((rows, states))
        for code, src in ((SOURCE_EXPERT, self.expert), (SOURCE_RANDOM, self.random)):
            rows = torch.nonzero(source == code).flatten()
            if len(rows):
                parts.append((rows, src.sample(skills[rows], generator)))
        return ResetStates.merge(n, parts), source

    def apply(
        self,
        backend: PhysicsBackend,
        ids: torch.Tensor,
        states: ResetStates,
        generator: torch.Generator,
        terrain_half_size: float | None,
    ) -> None:
        """Write the states into the backend at ids, with random yaw and the lowest-foot height."""
        n = len(ids)
        quat = states.base_quat.double()
        lin = states.base_lin_vel.double()
        if self.cfg.random_yaw:
            yaw = yaw_quat((2 * torch.rand(n, generator=generator) - 1) * torch.pi).double()
            quat = quat_mul(yaw, quat)
            lin = quat_rotate(yaw, lin)
        quat = quat / quat.norm(dim=-1, keepdim=True)
        qpos = torch.zeros(n, 7 + states.joint_pos.shape[1], dtype=torch.float64)
        if terrain_half_size is not None:
            half = min(self.cfg.spawn_half_range, terrain_half_size - 1.0)
            qpos[:, :2] = (2 * torch.rand(n, 2, generator=generator, dtype=torch.float64) - 1) * half
        qpos[:, 3:7] = quat
        qpos[:, 7:] = states.joint_pos.double()
        qvel = torch.cat((lin, states.base_ang_vel.double(), states.joint_vel.double()), dim=-1)
        place_on_ground(backend, ids, qpos, qvel, self.cfg.ground_clearance)


def place_on_ground(
    backend: PhysicsBackend, ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor, clearance: float = 0.0
) -> None:
    """Set states at ids with the base height chosen so that the lowest foot sphere touches the
    ground under it (plus ``clearance`` m). qpos (n, nq) with any z; qvel (n, nv)."""
    qpos = qpos.clone()
    qpos[:, 2] = PROBE_HEIGHT  # kinematics well above the ground: no contacts to compute
    backend.set_state(ids, qpos, qvel)
    backend.forward(ids, positions_only=True)
    feet = backend.foot_pos[ids].double()  # (n, 4, 3)
    ground = backend.ground_height(feet[..., :2]).double()
    lift = (ground + backend.foot_radius - feet[..., 2]).max(-1).values.to(qpos.device)
    qpos[:, 2] = PROBE_HEIGHT + lift + clearance
    backend.set_state(ids, qpos, qvel)
    backend.forward(ids)
