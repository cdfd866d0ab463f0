"""Typed configuration of the SMSL trainer (AMP + STA + ACSM on rsl-rl PPO) and its presets.

Sources: the SMSL paper (../shared/paper/smsl_paper.txt) sections 3.1, 4.1-4.3 and Table 2;
where the paper gives no value, the anchor implementations named in ../shared/notes/DOMAIN.md
section 4 (AMP_for_hardware on the A1, Cassi on the Solo8), each marked at its value.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from dataclasses import dataclass, field

from dataset_tools.files import InputError
from smsl_train.cassi.config import CassiConfig
from smsl_train.env.config import EnvConfig, GoalRewardConfig, ResetConfig, TerminationConfig


@dataclass(frozen=True)
class AmpConfig:
    """Discriminator and reward mix (eqs. 1-3)."""

    w_style: float = 0.02  # omega^I (Table 2); omega^G = 1.0 is the env's GoalRewardConfig.w_goal
    hidden_dims: tuple[int, ...] = (512, 256)  # Cassi (Solo8)
    activation: str = "relu"
    w_gradient_penalty: float = 5.0  # w^GP of eq. 1 (not given in the paper; Cassi uses 5)
    learning_rate: float = 1e-4  # own optimiser (Cassi: lr 1e-4)
    # AdamW weight decay of the hidden layers / of the output layer (AMP_for_hardware 1e-3 / 1e-1).
    weight_decay_trunk: float = 1e-3
    weight_decay_head: float = 1e-1
    logit_regularization: float = 0.0  # x ||W_out||^2, optional (others use 0.01-0.05); off
    replay_size: int = 100_000  # policy transitions kept (Cassi 1e5)
    num_epochs: int = 1  # discriminator passes per iteration over num_mini_batches batches
    num_mini_batches: int = 4
    mini_batch_size: int = 4096  # policy and as many expert transitions per discriminator step
    normalize_input: bool = True  # running mean/std of joint positions (policy and expert data)
    # Sampling weight of each expert clip (None: equal). Clips are sampled by weight, then a time
    # uniformly inside the clip; (q(t), q(t + policy dt)) are interpolated from the clip's frames.
    clip_weights: tuple[float, ...] | None = None
    # Not in the paper (off): the discriminator also gets the transition's skill (one-hot: the
    # expert clip's skill, the policy's commanded skill), so each skill is judged against its own
    # clips. With one unconditioned discriminator a biped that trots, or a quadruped that moves
    # like the biped clip, can still look expert-like.
    condition_on_skill: bool = False
    # Not in the paper (off: None): w_style becomes this once every skill's ACSM score (eq. 6)
    # has been at or above style_raise_scores (SKILLS order: biped, quadruped) for
    # style_raise_patience iterations in a row, and stays there (trainer/style_schedule.py).
    # 0.2 from the start: the biped never reared; 0.2 after an hour of 0.02: every skill kept
    # (docs/experiments/style-weight.md).
    w_style_raised: float | None = None
    # The biped's score passes 0.75 as it begins to stand (iteration ~700 of a 1-hour run); the
    # quadruped's was 0.43-0.79 throughout, so it sets no condition here.
    style_raise_scores: tuple[float, ...] = (0.75, 0.0)
    style_raise_patience: int = 20  # iterations; one iteration's score is noisy
    # Not in the paper (None: off): from the style raise on, the env's skill command switches at
    # (switch_step, switch_interval) of CommandConfig instead of the run's own, e.g. (250, 250):
    # three switches per episode, so three times the rises, once the biped has a stance to rise
    # to. From the first iteration on, they delayed the biped's stance (the raise came at
    # iteration 1,327 against 658: docs/experiments/gait-quality.md).
    switches_raised: tuple[int, int] | None = None
    # Not in the paper (None: off): from the style raise on, the env's smoothness penalties
    # (w_action_rate, w_joint_acceleration of GoalRewardConfig, paid on its smoothness_skills)
    # become these. Paid from the first iteration on, they cost the biped its stance even on the
    # quadruped command alone (docs/experiments/gait-quality.md); at the raise the biped stands.
    smoothness_raised: tuple[float, float] | None = None
    # Not in the paper (None: off): from the style raise on, GoalRewardConfig.gait_ramp becomes
    # this (per skill, SKILLS order). Eq. 9 pays every phase under t^g* the same per second, so a
    # fast diagonal shuffle earns what the clips' 0.3 s phases earn; the ramp pays t / t^g* of
    # that. From the first iteration on, the quadruped went three-legged instead of slowing
    # (docs/experiments/gait-ramp-and-epochs.md); from the raise on, the biped is learned and the
    # diagonal pattern the raised style weight brings is paid more for longer phases.
    gait_ramp_raised: tuple[bool, bool] | None = None
    # Not in the paper (None: off): from the style raise on, the env's contact schedule on the gait
    # clock (GoalRewardConfig.w_gait_schedule) takes this weight and the policy sees the clock
    # (EnvConfig.gait_clock_hz > 0; its columns hold a random phase until then). Paid and seen
    # from the first iteration on, the schedule put the raise at iterations 741-1,590 against the
    # preset's 428-676, and the rise after the switch followed the raise
    # (docs/experiments/gait-quality.md).
    gait_schedule_raised: float | None = None
    # Not in the paper (None: off): from the style raise on, GoalRewardConfig.w_quad_velocity_extra
    # (a second eq. 11 term under the quadruped command, outside r^G) takes this weight, so the
    # stage before the raise, where the biped learns to stand, trains as without it.
    quad_velocity_extra_raised: float | None = None
    # Not in the paper (1 = its pair (s, s')): the discriminator sees H + 1 consecutive joint-position
    # frames at the policy rate, the expert's cut from the clips, the policy's from its last states
    # in the episode. One 50 Hz transition of a fast shuffle can look like a clip's; a window of
    # several frames shows the cadence (AMP variants with short state histories do this).
    history: int = 1

    def __post_init__(self):
        if not isinstance(self.history, int) or self.history < 1:
            raise InputError(f"amp.history must be an integer >= 1 (1: the paper's pair), is {self.history!r}")
        if self.switches_raised is not None and (self.switches_raised[0] < 1 or self.switches_raised[1] < 0):
            raise InputError(f"amp.switches_raised: {list(self.switches_raised)} needs a switch step >= 1 and an "
                             "interval >= 0 (0: one switch)")
        if self.smoothness_raised is not None and (len(self.smoothness_raised) != 2
                                                   or min(self.smoothness_raised) < 0):
            raise InputError(f"amp.smoothness_raised: {list(self.smoothness_raised)} needs two weights >= 0 "
                             "[w_action_rate, w_joint_acceleration]")
        if self.gait_schedule_raised is not None and self.gait_schedule_raised < 0:
            raise InputError(f"amp.gait_schedule_raised: {self.gait_schedule_raised} is negative (a weight >= 0)")
        if self.quad_velocity_extra_raised is not None and self.quad_velocity_extra_raised < 0:
            raise InputError(f"amp.quad_velocity_extra_raised: {self.quad_velocity_extra_raised} is negative "
                             "(a weight >= 0)")
        if self.gait_ramp_raised is not None and len(self.gait_ramp_raised) != 2:
            raise InputError(f"amp.gait_ramp_raised: {list(self.gait_ramp_raised)} needs one entry per skill "
                             "[biped, quadruped]")


@dataclass(frozen=True)
class StaConfig:
    """Self-trajectory augmentation (section 4.3, eqs. 7-8)."""

    enabled: bool = True
    w_sta: float = 0.01  # omega^STA (Table 2)
    k: float = 1.2  # scaling factor of eq. 8 (not given in the paper; our choice: the top states)
    capacity: int = 50_000  # states in B_STA
    # Eviction: first in, first out (a ring): the buffer follows the current policy's good states.
    # At most this many selected states enter per iteration (a uniform random subset of them), so
    # that one iteration cannot flush the buffer.
    max_insert_per_iteration: int = 5_000
    # Reset share p (Table 2: P = 0.3) lives in the env config: EnvConfig.resets.p_state_sampler.
    # Skill of a reset: the new episode's commanded skill is kept (ACSM chooses it) and the stored
    # state is drawn from all skills' states, so that a biped state can start a quadruped episode
    # (the transitions the buffer is for). match_skill=True draws only states of the same skill.
    match_skill: bool = False
    # Not in the paper (off): eq. 8's mean over the environments of the same commanded skill. With
    # one mean over all, the skill with the larger mu fills the buffer: 100 % biped states when the
    # biped's r^G per step is 5-7x the quadruped's, 98 % quadruped states with scale_to_optimum,
    # so one of the two switches gets no STA starts (docs/experiments/contact-grace.md).
    threshold_per_skill: bool = False
    # Which state eq. 7's mu_{t+1} puts in B_STA (docs/decisions.md): "next" s_{t+1}, the state whose
    # V(s_{t+1}) mu holds; "current" s_t, as the paper's text words it ("the criterion for assessing
    # the quality of the state s_t"), the state the step started from.
    stored_state: str = "next"

    def __post_init__(self):
        if self.stored_state not in ("next", "current"):
            raise InputError(f"sta.stored_state must be 'next' or 'current', is {self.stored_state!r}")


@dataclass(frozen=True)
class AcsmConfig:
    """Adaptive command selection (section 4.2, eqs. 5-6)."""

    enabled: bool = True
    # w_x = clip(1 - score_x, floor, 1), p_x = w_x / sum(w): the paper's "minimum sampling
    # probability of 50%" read as the floor of the unnormalised weight (DOMAIN.md s1).
    weight_floor: float = 0.5
    # Exponential smoothing of the per-skill mean goal reward across iterations (1 = this
    # iteration's mean only, the paper's eq. 5).
    smoothing: float = 1.0
    # Not in the paper: the weights set each skill's share of simulated steps, not of draws
    # (p_x ~ w_x / L_x, L_x the mean length of skill x's halves; see trainer/acsm.py).
    step_share: bool = False


@dataclass(frozen=True)
class PpoConfig:
    """PPO and networks (rsl-rl keys). Cassi (Solo8): policy [128, 128, 128], 24 steps per env."""

    num_steps_per_env: int = 24
    actor_hidden_dims: tuple[int, ...] = (128, 128, 128)
    critic_hidden_dims: tuple[int, ...] = (128, 128, 128)
    activation: str = "elu"
    init_noise_std: float = 1.0
    num_learning_epochs: int = 5
    num_mini_batches: int = 4
    learning_rate: float = 1e-3
    gamma: float = 0.99
    lam: float = 0.95
    entropy_coef: float = 0.01
    desired_kl: float = 0.01
    clip_param: float = 0.2
    max_grad_norm: float = 1.0
    use_mixed_precision: bool = False  # bf16 autocast of the PPO update (CPU AMX), rsl-rl 5.5


@dataclass(frozen=True)
class TrainConfig:
    name: str = "smsl"
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PpoConfig = field(default_factory=PpoConfig)
    amp: AmpConfig = field(default_factory=AmpConfig)
    sta: StaConfig = field(default_factory=StaConfig)
    acsm: AcsmConfig = field(default_factory=AcsmConfig)
    # The Cassi baseline (paper section 5.1; smsl_train/cassi, docs/cassi.md): off outside the cassi presets.
    cassi: CassiConfig = field(default_factory=CassiConfig)
    max_iterations: int = 5000  # Cassi: 5000 iterations x 4096 envs x 24 steps
    # Wall-clock budget of `smsl-train train`, minutes (None: none): the run stops after the
    # iteration that passes it, whichever of the two limits comes first. No preset sets one, so
    # that a command and a seed give the same policy on any machine; a user may (--time-limit).
    time_limit_min: float | None = None
    save_interval: int = 50  # iterations between checkpoints
    seed: int = 0
    # torch threads of the rollout (policy inference; env.step always runs on 1) and of the
    # learning update. With OMP_WAIT_POLICY=PASSIVE (the CLI sets it) idle OpenMP workers sleep
    # instead of spinning on the cores MuJoCo needs (measured: docs/benchmarks.md).
    rollout_threads: int = 1
    update_threads: int = 2
    device: str = "cpu"

    def __post_init__(self):
        if self.amp.gait_schedule_raised is not None:
            if self.env.gait_clock_hz <= 0:
                raise InputError(f"amp.gait_schedule_raised: {self.amp.gait_schedule_raised} needs the gait clock "
                                 "it is scheduled on (env.gait_clock_hz > 0)")
            if self.env.rewards.w_gait_schedule > 0:
                raise InputError("amp.gait_schedule_raised pays the schedule from the style raise on; "
                                 f"env.rewards.w_gait_schedule={self.env.rewards.w_gait_schedule} already pays it "
                                 "from the start (set one of the two)")


SMSL_PRESETS = ("smsl", "no-sta", "no-acsm", "amp")  # the SMSL method and its ablations (section 5.3)
# and the section 5.1 baseline family (smsl_train/cassi/presets.py)
PRESETS = (*SMSL_PRESETS, "cassi", "cassi-pos", "cassi-sta")
SIZES = ("cpu", "paper")
# One line per preset and size, for `smsl-train train --help`.
PRESET_HELP = {
    "smsl": "the paper's method: AMP style reward, STA resets, ACSM skill commands",
    "no-sta": "smsl without STA (ablation, paper section 5)",
    "no-acsm": "smsl without ACSM: skills commanded uniformly (ablation)",
    "amp": "plain AMP baseline: no STA, no ACSM, resets 85% expert / 15% random (as Cassi)",
    "cassi": "the section 5.1 baseline: skill variable z, skill classifiers, full features (docs/cassi.md)",
    "cassi-pos": "cassi on joint positions and base orientation only, resets without velocities",
    "cassi-sta": "cassi-pos with STA resets",
}
# The cpu size's iteration count: what one hour of an idle 2-core CPU trains with the preset's
# settings (1,704 iterations in 59 min 45 s; docs/experiments/relu.md), and the iteration at which
# the 1-hour runs were compared.
CPU_ITERATIONS = 1700
SIZE_HELP = {
    "cpu": f"1,024 envs, {CPU_ITERATIONS:,} iterations (about 1 hour on 2 cores); extra env options, smaller "
           "networks and a raised style weight (cpu_env_recipe, preset)",
    "paper": "4,096 envs, 5,000 iterations, the paper's values throughout (for a large machine)",
}


def cpu_env_recipe() -> EnvConfig:
    """The environment of the ``cpu`` size: the paper's, plus the options (all off by default,
    each documented at its field) that gave the first 1-hour 2-core policy that trots both ways,
    stands, walks on its hind legs and switches both ways (three seeds, all with the biped up and
    down 100/100: docs/experiments/grace-penalty.md, preset-seeds.md), and the gait clock that the
    ``cpu`` size's contact schedule runs on (docs/experiments/gait-quality.md). The paper's values
    stay the field defaults and the ``paper`` size keeps them."""
    return EnvConfig(
        num_envs=1024,
        policy_base_ang_vel=True,  # the IMU's gyro: balancing upright needs the pitch rate
        rewards=GoalRewardConfig(
            w_biped_velocity=4.0,  # the biped's velocity term was ~6 % of its optimum
            biped_velocity_upright_only=True,  # no velocity pay for rocking between upright and tilted
            scale_to_optimum=True,  # both skills pay at most ~1 per step (ACSM compares them)
            smoothness_skills=("quadruped",),  # the smoothness raised in preset() leaves the rise free
        ),
        terminations=TerminationConfig(
            biped_front_feet_end_after_standing=True,  # no tipping onto the front feet
            contact_grace_s=(1.0, 1.0),  # s, practise the come-down and the rise
            contact_grace_penalty=1.0,  # the grace is not a cliff
        ),
        # (each option's experiment: docs/experiments/biped-stance.md, contact-grace.md, grace-penalty.md)
        gait_clock_hz=1.67,  # Hz, the trot clips' stride (0.6 s); seen and paid from the style raise on
    )


def preset(name: str = "smsl", size: str = "cpu", **changes) -> TrainConfig:
    """``smsl`` (AMP + STA + ACSM), ``no-sta``, ``no-acsm`` and ``amp`` (plain AMP with Cassi's
    resets: 85% expert, 15% random, uniform skills; the Cassi baseline itself is the ``cassi*``
    family, smsl_train/cassi/presets.py), each in the
    ``cpu`` size (1,700 iterations, about 1 hour on 2 cores: the paper's method with the
    environment options of :func:`cpu_env_recipe`, ACSM step shares, a raised style weight and ReLU networks) or the
    ``paper`` size (4,096 environments, the paper's values throughout). All four presets of a
    size share one environment, so the ablations compare the method alone."""
    if name not in PRESETS:
        raise InputError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})")
    if name.startswith("cassi"):  # the paper's section 5.1 baseline family (smsl_train/cassi/presets.py)
        from smsl_train.cassi.presets import cassi_preset

        return cassi_preset(name, size, **changes)
    if size not in SIZES:
        raise InputError(f"unknown preset size '{size}' (known: {', '.join(SIZES)})")
    if size == "paper":
        env = EnvConfig(num_envs=4096)
        ppo = PpoConfig()
        amp = AmpConfig()
        sta = StaConfig(capacity=200_000, max_insert_per_iteration=20_000)
        iterations = 5000
    else:
        # 1,024 environments fill the physics threads of 2 cores (512-2,048 give the same
        # steps/s, DOMAIN.md s3). A smaller discriminator and 4 epochs x 2 mini-batches keep the
        # learning side near the collection time (docs/benchmarks.md: 5 x 4 costs ~25% more
        # update time).
        # A float32 PPO update, not bf16: on one CPU with native bf16 the same seed's style raise
        # came at iteration 909 in bf16 and at 428 in float32, and the float32 run repeated the
        # shipped policy (trained on a CPU without bf16) bit for bit, so the preset trains the same
        # policy on both CPUs tried; bf16 took the update from 0.98 to 0.41 s per iteration
        # there (docs/experiments/precision.md).
        env = cpu_env_recipe()
        # entropy_coef 0.001, not rsl-rl's usual 0.01: with 0.01 the action std grew from 1.0 to
        # 2.8 over 980 iterations of the smsl preset on the shipped clips (flailing, style reward
        # 0.65 -> 0.045, goal flat at ~1.75 per step after iteration 100); with 0.001 the std fell
        # to 0.27 and goal rose to 3.1 per step, episodes 780 steps long, by iteration 350
        # (measured 2026-12-15, same seed; docs/experiments/entropy.md).
        # activation relu, not rsl-rl's usual elu: on a CPU without bf16 (AMD EPYC Zen 3) elu's exp costs
        # 24% of the fp32 PPO update and a share of the rollout; bench_trainer.py 0.51-0.52 of raw physics
        # against 0.45-0.47 with elu (back to back, 2026-12-17, idle). A 1-hour relu run reached every
        # part of the goal as the elu run did: a more diagonal trot, a rise of ~0.7 against ~0.93 (one seed
        # each; docs/experiments/relu.md).
        ppo = PpoConfig(num_learning_epochs=4, num_mini_batches=2, entropy_coef=0.001,
                        activation="relu")
        # w_style_raised: once the biped stands (its ACSM score holds 0.75), the style weight goes
        # from Table 2's 0.02 to 0.2. Against the same seed without the raise (identical up to it at
        # iteration 766), both at iteration 1,700: DTW to the clips 7.4 / 10.5 / 14.0 against
        # 23.7 / 17.3 / 22.1, 8.0 touchdowns per foot per second against 11-12, every skill kept
        # (docs/experiments/style-weight.md).
        # switches_raised: from the same raise on, the skill command switches at step 150 and then
        # every 145 steps (six rises and come-downs per episode, not one). Every 150 steps the rise
        # went from 0.616 (the paper's one switch) to 1.000 on seed 0, 0.91 on seeds 1 and 2; 145
        # puts the six switches at six phases of the gait clock, so no phase goes unpractised.
        # gait_schedule_raised and smoothness_raised: from the raise on, the contact schedule on
        # the gait clock (weight 1.0, the clock shown from then on) and the action-rate and
        # joint-acceleration penalties on the quadruped command (half of legged_gym's ratio to the
        # velocity term). On seeds 0-2 at iteration 1,700 (100 agents per pair, flat): 1.7-2.7
        # touchdowns per foot per second against 7.5-14.2 with neither, the diagonal pairs
        # 0.72-0.83 of the steps, the rise 0.91-1.00, the come-down 0.99-1.00, DTW to the own clip
        # 7.4-11.2, one command to one clip on every seed; the cost is tracking, 0.062-0.086 m/s
        # against 0.013-0.084 (docs/experiments/gait-quality.md).
        amp = AmpConfig(hidden_dims=(256, 128), replay_size=50_000, num_mini_batches=2, mini_batch_size=4096,
                        w_style_raised=0.2, switches_raised=(150, 145), gait_schedule_raised=1.0,
                        smoothness_raised=(0.005, 1.25e-7))
        sta = StaConfig()
        # A CPU run of about 1 hour on 2 cores, stopped by its iteration count (not by the clock,
        # which would give a slower machine a shorter, different policy). Every schedule of this
        # size counts iterations: w_style_raised's patience, save_interval (1,700 = 34 x 50).
        iterations = CPU_ITERATIONS
    # Not in the paper: each skill's share of simulated steps, not of draws: an episode the biped
    # falls in early is short, so equal draws give it few steps (docs/experiments/biped-stance.md).
    acsm = AcsmConfig(step_share=size == "cpu")
    if name in ("no-sta", "amp"):
        sta = dataclasses.replace(sta, enabled=False)
    if name in ("no-acsm", "amp"):
        acsm = dataclasses.replace(acsm, enabled=False)
    if name == "amp":
        env = dataclasses.replace(env, resets=ResetConfig(p_state_sampler=0.0, p_random=0.15))
    cfg = TrainConfig(name=name, env=env, ppo=ppo, amp=amp, sta=sta, acsm=acsm, max_iterations=iterations)
    return dataclasses.replace(cfg, **changes)


def with_overrides(cfg: TrainConfig, assignments: list[str]) -> TrainConfig:
    """``cfg`` with dotted-path assignments applied, e.g. ``env.rewards.w_biped_velocity=4`` or
    ``ppo.actor_hidden_dims=[256,256]``. Values are read as JSON (numbers, true/false, null, lists)
    and checked against the field's type (an int is a float; a string field takes the text as it
    is). Raises InputError naming the assignment, the expected type and the value that does not fit."""
    data = to_dict(cfg)
    for item in assignments:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise InputError(f"--set '{item}' is not KEY=VALUE")
        node, cls, parts = data, TrainConfig, key.split(".")
        for part in parts[:-1]:
            hints = typing.get_type_hints(cls)
            if part not in hints or not dataclasses.is_dataclass(hints[part]):
                raise InputError(f"--set {item}: '{part}' is not a config section (sections here: "
                                 f"{', '.join(k for k, t in hints.items() if dataclasses.is_dataclass(t))})")
            node, cls = node[part], hints[part]
        hints = typing.get_type_hints(cls)
        name = parts[-1]
        if name not in hints:
            raise InputError(f"--set {item}: unknown key '{name}' in {'.'.join(parts[:-1]) or 'the top level'} "
                             f"(known: {', '.join(hints)})")
        if dataclasses.is_dataclass(hints[name]):
            raise InputError(f"--set {item}: '{name}' is a section, set one of its keys")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        try:
            node[name] = _checked(hints[name], value, text)
        except _Mismatch:
            raise InputError(f"--set {item}: {key} expects {_type_name(hints[name])}, got {text!r}") from None
        try:  # a value of the right type that the section itself refuses (its __post_init__)
            _build(cls, node)
        except InputError as exc:
            raise InputError(f"--set {item}: {exc.problem}") from None
    return from_dict(data)


class _Mismatch(Exception):
    """A --set value that does not fit its field's type."""


def _checked(tp, value, text: str | None = None):
    """``value`` (parsed JSON) as the JSON form of a field of type ``tp`` (lists for tuples, dicts
    for dataclasses); raises _Mismatch. ``text``: the value as typed, which a string field takes."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (types.UnionType, typing.Union):
        if value is None and type(None) in args:
            return None
        for option in (a for a in args if a is not type(None)):
            try:
                return _checked(option, value, text)
            except _Mismatch:
                pass
        raise _Mismatch
    if tp is bool and isinstance(value, bool):
        return value
    if tp is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if tp is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if tp is str:
        if isinstance(value, str):
            return value
        if text is not None and not isinstance(value, (list, dict)):
            return text  # e.g. name=123: the text as typed
    if origin is tuple and isinstance(value, list):
        if len(args) == 2 and args[1] is Ellipsis:
            return [_checked(args[0], v) for v in value]
        if len(value) == len(args):
            return [_checked(a, v) for a, v in zip(args, value, strict=True)]
    if dataclasses.is_dataclass(tp) and isinstance(value, dict):
        hints = typing.get_type_hints(tp)
        if set(value) - set(hints):
            raise _Mismatch
        return {k: _checked(hints[k], v) for k, v in value.items()}
    raise _Mismatch


def _type_name(tp) -> str:
    """A field type as a user reads it: 'a number or null', 'a list of 2 numbers', ..."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (types.UnionType, typing.Union):
        return " or ".join("null" if a is type(None) else _type_name(a) for a in args)
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0]).removeprefix('a ').removeprefix('an ')}s"
        return f"a list of {len(args)} {_type_name(args[0]).removeprefix('a ').removeprefix('an ')}s"
    if dataclasses.is_dataclass(tp):
        return f"an object ({tp.__name__}: {', '.join(f.name for f in dataclasses.fields(tp))})"
    return {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(tp, str(tp))


def to_dict(cfg) -> dict:
    """Plain JSON-compatible dict of a (nested) config dataclass."""
    return dataclasses.asdict(cfg)


def from_dict(data: dict) -> TrainConfig:
    """Inverse of :func:`to_dict` (tuples restored from JSON lists)."""
    return _build(TrainConfig, data)


def _build(cls, data):
    kwargs = {}
    hints = {f.name: f for f in dataclasses.fields(cls)}
    for key, value in data.items():
        if key not in hints:
            raise InputError(f"unknown config key '{key}' for {cls.__name__}")
        default = getattr(cls(), key) if _has_defaults(cls) else None
        if dataclasses.is_dataclass(default):
            kwargs[key] = _build(type(default), value)
        elif isinstance(default, tuple) and default and dataclasses.is_dataclass(default[0]):
            kwargs[key] = tuple(_build(type(default[0]), v) for v in value)
        elif isinstance(value, list):
            kwargs[key] = _tuples(value)
        else:
            kwargs[key] = value
    return cls(**kwargs)


def _has_defaults(cls) -> bool:
    return all(
        f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
        for f in dataclasses.fields(cls)
    )


def _tuples(value):
    return tuple(_tuples(v) for v in value) if isinstance(value, list) else value
