"""Typed configuration of the Solo8 skill environment, with the paper's values as defaults.

Sources: "SMSL" paper (../shared/paper/smsl_paper.txt) sections 3, 4.1, 4.4 and Table 2;
robot facts come from ``robots.load("solo8")`` and are not repeated here. Where the paper is
ambiguous the decision is written next to the value (see also rewards.py and terminations.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dataset_tools.files import InputError

# Skill command order: one-hot index. Paper section 4.1: "{1,0} indicates the command for bipedal
# walking", so index 0 is the biped and index 1 the quadruped.
SKILLS: tuple[str, ...] = ("biped", "quadruped")
BIPED, QUADRUPED = 0, 1


@dataclass(frozen=True)
class CommandConfig:
    velocity_range: tuple[float, float] = (-0.5, 0.5)  # m/s, c_v (paper section 4.1)
    episode_steps: int = 1000  # policy steps per episode (paper section 4.2: 1,000 timesteps)
    switch_step: int = 500  # the skill command switches at this step (paper section 4.2: 500 each)
    # At the switch a new skill is drawn from the skill sampler (it may equal the first one: ACSM
    # decides what is trained), and a new c_v is drawn. Decision: the paper says only that the
    # skill "switches"; drawing keeps same-skill pairs, which the survival heatmap also evaluates.
    resample_velocity_at_switch: bool = True
    # Not in the paper (0 = off: one switch, at switch_step): the skill command is drawn again
    # every switch_interval steps after switch_step, so an episode has more than two halves. An
    # episode of the paper's has at most one rise (quadruped -> biped), about 1 % of the training
    # steps with 1,024 envs; switch_step = switch_interval = 250 gives three switches per episode
    # (four 5 s segments) and three times the practice of each transition. The evaluation keeps
    # the paper's single switch.
    switch_interval: int = 0

    def __post_init__(self):
        if self.switch_interval < 0:
            raise InputError(f"commands.switch_interval: {self.switch_interval} is negative (0 = one switch)")


@dataclass(frozen=True)
class GoalRewardConfig:
    """Eqs. 9-18 and Table 2."""

    w_goal: float = 1.0  # omega^G (Table 2): env reward = w_goal * r^G
    w_quad_gait: float = 5.0  # omega^Q_gait (Table 2)
    w_biped_gait: float = 4.0  # omega^B_gait (Table 2)
    w_foot_lift: float = 1.0  # omega^fh (Table 2)
    sigma_foot_lift: float = 0.025  # m, sigma^fh (Table 2)
    foot_lift_target: float = 0.03  # m, h*_foot: the paper prints "0.03cm", read as 0.03 m (DOMAIN.md s1)
    w_velocity: float = 1.0  # omega^v (Table 2), eq. 11 (quadruped)
    # omega^v of eq. 16 (biped). The paper has one omega^v = 1.0 for both skills (Table 2); a
    # separate knob because the biped's velocity term is only ~6% of its optimum (docs/experiments/biped-stance.md).
    w_biped_velocity: float = 1.0
    # Eq. 16 pays only while eq. 13's top step is reached (both front feet above its last
    # threshold, 0.25 m), i.e. only an upright robot earns velocity reward. Not in the paper (off):
    # with it off and a larger w_biped_velocity, a CPU run learned to follow c_v on the biped
    # command by rocking between upright and tilted (docs/experiments/biped-stance.md).
    biped_velocity_upright_only: bool = False
    sigma_velocity: float = 0.25  # m/s, sigma^v (Table 2)
    # Not in the paper (off): pay each skill's r^G divided by its optimum r*_x (the ACSM's, from
    # these definitions), so that both skills pay at most about 1 per step. With the paper's
    # weights the biped's optimum is 10.08 per step (13.08 with w_biped_velocity = 4), the
    # quadruped's 1.75. rsl-rl normalises the advantages over the whole batch and the critic's
    # loss is dominated by the larger returns, so the quadruped's learning signal shrinks as the
    # biped gets steps (no trot after 1 hour: docs/experiments/contact-grace.md), and eq. 8's threshold, k x the mean
    # mu over all environments, keeps only biped states in the STA buffer.
    scale_to_optimum: bool = False
    w_biped_base: float = 1.0  # omega^B_base (Table 2)
    sigma_biped_base: float = 0.1  # m, sigma^base (Table 2)
    biped_base_target: float = 0.45  # m, expected biped base height (eq. 17)
    sigma_pitch: float = 1.0  # rad, sigma^pitch (Table 2)
    pitch_target: float = 4.71  # rad, eq. 14's target in Isaac Gym's [0, 2 pi) pitch (see rewards.py)
    # Eq. 13 thresholds (m) and values for the two front feet's height.
    front_feet_thresholds: tuple[float, ...] = (0.02, 0.08, 0.16, 0.25)
    front_feet_values: tuple[float, ...] = (0.1, 0.3, 0.6, 1.0)
    # t^{g*}: the longest gait-phase duration that is rewarded. Not given in the paper (our choice):
    # 0.3 s is about half a stride of a 1.7 Hz trot, and 15 policy steps.
    gait_max_duration: float = 0.3  # s
    # Not in the paper (off), per skill in SKILLS order (biped, quadruped): a phase that ends
    # after t <= t^g* pays t^2 / t^g* instead of eq. 9's min(t, t^g*). Eq. 9 pays a phase once, at
    # its end, so with it every cadence whose phases are shorter than t^g* earns the same per
    # second (the 1-hour policies step 12-14 times per second per foot). The ramp pays t / t^g* of
    # that, so phases of exactly t^g* pay best; 0.3 s is the shipped clips' half stride (1.67 Hz
    # in all 3 clips). The optimum r*_x is unchanged (a phase of t^g* pays t^g* either way), and
    # so is t^e.
    gait_ramp: tuple[bool, bool] = (False, False)
    # Gait patterns, contact per foot in [FL, FR, HL, HR] order (paper section 4.4.1.1/4.4.2.1).
    # The paper's first quadruped gait [T,F,T,F] is a lateral pair while its second [F,T,T,F] is
    # diagonal; a trot alternates the diagonals, so we read the first as the typo for [T,F,F,T].
    quad_gaits: tuple[tuple[bool, ...], ...] = ((True, False, False, True), (False, True, True, False))
    biped_gaits: tuple[tuple[bool, ...], ...] = ((False, False, True, False), (False, False, False, True))
    contact_force_threshold: float = 1.0  # N, a foot is in contact when its touch sensor reads more
    # Not in the paper (0 = off): smoothness penalties taken from the env reward each step, the
    # action rate w x sum_j (a_t - a_{t-1})^2 (a: the clipped action, a_{-1} = 0 at an episode
    # start) and the joint acceleration w x sum_j ((qd_t - qd_{t-1}) / dt)^2 rad^2/s^4. The idea
    # is legged_gym's (action_rate and dof_acc). Its scales, -0.01 and -2.5e-7 against a velocity
    # tracking scale of 1.0 (all three times its dt), are the usual magnitudes: 0.01 and 2.5e-7
    # here keep the same ratio to eq. 11's velocity term, whose weight is also 1.0 per step.
    # Neither enters r^G: ACSM and STA see the goal reward alone.
    w_action_rate: float = 0.0
    w_joint_acceleration: float = 0.0
    # The skills whose steps pay the smoothness penalties (by the step's command; SKILLS names).
    # Both by default; ("quadruped",) leaves the rise and the biped free of them, since a rise is a
    # fast whole-body motion that the joint-acceleration cost works against.
    smoothness_skills: tuple[str, ...] = SKILLS
    # Not in the paper (0 = off): a contact schedule on the gait clock (EnvConfig.gait_clock_hz,
    # which it needs), paid on steps under the quadruped command, outside r^G like the smoothness
    # penalties. Each foot's contact is compared with the stance it should have at the clock's
    # phase; the step pays w x the feet's mean agreement (0.5 for contacts unrelated to the clock,
    # 0.89 on the schedule: binary contacts lose at the blurred edges). The clock alone paced
    # nothing (its policy stepped 7-9 times per foot per second at a 1.67 Hz clock:
    # docs/experiments/gait-quality.md); the schedule is the clips' trot, so a cadence off the
    # clock pays less. Positive, not a penalty: a cost per step makes
    # ending the episode pay (the smoothness penalties from the first iteration shortened the
    # episodes and cost the biped its stance).
    w_gait_schedule: float = 0.0
    # Phase offset of each foot's stride (FL, FR, HL, HR), in strides: the trot clips' diagonal
    # pairs (FL+HR, FR+HL) half a stride apart.
    gait_schedule_offsets: tuple[float, float, float, float] = (0.0, 0.5, 0.5, 0.0)
    # Share of its stride each foot stands: the trot clips' duty factor, 0.50 on every foot.
    gait_schedule_duty: float = 0.5
    # Width (in strides, the standard deviation of a normal CDF) over which the wanted stance
    # turns into swing: 0.07 x 0.6 s = 42 ms, two policy steps, so a touchdown a step early or
    # late costs a little, not all.
    gait_schedule_blend: float = 0.07
    # Not in the paper (off): the contact schedule's pay is multiplied by eq. 11's kernel
    # exp(-|c_v - v| / sigma^v). Without it a trot in place earns the whole schedule, as much per
    # step as eq. 11's best, and the scheduled policies reach 0.6-0.9 of every c_v in [-0.5, 0.5]
    # (docs/experiments/gait-quality.md); with it the schedule pays the trot at the commanded speed.
    gait_schedule_tracks_velocity: bool = False
    # Not in the paper (0 = off): one more eq. 11 term, w x exp(-|c_v - v| / sigma^v), on steps
    # under the quadruped command, outside r^G like the schedule (ACSM's scores and the optimum
    # r*_x keep eq. 11 alone): a larger weight on tracking that leaves the method's bookkeeping be.
    w_quad_velocity_extra: float = 0.0

    def __post_init__(self):
        wrong = [f"{name} {value} must be {rule}" for name, value, rule, ok in (
            ("w_gait_schedule", self.w_gait_schedule, ">= 0", self.w_gait_schedule >= 0),
            ("gait_schedule_duty", self.gait_schedule_duty, "in (0, 1)", 0 < self.gait_schedule_duty < 1),
            ("gait_schedule_blend", self.gait_schedule_blend, "> 0", self.gait_schedule_blend > 0),
            ("w_quad_velocity_extra", self.w_quad_velocity_extra, ">= 0", self.w_quad_velocity_extra >= 0),
        ) if not ok]
        if wrong:  # name only what is wrong
            raise InputError("rewards: " + "; ".join(wrong))
        unknown = [s for s in self.smoothness_skills if s not in SKILLS]
        if unknown:
            raise InputError(f"rewards.smoothness_skills: unknown skill {unknown[0]!r} (skills: {', '.join(SKILLS)})")


@dataclass(frozen=True)
class OrientationLimits:
    """Episode ends when the base leaves these (see terminations.py for the angle definitions)."""

    max_roll: float = 1.0  # rad, |lateral tilt| of the base's y axis
    # Nose-up pitch range, rad. Both skills must allow the other's stance (horizontal for the
    # quadruped, vertical nose-up ~pi/2 for the biped) because each transition starts there.
    min_pitch: float = -1.0
    max_pitch: float = 2.2  # beyond ~126 deg the robot has fallen backwards


@dataclass(frozen=True)
class TerminationConfig:
    # Collision geoms whose ground contact ends the episode, per skill (index as SKILLS). A probe
    # learned the bipedal stance by kneeling on the hind shins when only base contact ended the
    # episode (DOMAIN.md s3), so base, upper legs and shins (knees included: the shin capsule
    # starts at the knee) all terminate, for both skills. Feet never terminate: the biped must
    # start its transition from four feet on the ground (front-foot lift is rewarded, eq. 13).
    terminating_links: tuple[tuple[str, ...], ...] = (
        ("base", "upper_legs", "lower_legs"),
        ("base", "upper_legs", "lower_legs"),
    )
    orientation: tuple[OrientationLimits, ...] = (OrientationLimits(), OrientationLimits())
    # Not in the paper (off): under the biped command, a front foot touching the ground ends the
    # episode once the robot has stood in this half (both front feet above stood_front_feet).
    # Without it every CPU policy "stands" by rearing up, tipping forward onto its front feet
    # and pushing back up about once a second (docs/experiments/biped-stance.md); the rise from four
    # feet stays free.
    biped_front_feet_end_after_standing: bool = False
    stood_front_feet: float = 0.25  # m, eq. 13's top threshold
    # Not in the paper (0 = off), per skill (index as SKILLS): for this many seconds after a
    # half of the skill starts (episode start or skill switch), only contact of the
    # contact_grace_links ends the episode. A come-down from the bipedal stance lands hard and
    # often touches a knee or thigh on the way to four feet; with no grace every such landing
    # ended the half within 0.3 s (docs/experiments/contact-grace.md), so the policy never practised
    # the recovery. After the grace the full terminating_links apply again, so kneeling is
    # never a way to live.
    contact_grace_s: tuple[float, ...] = (0.0, 0.0)
    contact_grace_links: tuple[str, ...] = ("base",)
    # Not in the paper (0 = off): per step in which the grace forgave a watched link's contact,
    # this much is taken from the env reward (in the units of w_goal r^G as paid). Without it the
    # grace is a cliff: bipeds rose resting on a hind thigh or shin, and the 13 of 64 that still
    # touched when the grace ended died at 1.0-1.3 s (docs/experiments/grace-penalty.md).
    contact_grace_penalty: float = 0.0


@dataclass(frozen=True)
class ResetConfig:
    # Probability of a reset from the state sampler (STA buffer, Table 2 "P" = 0.3) when one is
    # attached; without one (or while it is empty) that share goes to the expert clips.
    p_state_sampler: float = 0.3
    p_random: float = 0.0  # share of random resets (Cassi used 15%; the paper's SMSL uses none)
    # Random resets: default pose + uniform joint noise, random yaw; rad.
    random_joint_noise: float = 0.3
    random_yaw: bool = True
    # Rough terrain: spawn xy uniform in +-spawn_half_range m (the patch is 10 m wide).
    spawn_half_range: float = 3.0
    # m, added to the lowest-foot height rule. Not 0: a foot at exactly zero distance is in
    # contact or not by rounding (float32 MJX and float64 mujoco.batch: half of 1,000 clip states
    # more than 1e-4 rad apart after one policy step, up to 9e-2 rad); 1 um above the ground
    # every backend starts without that foot contact and lands it in the first substep.
    ground_clearance: float = 1e-6


@dataclass(frozen=True)
class ObservationScales:
    """Policy obs = scaled values; see observations.py for the layout."""

    base_height: float = 1.0  # m -> obs
    joint_pos: float = 1.0  # rad, relative to the default pose
    joint_vel: float = 0.05  # rad/s (legged_gym's dof_vel scale): 20 rad/s -> 1
    base_lin_vel: float = 1.0  # m/s, critic only
    base_ang_vel: float = 0.25  # rad/s, critic only (legged_gym's ang_vel scale)
    foot_height: float = 1.0  # m, critic only


@dataclass(frozen=True)
class ObservationNoise:
    """Uniform additive noise on the policy group, +-value in physical units; 0 = off."""

    base_quat: float = 0.0
    base_height: float = 0.0  # m
    joint_pos: float = 0.0  # rad (paper's robustness test: 0.3)
    joint_vel: float = 0.0  # rad/s (paper's robustness test: 0.5)
    base_ang_vel: float = 0.0  # rad/s, only when the policy sees it (EnvConfig.policy_base_ang_vel)

    @property
    def enabled(self) -> bool:
        return any(
            v > 0 for v in (self.base_quat, self.base_height, self.joint_pos, self.joint_vel, self.base_ang_vel)
        )


@dataclass(frozen=True)
class DomainRandomization:
    """Per-episode randomisation, drawn at each reset; all off by default."""

    friction_range: tuple[float, float] | None = None  # ground sliding friction, e.g. (0.5, 1.25)
    added_base_mass_range: tuple[float, float] | None = None  # kg, e.g. (-0.2, 0.5)
    kp_scale_range: tuple[float, float] | None = None  # multiplies robot kp, e.g. (0.9, 1.1)
    kd_scale_range: tuple[float, float] | None = None  # multiplies robot kd, e.g. (0.9, 1.1)
    push_interval: float | None = None  # s between pushes, e.g. 8.0
    push_max_velocity: float = 0.5  # m/s, planar base velocity added by a push

    @property
    def enabled(self) -> bool:
        return any(
            v is not None
            for v in (
                self.friction_range,
                self.added_base_mass_range,
                self.kp_scale_range,
                self.kd_scale_range,
                self.push_interval,
            )
        )


@dataclass(frozen=True)
class EnvConfig:
    num_envs: int = 1024
    terrain: str = "flat"  # "flat" or "rough" (robots.mjcf.TERRAINS)
    seed: int = 0
    nthread: int = 0  # physics threads, 0 = all cores (cpu backend)
    # Physics backend (env.backends): "cpu" = mujoco.batch on C threads, "mjx" = MuJoCo MJX on
    # JAX; device "cpu" or "cuda" (mjx only) is where the physics and the env's tensors live.
    backend: str = "cpu"
    device: str = "cpu"
    action_clip: float = 10.0  # |action| bound: the target range is then default +- 5 rad (beyond the joint range)
    commands: CommandConfig = field(default_factory=CommandConfig)
    rewards: GoalRewardConfig = field(default_factory=GoalRewardConfig)
    terminations: TerminationConfig = field(default_factory=TerminationConfig)
    resets: ResetConfig = field(default_factory=ResetConfig)
    obs_scales: ObservationScales = field(default_factory=ObservationScales)
    noise: ObservationNoise = field(default_factory=ObservationNoise)
    randomization: DomainRandomization = field(default_factory=DomainRandomization)
    robot: str = "solo8"
    # The policy also sees the base angular velocity (the IMU's gyro). Not the paper's O (section
    # 3 leaves v and omega to the critic); off by default. Balancing upright without a pitch rate
    # must infer it from joint velocities.
    policy_base_ang_vel: bool = False
    # A gait clock in the policy's observation: [sin, cos] of 2 pi f t, t the time since the
    # episode started, when f > 0 (Hz). Not the paper's O; off by default. A pacemaker for the
    # gait's rhythm (a lever for a cadence the style reward does not set): the trot clips' stride
    # is 1.67 Hz (motions/, 0.6 s).
    gait_clock_hz: float = 0.0
    # The gait clock's t counts from the last change of the skill command instead of the episode
    # start (off by default). With the episode's clock a switch comes at whatever phase the
    # episode's length gives it, the same phase in every training episode with the switch at a
    # fixed step; a policy then learns the transition at that phase only. Restarting at the change
    # makes every transition start at phase 0, in training, evaluation and deploy alike.
    gait_clock_restarts_at_switch: bool = False

    def __post_init__(self):
        if self.gait_clock_hz < 0:
            raise InputError(f"gait_clock_hz: {self.gait_clock_hz} is negative (0 = no clock)")
        if self.gait_clock_restarts_at_switch and self.gait_clock_hz <= 0:
            raise InputError("gait_clock_restarts_at_switch needs the gait clock it restarts (gait_clock_hz > 0)")
        if self.rewards.w_gait_schedule > 0 and self.gait_clock_hz <= 0:
            raise InputError(f"rewards.w_gait_schedule: {self.rewards.w_gait_schedule} needs the gait clock it is "
                             "scheduled on (gait_clock_hz > 0)")
