"""Typed settings of the evaluation (paper section 5), with the paper's values as defaults."""

from __future__ import annotations

from dataclasses import dataclass, field

from dataset_tools.files import InputError


@dataclass(frozen=True)
class NoiseCondition:
    """Uniform additive observation noise of one DTW condition (physical units, +-value)."""

    name: str
    joint_pos: float = 0.0  # rad
    joint_vel: float = 0.0  # rad/s


# Section 5.1 / Tables 3-4: "random additive noise to the observations of joint positions and joint
# velocities, with ranges of [-0.3, 0.3] and [-0.5, +0.5]". The tables have one row per range; we
# read each row as one noise source alone, and add the two together as a third condition.
PAPER_NOISE = (
    NoiseCondition("clean"),
    NoiseCondition("joint_pos_0.3", joint_pos=0.3),
    NoiseCondition("joint_vel_0.5", joint_vel=0.5),
    NoiseCondition("both", joint_pos=0.3, joint_vel=0.5),
)


@dataclass(frozen=True)
class EvalConfig:
    # Survival (section 5.1): 500 agents from the same start per ordered skill pair, the command
    # switches at step 500 of 1,000, a reset ("dying") is a termination (falls, not time-outs).
    agents: int = 500
    steps: int = 1000
    switch_step: int = 500
    terrains: tuple[str, ...] = ("flat", "rough")  # the paper's is Isaac Gym's "trimesh"; ours a height field
    # Start state of every agent of a pair: "expert" = frame 0 of the first clip of the first skill
    # (the stance the skill starts from in training), "stand" = the default pose, level, at rest.
    start: str = "expert"
    # DTW (section 5.1, Tables 3-4: "recording 500 timesteps for each skill"): per command, this
    # many agents from expert frames of its skill, the command held for dtw_steps.
    dtw_agents: int = 64
    dtw_steps: int = 500
    dtw_terrain: str = "flat"  # the clips are flat-ground motions
    noise: tuple[NoiseCondition, ...] = field(default_factory=lambda: PAPER_NOISE)
    # Steps after a start or a command switch that velocity tracking leaves out (the robot settles
    # into the gait): 1 s.
    settle_steps: int = 50
    # Gait statistics (eval/gait.py): a step counts as upright when the nose-up pitch is at least
    # upright_min_pitch (1 rad, 57 deg: nearer vertical than level) and both front feet are at
    # least upright_min_front_feet up (eq. 13's second threshold, 0.08 m).
    upright_min_pitch: float = 1.0
    upright_min_front_feet: float = 0.08
    # t-SNE (Figure 8b): joint trajectories of this many agents per skill pair (flat terrain, from
    # the survival run), at most tsne_points points in all (evenly strided); a transition is the
    # first transition_steps after a switch to another skill.
    tsne_agents: int = 4
    tsne_points: int = 2000
    transition_steps: int = 100
    tsne_perplexity: float = 30.0
    seed: int = 0
    # Not in the paper (0: off): per skill, this many c_v evenly over the training range, each held
    # by dtw_agents agents for dtw_steps on dtw_terrain (clean): the tracking curve and its gain.
    velocity_sweep: int = 0

    def __post_init__(self):
        if self.agents < 1 or self.dtw_agents < 1:
            raise InputError("evaluation needs at least one agent")
        if not 0 < self.switch_step < self.steps:
            raise InputError(f"switch step {self.switch_step} must lie inside the {self.steps} steps")
        if self.start not in ("expert", "stand"):
            raise InputError(f"unknown start '{self.start}' (known: expert, stand)")
        if self.velocity_sweep != 0 and self.velocity_sweep < 2:
            raise InputError(f"a velocity sweep needs at least 2 commands per skill (0: none), got {self.velocity_sweep}")
        if self.dtw_steps < 2:
            raise InputError("dtw_steps must be at least 2")
