"""Goal rewards, eqs. 9-18 of the paper with Table 2's weights; each term is written once here.

r^G = r^Q + r^B (eq. 4), where only the commanded skill's terms are non-zero:
  quadruped (eq. 12): r^Q = r^Q_gait (eq. 9) + r^fh (eq. 10) + r^Q_v (eq. 11)
  biped (eq. 18):     r^B = r^B_gait (eq. 15, includes r^ffh of eqs. 13-14) + r^B_v (eq. 16) + r^B_base (eq. 17)

Decisions where the paper is ambiguous (DOMAIN.md section 1):
- Gait phases (eq. 9). A gait pattern (config ``quad_gaits`` / ``biped_gaits``) is active while the
  feet's contacts equal it exactly. Its clock t^g counts the time the pattern is held; contact
  states that match no pattern (double support, flight) neither end nor advance the phase. At a
  transition to the other pattern the phase just ended is rewarded once: t^Q_gait = min(t^g, t^g*)
  and the asymmetry penalty t^e = |min(t^g, t^g*) - min(t^g_prev, t^g*)| against the phase before
  it (0 for the first phase of an episode). Eq. 9: r^Q_gait = w^Q_gait t^Q_gait - t^e (t^e is not
  weighted, as printed). Re-entering the same pattern continues its phase.
- The biped gait term "is identical" to eq. 9; eq. 15 applies w^B_gait to the sum, so we use
  r^B_gait = w^B_gait (t^B_gait - t^e + r^ffh), without a second inner weight.
- Foot lift (eq. 10): h_foot is each foot's sphere bottom above the ground under it, the target
  0.03 m (the paper's "0.03cm" read as metres); the term is the mean of the four feet's values.
- Eq. 13: h is the lower of the two front feet, so an indicator is one only when both feet pass.
- Eq. 14: the paper's pitch is Isaac Gym's euler pitch wrapped to [0, 2 pi), where a nose-up
  vertical body reads 3 pi / 2 = 4.71. That value jumps from 0 to 2 pi at level; we use the
  continuous nose-up pitch theta (state.py; +pi/2 = vertical) and lambda = exp(-|theta - (2 pi - 4.71)|
  / sigma), which equals the paper's value for every nose-up pose up to the vertical (Isaac pitch =
  2 pi - theta there); past the vertical Isaac's asin folds back about 4.71 rather than 3 pi / 2, so
  the two differ by at most 0.005 rad of pitch. Nose-down, ours decreases smoothly where the
  wrapped form would jump (0 -> 2 pi at level).
- Velocity v_t (eqs. 11, 16): the base velocity along the heading (state.py), the same frame for
  both skills; the biped's target is -|c_v| as printed (it walks towards its back).
- Base height (eq. 17): base origin above the ground under it.
- Not in the paper, off by default: ``w_biped_velocity`` (eq. 16's omega^v apart from eq. 11's),
  ``biped_velocity_upright_only`` (eq. 16 pays only while eq. 13's top step is reached) and
  ``scale_to_optimum`` (the reward paid is r^G / r*_x, r*_x = :func:`optimal_goal_rewards`).
- Not in the paper, off by default: the smoothness penalties ``w_action_rate`` and
  ``w_joint_acceleration`` (legged_gym's), taken from the env reward, outside r^G; and the gait
  clock's contact schedule ``w_gait_schedule``, added to it under the quadruped command, outside
  r^G too.
"""

from __future__ import annotations

import math

import torch

from dataset_tools.files import InputError
from smsl_train.env.config import BIPED, QUADRUPED, SKILLS, GoalRewardConfig
from smsl_train.env.state import RobotState

TERMS = (
    "quad_gait",
    "quad_gait_asymmetry",
    "quad_foot_lift",
    "quad_velocity",
    "biped_gait",
    "biped_gait_asymmetry",
    "biped_front_feet_height",
    "biped_velocity",
    "biped_base_height",
)
# The *_asymmetry entries are the penalty already inside the gait terms, reported on their own.


class GaitPhaseTracker:
    """Per-environment gait-phase clocks for one skill's set of contact patterns."""

    def __init__(self, num_envs: int, patterns: tuple[tuple[bool, ...], ...], dt: float, device: torch.device):
        self.patterns = torch.tensor(patterns, dtype=torch.bool, device=device)  # (K, 4)
        self.dt = dt
        self.phase = torch.full((num_envs,), -1, dtype=torch.long, device=device)  # -1: none yet
        self.phase_time = torch.zeros(num_envs, device=device)  # s, time held in the current phase
        self.prev_time = torch.full((num_envs,), -1.0, device=device)  # s, previous phase; -1 none

    def reset(self, ids: torch.Tensor) -> None:
        self.phase[ids] = -1
        self.phase_time[ids] = 0.0
        self.prev_time[ids] = -1.0

    def update(self, contact: torch.Tensor, max_duration: float) -> tuple[torch.Tensor, torch.Tensor]:
        """Advance with this step's contacts (N, 4) bool.

        Returns (t_gait, t_e), each (N,) s: the capped duration of the phase that just ended and
        its asymmetry penalty, both zero where no transition between patterns happened.
        """
        match = (contact[:, None, :] == self.patterns[None]).all(-1)  # (N, K)
        current = torch.where(match.any(-1), match.float().argmax(-1), torch.full_like(self.phase, -1))
        entered = (current >= 0) & (current != self.phase)
        transition = entered & (self.phase >= 0)
        ended = self.phase_time.clamp(max=max_duration)
        before = self.prev_time.clamp(max=max_duration)
        asym = torch.where(self.prev_time >= 0, (ended - before).abs(), torch.zeros_like(ended))
        zero = torch.zeros_like(ended)
        t_gait = torch.where(transition, ended, zero)
        t_e = torch.where(transition, asym, zero)
        same = (current >= 0) & (current == self.phase)
        self.prev_time = torch.where(transition, self.phase_time, self.prev_time)
        self.phase_time = torch.where(
            entered, torch.full_like(ended, self.dt), torch.where(same, self.phase_time + self.dt, self.phase_time)
        )
        self.phase = torch.where(entered, current, self.phase)
        return t_gait, t_e


def gait_pay(t_gait: torch.Tensor, ramp: bool, max_duration: float) -> torch.Tensor:
    """What an ended phase of capped duration t_gait (s) earns before its weight: t_gait itself
    (eq. 9), or with ``ramp`` t_gait^2 / t^g* (``GoalRewardConfig.gait_ramp``)."""
    return t_gait * t_gait / max_duration if ramp else t_gait


def foot_lift(foot_height: torch.Tensor, cfg: GoalRewardConfig) -> torch.Tensor:
    """Eq. 10, mean over the feet: w^fh exp(-|h_foot - h*| / sigma^fh). foot_height (N, 4) m."""
    per_foot = torch.exp(-(foot_height - cfg.foot_lift_target).abs() / cfg.sigma_foot_lift)
    return cfg.w_foot_lift * per_foot.mean(-1)


def velocity_tracking(v: torch.Tensor, target: torch.Tensor, weight: float, cfg: GoalRewardConfig) -> torch.Tensor:
    """Eqs. 11 and 16: w^v exp(-|target - v| / sigma^v), m/s."""
    return weight * torch.exp(-(target - v).abs() / cfg.sigma_velocity)


def pitch_factor(pitch: torch.Tensor, cfg: GoalRewardConfig) -> torch.Tensor:
    """Eq. 14 on the continuous nose-up pitch (rad); see the module docstring."""
    target = 2 * math.pi - cfg.pitch_target  # 4.71 in Isaac's wrapped pitch = 1.573 nose-up
    return torch.exp(-(pitch - target).abs() / cfg.sigma_pitch)


def front_feet_height(front_foot_height: torch.Tensor, pitch: torch.Tensor, cfg: GoalRewardConfig) -> torch.Tensor:
    """Eq. 13: thresholded reward on the lower front foot (N, 2) m; the top step is scaled by eq. 14."""
    h = front_foot_height.min(-1).values
    out = torch.zeros_like(h)
    last = len(cfg.front_feet_thresholds) - 1
    for k, (threshold, value) in enumerate(zip(cfg.front_feet_thresholds, cfg.front_feet_values, strict=True)):
        step = value * (h >= threshold).float()
        out = out + (step * pitch_factor(pitch, cfg) if k == last else step)
    return out


def base_height(height: torch.Tensor, cfg: GoalRewardConfig) -> torch.Tensor:
    """Eq. 17: w^B_base exp(-|h - 0.45| / sigma^base), m."""
    return cfg.w_biped_base * torch.exp(-(height - cfg.biped_base_target).abs() / cfg.sigma_biped_base)


def action_rate_penalty(action: torch.Tensor, previous: torch.Tensor, weight: float) -> torch.Tensor:
    """w sum_j (a_t - a_{t-1})^2 (N,), actions (N, J) as the env applied them."""
    return weight * (action - previous).square().sum(-1)


def joint_acceleration_penalty(joint_vel: torch.Tensor, previous: torch.Tensor, dt: float,
                               weight: float) -> torch.Tensor:
    """w sum_j ((qd_t - qd_{t-1}) / dt)^2 (N,), joint velocities (N, J) rad/s one policy step dt apart."""
    return weight * ((joint_vel - previous) / dt).square().sum(-1)


def scheduled_stance(seconds: torch.Tensor, hz: float, cfg: GoalRewardConfig) -> torch.Tensor:
    """(N,) s since the episode start -> (N, 4) how much each foot (FL, FR, HL, HR) should stand,
    in [0, 1], on a clock of ``hz`` strides per second (``GoalRewardConfig.gait_schedule_*``).

    A foot whose stride phase psi (strides, offset by its ``gait_schedule_offsets`` entry) lies in
    [0, duty) should stand. The edges are blurred by a normal CDF of width ``gait_schedule_blend``:
    the stance window [k, k + duty) contributes Phi((psi - k) / b) - Phi((psi - k - duty) / b), and
    the windows of the stride before and after are added so that psi near 0 or 1 is blurred across
    the stride's wrap as well."""
    offsets = torch.tensor(cfg.gait_schedule_offsets, dtype=torch.float64, device=seconds.device)
    psi = torch.remainder(hz * seconds.to(torch.float64)[:, None] + offsets, 1.0)
    b, duty = cfg.gait_schedule_blend, cfg.gait_schedule_duty
    stance = torch.zeros_like(psi)
    for k in (-1.0, 0.0, 1.0):
        stance = stance + torch.special.ndtr((psi - k) / b) - torch.special.ndtr((psi - k - duty) / b)
    return stance.clamp(0.0, 1.0).float()


def gait_schedule_agreement(contact: torch.Tensor, stance: torch.Tensor) -> torch.Tensor:
    """(N,) the feet's mean agreement with the schedule: c p + (1 - c)(1 - p) per foot, contact c
    (N, 4) bool, wanted stance p (N, 4) from :func:`scheduled_stance`. Contacts unrelated to the
    schedule agree 0.5 on average; contacts on it, 1 away from the blurred edges (over a stride
    1 - 4 b / sqrt(2 pi), 0.89 at the default blur b)."""
    c = contact.float()
    return (c * stance + (1.0 - c) * (1.0 - stance)).mean(-1)


def optimal_goal_rewards(cfg: GoalRewardConfig, dt: float) -> torch.Tensor:
    """r*_x per skill (SKILLS order), per policy step, of a robot doing its skill perfectly:

    - gait (eq. 9 / 15): phases held exactly t^g* and equally long (t^e = 0) pay w t^g* once per
      phase of t^g*, i.e. w dt per step on average;
    - quadruped foot lift (eq. 10): the swing feet of the gait pattern at h*, its stance feet on
      the ground (h = 0), mean over the four feet;
    - front-feet height (eq. 13-14): every threshold passed and the pitch at its target: the sum of
      the step values, times w^B_gait (eq. 15);
    - velocity (eqs. 11, 16) and base height (eq. 17): exact tracking, their weights.
    """
    quad_pattern = torch.tensor(cfg.quad_gaits[0], dtype=torch.float32)
    stance_value = math.exp(-cfg.foot_lift_target / cfg.sigma_foot_lift)
    foot_lift = cfg.w_foot_lift * float((quad_pattern * stance_value + (1 - quad_pattern)).mean())
    quad = cfg.w_quad_gait * dt + foot_lift + cfg.w_velocity
    biped = cfg.w_biped_gait * (dt + sum(cfg.front_feet_values)) + cfg.w_biped_velocity + cfg.w_biped_base
    out = torch.zeros(len(SKILLS))
    out[QUADRUPED] = quad
    out[BIPED] = biped
    return out


class GoalRewards:
    """All goal-reward terms for N environments, with the gait clocks they need."""

    def __init__(self, num_envs: int, cfg: GoalRewardConfig, dt: float, device: torch.device):
        if len(cfg.gait_ramp) != len(SKILLS):
            raise InputError(f"gait_ramp needs one entry per skill ({len(SKILLS)})")
        self.cfg = cfg
        # What the agent is paid per unit of r^G, per skill: 1, or 1 / r*_x (scale_to_optimum).
        self.paid_scale = (
            1.0 / optimal_goal_rewards(cfg, dt) if cfg.scale_to_optimum else torch.ones(len(SKILLS))
        ).to(device)
        self.quad_gait = GaitPhaseTracker(num_envs, cfg.quad_gaits, dt, device)
        self.biped_gait = GaitPhaseTracker(num_envs, cfg.biped_gaits, dt, device)

    def reset(self, ids: torch.Tensor) -> None:
        """Episode start or skill switch: the gait clocks start over."""
        self.quad_gait.reset(ids)
        self.biped_gait.reset(ids)

    def compute(
        self, state: RobotState, skill: torch.Tensor, velocity_command: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Every term (N,) for this step; a skill's terms are zero where the other is commanded.

        The dict also holds "quadruped" (r^Q), "biped" (r^B), "goal" (r^G = r^Q + r^B) and
        "goal_paid" (r^G times the skill's ``paid_scale``: what the agent and STA see).
        """
        cfg = self.cfg
        quad = (skill == QUADRUPED).float()
        biped = (skill == BIPED).float()
        tq, teq = self.quad_gait.update(state.foot_contact, cfg.gait_max_duration)
        tb, teb = self.biped_gait.update(state.foot_contact, cfg.gait_max_duration)
        tq = gait_pay(tq, cfg.gait_ramp[QUADRUPED], cfg.gait_max_duration)
        tb = gait_pay(tb, cfg.gait_ramp[BIPED], cfg.gait_max_duration)
        ffh = front_feet_height(state.foot_height[:, :2], state.pitch, cfg)
        upright = (
            (state.foot_height[:, :2].min(-1).values >= cfg.front_feet_thresholds[-1]).float()
            if cfg.biped_velocity_upright_only
            else 1.0
        )
        terms = {
            "quad_gait": quad * (cfg.w_quad_gait * tq - teq),
            "quad_gait_asymmetry": quad * teq,
            "quad_foot_lift": quad * foot_lift(state.foot_height, cfg),
            "quad_velocity": quad * velocity_tracking(state.forward_velocity, velocity_command, cfg.w_velocity, cfg),
            "biped_gait": biped * cfg.w_biped_gait * (tb - teb + ffh),
            "biped_gait_asymmetry": biped * cfg.w_biped_gait * teb,
            "biped_front_feet_height": biped * cfg.w_biped_gait * ffh,
            "biped_velocity": biped * upright * velocity_tracking(
                state.forward_velocity, -velocity_command.abs(), cfg.w_biped_velocity, cfg
            ),
            "biped_base_height": biped * base_height(state.base_height, cfg),
        }
        terms["quadruped"] = terms["quad_gait"] + terms["quad_foot_lift"] + terms["quad_velocity"]
        terms["biped"] = terms["biped_gait"] + terms["biped_velocity"] + terms["biped_base_height"]
        terms["goal"] = terms["quadruped"] + terms["biped"]
        terms["goal_paid"] = terms["goal"] * self.paid_scale[skill]
        return terms
