"""SkillEnv: the Solo8 multi-skill environment behind rsl-rl's ``VecEnv``.

One ``step(actions)``: PD targets = default pose + action_scale x action -> physics (all substeps,
C threads) -> state -> goal rewards -> terminations -> pre-reset observations -> skill switch
at the switch step -> subset resets -> observations. No per-environment Python loop.

``extras`` of every step:
  "time_outs"  (N,) bool   done because of a time limit, not a fall (PPO bootstraps these)
  "next_obs"   TensorDict  observations of the state the step reached, BEFORE any reset or
                           switch: for rows with done set it is the terminal state, the true s'
                           of the transition (the returned obs holds the next episode's start)
  "goal"       (N,)        r^G of the step (unweighted), for ACSM; "skill" (N,) long: its skill
  "goal_paid"  (N,)        r^G as paid (times the skill's scale, GoalRewardConfig.scale_to_optimum), for STA
  "state"      ResetStates the pre-reset state s' of every row (what STA keeps), with
  "base_pos"   (N, 3) m    its base position and "velocity_command" (N,) m/s the step's c_v
  "forward_velocity" (N,) m/s  its base velocity along the heading (v_t of eqs. 11 and 16; evaluation)
  "foot_contact" (N, 4) bool, "foot_height" (N, 4) m, "pitch" (N,) rad: the pre-reset feet and
                           nose-up pitch the goal rewards saw (the evaluation's gait statistics)
  "graced_contact" (N,) bool  a watched link touched in the contact grace (TerminationConfig);
                           the reward is w_goal r^G as paid minus contact_grace_penalty for these
  "log"        dict        "/goal/<term>" mean of each term over the environments commanded the
                           term's skill, "/termination/<cause>" fraction of environments per step,
                           "/penalty/<name>" mean of each enabled smoothness penalty (GoalRewardConfig),
                           "/gait_schedule/agreement" the quadruped rows' mean agreement with the
                           gait clock's contact schedule and "/reward/gait_schedule" its mean
                           pay over all rows, when w_gait_schedule > 0; "/reward/quad_velocity_extra"
                           the mean pay of the second quadruped velocity term, when
                           w_quad_velocity_extra > 0
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from contextlib import contextmanager

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

import robots
from smsl_train.env.backend import PhysicsBackend
from smsl_train.env.backends import make_backend
from smsl_train.env.commands import CommandManager, SkillSampler, UniformSkillSampler, is_switch
from smsl_train.env.config import BIPED, QUADRUPED, SKILLS, EnvConfig
from smsl_train.env.observations import compute_observations, gait_clock
from smsl_train.env.resets import ExpertMotion, ExpertResetSource, ResetManager, ResetStates, StateSampler
from smsl_train.env.rewards import (
    TERMS,
    GoalRewards,
    action_rate_penalty,
    gait_schedule_agreement,
    joint_acceleration_penalty,
    optimal_goal_rewards,
    scheduled_stance,
    velocity_tracking,
)
from smsl_train.env.state import RobotState
from smsl_train.env.terminations import TerminationRule


@contextmanager
def single_torch_thread():
    """Run the env's torch code on one thread. Its tensors are small (N x ~50), and torch's
    OpenMP workers keep spinning after each parallel op, taking the cores from MuJoCo's threads:
    measured on 2 cores, 1,024 envs, 0.35 of the raw-physics rate with 2 torch threads against
    0.93 with 1."""
    previous = torch.get_num_threads()
    if previous == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


class SkillEnv(VecEnv):
    """N Solo8 environments with skill and velocity commands (see the module docstring)."""

    def __init__(
        self,
        cfg: EnvConfig | None = None,
        expert: ExpertResetSource | Sequence[ExpertMotion] | None = None,
        skill_sampler: SkillSampler | None = None,
        state_sampler: StateSampler | None = None,
        backend: PhysicsBackend | None = None,
    ):
        self.cfg = cfg = cfg or EnvConfig()
        self.robot = robots.load(cfg.robot)
        self.backend = backend or make_backend(self.robot, cfg)
        self.device = self.backend.device
        self.num_envs = cfg.num_envs
        self.num_actions = self.robot.num_joints
        self.max_episode_length = cfg.commands.episode_steps
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self.dt = self.robot.control.policy_dt
        self.generator = torch.Generator().manual_seed(cfg.seed)
        if expert is not None and not isinstance(expert, ExpertResetSource):
            expert = ExpertResetSource(list(expert), self.robot)
        self.commands = CommandManager(self.num_envs, cfg.commands, skill_sampler or UniformSkillSampler(), self.device)
        self.resets = ResetManager(cfg.resets, self.robot, expert, state_sampler)
        self.goal_rewards = GoalRewards(self.num_envs, cfg.rewards, self.dt, self.device)
        self.terminations = TerminationRule(
            cfg.terminations, self.backend.link_contact_groups, len(SKILLS), self.device, self.num_envs, BIPED,
            self.dt,
        )
        self.default_pose = torch.as_tensor(self.robot.default_pose, dtype=torch.float32, device=self.device)
        self.action_scale = self.robot.control.action_scale
        self.last_action = torch.zeros(self.num_envs, self.num_actions, device=self.device)
        # joint velocities the last step ended with (a reset's own): the joint-acceleration penalty's qd_{t-1}
        self.last_joint_vel = torch.zeros(self.num_envs, self.num_actions, device=self.device)
        self.smoothness_paid = self._smoothness_paid(cfg.rewards)
        dr = cfg.randomization
        self.push_steps = None if dr.push_interval is None else max(1, round(dr.push_interval / self.dt))
        self.reset_source = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)  # resets.SOURCE_* of each episode
        # the episode step each row's gait clock counts from: 0, or the step its skill command
        # last changed (EnvConfig.gait_clock_restarts_at_switch)
        self.clock_origin = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self.gait_clock_observed = True  # False: the clock's columns hold a random phase (set_gait_clock_observed)
        self.obs = self.reset()

    # --- hooks for the trainer ---
    def set_skill_sampler(self, sampler: SkillSampler) -> None:
        self.commands.sampler = sampler

    def set_state_sampler(self, sampler: StateSampler | None) -> None:
        self.resets.state_sampler = sampler

    def set_command_switches(self, switch_step: int, switch_interval: int) -> None:
        """From the next step on, the skill command switches at ``switch_step`` and every
        ``switch_interval`` steps after it (CommandConfig; 0: once)."""
        commands = dataclasses.replace(self.cfg.commands, switch_step=switch_step, switch_interval=switch_interval)
        self.cfg = dataclasses.replace(self.cfg, commands=commands)
        self.commands.cfg = commands

    def set_gait_clock_observed(self, observed: bool) -> None:
        """Whether the policy's gait clock columns (EnvConfig.gait_clock_hz > 0) show the clock, or
        [sin, cos] of a phase drawn uniformly at each step: no information, but the same spread, so
        that the observation normaliser's running statistics fit the clock once it shows (constant
        columns would leave their variance at 0 and scale the clock ~100x then). From the next
        observation on (the current one is redrawn); the contact schedule reads the clock either way."""
        if observed == self.gait_clock_observed:
            return
        self.gait_clock_observed = observed
        self.obs = self._observe()

    def set_reward_options(self, **changes) -> None:
        """From the next step on, the goal reward's config has these fields changed
        (GoalRewardConfig: e.g. the smoothness weights or ``gait_ramp``). Fields that set the
        optimum r*_x (and with it the paid scale, ACSM's scores) must not change mid-run: a change
        that moves it is refused."""
        rewards = dataclasses.replace(self.cfg.rewards, **changes)
        if not torch.equal(optimal_goal_rewards(rewards, self.dt), optimal_goal_rewards(self.cfg.rewards, self.dt)):
            raise ValueError(f"set_reward_options: {sorted(changes)} would move the optimum r*_x, fixed in a run")
        self.cfg = dataclasses.replace(self.cfg, rewards=rewards)
        self.goal_rewards.cfg = rewards
        self.smoothness_paid = self._smoothness_paid(rewards)

    def _smoothness_paid(self, rewards) -> torch.Tensor:
        """Per skill index: whether its steps pay the smoothness penalties (``smoothness_skills``)."""
        return torch.tensor([s in rewards.smoothness_skills for s in SKILLS], device=self.device)

    def set_commands(self, skill: torch.Tensor | int, velocity: torch.Tensor | float) -> TensorDict:
        """Command every environment (skill index, c_v m/s) from now on and return the
        observations with the new command (evaluation and ``play``; training draws commands itself)."""
        with single_torch_thread():
            skill = torch.as_tensor(skill, dtype=torch.long, device=self.device).expand(self.num_envs)
            if self.cfg.gait_clock_restarts_at_switch:
                changed = skill != self.commands.skill
                self.clock_origin[changed] = self.episode_length_buf[changed]
            self.commands.skill[:] = skill
            self.commands.velocity[:] = torch.as_tensor(velocity, dtype=torch.float32)
            self.obs = self._observe()
        return self.obs

    def robot_state(self, rows: torch.Tensor | None = None) -> RobotState:
        """The current state of every environment, or of ``rows`` only (after this step's resets)."""
        return RobotState.from_backend(self.backend, self.cfg.rewards.contact_force_threshold, rows)

    # --- VecEnv ---
    def get_observations(self) -> TensorDict:
        return self.obs

    def reset(self) -> TensorDict:
        """Start a new episode in every environment."""
        with single_torch_thread():
            ids = torch.arange(self.num_envs, device=self.device)
            self._reset(ids)
            self.obs = self._observe()
        return self.obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        with single_torch_thread():
            return self._step(actions)

    def _step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        clip = self.cfg.action_clip
        actions = torch.nan_to_num(actions.to(self.device, torch.float32), nan=0.0).clamp(-clip, clip)
        previous_action = self.last_action
        self.last_action = actions
        self.backend.set_targets(self.default_pose + self.action_scale * actions)
        if self.push_steps is not None:
            self._push()
        failed = self.backend.step()
        self.episode_length_buf += 1

        state = RobotState.from_backend(self.backend, self.cfg.rewards.contact_force_threshold)
        clock_s = self._clock_seconds()  # the step's, before a switch or a reset restarts it
        skill = self.commands.skill.clone()
        velocity_command = self.commands.velocity.clone()
        terms = self.goal_rewards.compute(state, skill, self.commands.velocity)
        ends = self.terminations.evaluate(
            state, skill, failed, self.episode_length_buf, self.max_episode_length, self.backend.terrain_half_size()
        )
        dones = ends.done
        next_obs = self._observe(state)
        penalties = self._smoothness_penalties(actions, previous_action, state.joint_vel, skill)

        switch = is_switch(self.cfg.commands, self.episode_length_buf) & ~dones
        switch_ids = torch.nonzero(switch).flatten()
        if len(switch_ids):
            self.commands.resample(switch_ids, self.generator, at_switch=True)
            if self.cfg.gait_clock_restarts_at_switch:
                # only where the skill changed: a deployed robot sees commands, not the env's switch steps
                new_skill = switch_ids[self.commands.skill[switch_ids] != skill[switch_ids]]
                self.clock_origin[new_skill] = self.episode_length_buf[new_skill]
            self.goal_rewards.reset(switch_ids)
            self.terminations.reset(switch_ids)
        reset_ids = torch.nonzero(dones).flatten()
        if len(reset_ids):
            self._reset(reset_ids)
        changed = torch.nonzero(switch | dones).flatten()
        if len(changed):
            obs = next_obs.clone()
            obs[changed] = self._observe(rows=changed)
        else:
            obs = next_obs
        self.obs = obs
        extras = {
            "time_outs": ends.time_out,
            "termination_cause": ends.cause(),
            "next_obs": next_obs,
            "goal": terms["goal"],
            "goal_paid": terms["goal_paid"],
            "skill": skill,
            "state": ResetStates.from_robot_state(state),
            "base_pos": state.base_pos.clone(),
            "velocity_command": velocity_command,
            "forward_velocity": state.forward_velocity.clone(),
            "foot_contact": state.foot_contact.clone(),
            "foot_height": state.foot_height.clone(),
            "pitch": state.pitch.clone(),
            "graced_contact": ends.graced_contact,
            "log": self._log(terms, skill, ends),
        }
        reward = self.cfg.rewards.w_goal * terms["goal_paid"]
        if self.cfg.terminations.contact_grace_penalty:
            reward = reward - self.cfg.terminations.contact_grace_penalty * ends.graced_contact.float()
        for name, penalty in penalties.items():
            reward = reward - penalty
            extras["log"][f"/penalty/{name}"] = penalty.mean()
        if self.cfg.rewards.w_gait_schedule > 0:
            reward = reward + self._gait_schedule_pay(state, skill, clock_s, velocity_command, extras["log"])
        if self.cfg.rewards.w_quad_velocity_extra > 0:
            pay = (velocity_tracking(state.forward_velocity, velocity_command, self.cfg.rewards.w_quad_velocity_extra,
                                     self.cfg.rewards) * (skill == QUADRUPED).float())
            extras["log"]["/reward/quad_velocity_extra"] = pay.mean()
            reward = reward + pay
        return obs, reward, dones, extras

    def _gait_schedule_pay(self, state: RobotState, skill: torch.Tensor, clock_s: torch.Tensor,
                           velocity_command: torch.Tensor, log: dict) -> torch.Tensor:
        """w_gait_schedule x the feet's agreement with the gait clock's schedule at the clock
        time ``clock_s`` the step ended on (the step's own, where a switch or reset then restarts
        the clock), on the rows under the quadruped command; zero on the others
        (GoalRewardConfig.w_gait_schedule). With ``gait_schedule_tracks_velocity`` also times
        eq. 11's kernel of the step's c_v."""
        r = self.cfg.rewards
        stance = scheduled_stance(clock_s, self.cfg.gait_clock_hz, r)
        agreement = gait_schedule_agreement(state.foot_contact, stance)
        quad = (skill == QUADRUPED).float()
        pay = r.w_gait_schedule * agreement * quad
        if r.gait_schedule_tracks_velocity:
            pay = pay * velocity_tracking(state.forward_velocity, velocity_command, 1.0, r)
        log["/gait_schedule/agreement"] = (agreement * quad).sum() / quad.sum().clamp_min(1)
        log["/reward/gait_schedule"] = pay.mean()
        return pay

    def _smoothness_penalties(self, actions: torch.Tensor, previous_action: torch.Tensor,
                              joint_vel: torch.Tensor, skill: torch.Tensor) -> dict[str, torch.Tensor]:
        """The enabled smoothness penalties (N,) of this step (GoalRewardConfig.w_action_rate,
        w_joint_acceleration), zero where the step's skill is not in ``smoothness_skills``, and
        this step's joint velocities kept for the next (before resets, which put their own start
        velocities there)."""
        r = self.cfg.rewards
        out = {}
        if r.w_action_rate:
            out["action_rate"] = action_rate_penalty(actions, previous_action, r.w_action_rate)
        if r.w_joint_acceleration:
            out["joint_acceleration"] = joint_acceleration_penalty(joint_vel, self.last_joint_vel, self.dt,
                                                                   r.w_joint_acceleration)
        if out and not self.smoothness_paid.all():
            paid = self.smoothness_paid[skill]
            out = {k: v * paid for k, v in out.items()}
        self.last_joint_vel = joint_vel.clone()
        return out

    # --- internals ---
    def _clock_seconds(self) -> torch.Tensor:
        """(N,) s on the gait clock (EnvConfig.gait_clock_hz): the time since each episode
        started, or since its last skill switch (EnvConfig.gait_clock_restarts_at_switch). The
        observation's clock and the contact schedule's both read it."""
        return (self.episode_length_buf - self.clock_origin) * self.dt

    def _observe(self, state: RobotState | None = None, rows: torch.Tensor | None = None) -> TensorDict:
        """Observations of ``state`` (default: the current state), or of the current state of
        ``rows`` only (after a step's resets and switches: the other rows keep the step's); a
        given ``state`` must hold those rows."""
        if state is None:
            state = self.robot_state(rows)
        pick = slice(None) if rows is None else rows
        hz = self.cfg.gait_clock_hz
        clock = gait_clock(self._clock_seconds()[pick], hz) if hz > 0 else None
        if clock is not None and not self.gait_clock_observed:
            phase = 2.0 * torch.pi * torch.rand(clock.shape[0], generator=self.generator)
            clock = torch.stack((torch.sin(phase), torch.cos(phase)), dim=-1).to(clock.device)
        return compute_observations(
            state,
            self.last_action[pick],
            self.commands.as_observation()[pick],
            self.default_pose,
            self.cfg.obs_scales,
            self.cfg.noise,
            self.generator,
            self.cfg.policy_base_ang_vel,
            clock,
        )

    def _reset(self, ids: torch.Tensor) -> None:
        self.commands.resample(ids, self.generator, at_switch=False)
        self._randomize(ids)
        states, source = self.resets.draw(self.commands.skill[ids], self.generator)
        self.resets.apply(self.backend, ids, states, self.generator, self.backend.terrain_half_size())
        self.reset_source[ids] = source.to(self.device)
        self.episode_length_buf[ids] = 0
        self.clock_origin[ids] = 0
        self.last_action[ids] = 0.0
        self.last_joint_vel[ids] = self.backend.qvel[ids, 6:].to(self.last_joint_vel.dtype)
        self.goal_rewards.reset(ids)
        self.terminations.reset(ids)

    def _uniform(self, n: int, bounds: tuple[float, float]) -> torch.Tensor:
        lo, hi = bounds
        return lo + (hi - lo) * torch.rand(n, generator=self.generator)

    def _randomize(self, ids: torch.Tensor) -> None:
        dr = self.cfg.randomization
        if not dr.enabled:
            return
        n = len(ids)
        if dr.friction_range is not None:
            self.backend.set_ground_friction(ids, self._uniform(n, dr.friction_range))
        if dr.added_base_mass_range is not None:
            self.backend.set_added_base_mass(ids, self._uniform(n, dr.added_base_mass_range))
        if dr.kp_scale_range is not None or dr.kd_scale_range is not None:
            self.backend.set_pd_scale(
                ids,
                self._uniform(n, dr.kp_scale_range or (1.0, 1.0)),
                self._uniform(n, dr.kd_scale_range or (1.0, 1.0)),
            )

    def _push(self) -> None:
        due = torch.nonzero((self.episode_length_buf % self.push_steps == 0) & (self.episode_length_buf > 0)).flatten()
        if len(due):
            v = self.cfg.randomization.push_max_velocity
            dv = torch.zeros(len(due), 3, device=self.device)
            dv[:, :2] = ((2 * torch.rand(len(due), 2, generator=self.generator) - 1) * v).to(self.device)
            self.backend.add_base_velocity(due, dv)

    def _log(self, terms: dict[str, torch.Tensor], skill: torch.Tensor, ends) -> dict[str, torch.Tensor]:
        quad = (skill == QUADRUPED).float()
        biped = (skill == BIPED).float()
        n_quad, n_biped = quad.sum().clamp_min(1), biped.sum().clamp_min(1)
        log = {}
        for name in (*TERMS, "quadruped", "biped"):
            if name.startswith("quad"):
                log[f"/goal/{name}"] = (terms[name] * quad).sum() / n_quad
            else:
                log[f"/goal/{name}"] = (terms[name] * biped).sum() / n_biped
        for cause in ("contact", "front_feet_down", "orientation", "invalid", "time_limit", "terrain_edge",
                      "graced_contact"):
            log[f"/termination/{cause}"] = getattr(ends, cause).float().mean()
        log["/command/biped_fraction"] = biped.mean()
        return log
