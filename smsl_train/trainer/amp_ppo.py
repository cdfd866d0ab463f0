"""AMPPPO: rsl-rl's PPO with the AMP discriminator, STA and ACSM (paper sections 3.1, 4.1-4.3).

Selected by ``cfg["algorithm"]["class_name"] = "smsl_train.trainer.amp_ppo:AMPPPO"``; the keys
``amp``, ``sta`` and ``acsm`` of ``cfg["algorithm"]`` (dicts of the trainer config) become its
constructor arguments, the rest goes to PPO. :meth:`attach` connects it to the env and the
expert clips (the runner calls it right after construction).

Per rollout step (``process_env_step``, under ``torch.inference_mode``):
  - the discriminator scores the transition (s, s') of joint positions, with s' the pre-reset
    state the step reached (``extras["next_obs"]``), so terminal transitions are true ones;
    with ``AmpConfig.history`` H > 1, s is the H frames before s' in the episode (a window
    tracker per env; a window not yet full repeats the episode's first frame, is scored but
    kept out of the replay);
  - reward (eq. 3): r = w^I r^I + (env reward = w^G r^G), r^I from eq. 2;
  - (s, s') go into the policy replay ring; s' (or s_t, ``StaConfig.stored_state``) with r^G and
    the episode end into the STA record;
  - r^G per skill into ACSM.
After the rollout (``compute_returns``): PPO's returns, then STA's eqs. 7-8 on the rollout and
ACSM's weight update (both before ``update()``, which clears the storage).
``update()``: PPO's update, then the discriminator's (own AdamW optimiser, eq. 1).

Data-parallel (torchrun, distributed.py): rsl-rl's PPO averages the actor's and critic's
gradients over ranks and its EmpiricalNormalization sums batch moments over ranks (the
observation normalisers and the discriminator's input normaliser); this class broadcasts the
discriminator from rank 0 with the actor and critic, averages the discriminator's gradients,
and ACSM and STA reduce their own sums. Each rank keeps its own replay ring and STA buffer.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.utils.utils import reduce_gradients_in_buckets
from tensordict import TensorDict

from dataset_tools.files import InputError
from smsl_train.cassi.skills import WindowTracker
from smsl_train.env.config import SKILLS
from smsl_train.env.resets import SOURCE_STATE_SAMPLER, ExpertMotion, ResetStates
from smsl_train.env.rewards import optimal_goal_rewards
from smsl_train.trainer.acsm import ACSMSampler
from smsl_train.trainer.config import AcsmConfig, AmpConfig, StaConfig
from smsl_train.trainer.discriminator import Discriminator, lsgan_loss, style_reward
from smsl_train.trainer.expert_data import ExpertTransitions
from smsl_train.trainer.replay import TransitionReplay
from smsl_train.trainer.sta import RolloutStates, STABuffer, select_good_states
from smsl_train.trainer.style_schedule import StyleWeightSchedule


def _cfg(cls, value):
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in value.items()})


class AMPPPO(PPO):
    def __init__(self, actor, critic, storage, amp: dict | None = None, sta: dict | None = None,
                 acsm: dict | None = None, seed: int = 0, update_threads: int | None = None, **ppo_kwargs):
        super().__init__(actor, critic, storage, **ppo_kwargs)
        self.update_threads = update_threads  # torch threads of update() (None: leave as set)
        self.amp_cfg: AmpConfig = _cfg(AmpConfig, amp)
        self.sta_cfg: StaConfig = _cfg(StaConfig, sta)
        self.acsm_cfg: AcsmConfig = _cfg(AcsmConfig, acsm)
        state_dim = storage.observations["amp"].shape[-1]
        a = self.amp_cfg
        self.discriminator = Discriminator(
            state_dim, a.hidden_dims, a.activation, a.normalize_input, num_skills=len(SKILLS) if a.condition_on_skill else 0,
            frames=a.history + 1,
        ).to(self.device)
        self.disc_optimizer = torch.optim.AdamW(
            self.discriminator.parameter_groups(a.weight_decay_trunk, a.weight_decay_head), lr=a.learning_rate
        )
        self.replay = TransitionReplay(a.replay_size, state_dim, self.device, history=a.history)
        self.amp_windows: WindowTracker | None = None  # the policy's last H + 1 frames (history > 1)
        self.generator = torch.Generator().manual_seed(seed)
        self.expert: ExpertTransitions | None = None
        self.env = None
        self.sta_buffer: STABuffer | None = None
        self.rollout_states: RolloutStates | None = None
        self.acsm: ACSMSampler | None = None
        self.style_weight = StyleWeightSchedule(self.amp_cfg)  # omega^I of eq. 3 over the run
        self.iteration_stats: dict[str, float] = {}
        self._rollout_sums = torch.zeros(4)  # style, goal, STA resets, all resets
        self._rollout_start = None
        self.timings: list[dict[str, float]] = []  # per iteration: collection, ppo, discriminator, sta_acsm (s)

    # --- wiring ---
    @staticmethod
    def construct_algorithm(obs: TensorDict, env, cfg: dict, device: str) -> AMPPPO:
        if "amp" not in obs.keys():
            raise ValueError("AMPPPO needs an 'amp' observation group (joint positions) from the env")
        return PPO.construct_algorithm(obs, env, cfg, device)  # resolves class_name back to this class

    def attach(self, env, motions: Sequence[ExpertMotion]) -> None:
        """Connect to the env (STA state sampler, ACSM skill sampler) and the expert clips."""
        self.env = env
        self.expert = ExpertTransitions(motions, env.dt, self.amp_cfg.clip_weights, self.amp_cfg.history)
        if self.amp_cfg.history > 1:
            amp = env.get_observations()["amp"].to(self.device)
            self.amp_windows = WindowTracker(env.num_envs, self.amp_cfg.history + 1, amp.shape[-1], self.device)
            self.amp_windows.restart(amp)
        num_steps = self.storage.num_transitions_per_env
        self.acsm = ACSMSampler(
            optimal_goal_rewards(env.cfg.rewards, env.dt), self.acsm_cfg.weight_floor, self.acsm_cfg.smoothing,
            step_share=self.acsm_cfg.step_share,
        )
        if self.acsm_cfg.enabled:
            env.set_skill_sampler(self.acsm)
        if self.amp_cfg.gait_schedule_raised is not None and not self.style_weight.raised:
            env.set_gait_clock_observed(False)  # until the raise (AmpConfig.gait_schedule_raised)
        if self.sta_cfg.enabled:
            self.sta_buffer = STABuffer(self.sta_cfg.capacity, env.num_actions, self.sta_cfg.match_skill)
            self.rollout_states = RolloutStates(num_steps, env.num_envs, env.num_actions,
                                                stored_state=self.sta_cfg.stored_state)
            if self.sta_cfg.stored_state == "current":
                state = env.robot_state()
                self.rollout_states.begin(ResetStates.from_robot_state(state), state.base_pos)
            env.set_state_sampler(self.sta_buffer)

    # --- rollout ---
    def act(self, obs: TensorDict) -> torch.Tensor:
        if self.storage.step == 0:
            self._rollout_start = time.perf_counter()
        return super().act(obs)

    def process_env_step(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        step = self.storage.step
        s = self.transition.observations["amp"]
        s_next = extras["next_obs"]["amp"].to(self.device)
        skill = extras["skill"].to(self.device)  # the transition's commanded skill (before any switch)
        s, full = self.policy_window(s, s_next)
        d = self.discriminator(s, s_next, skill if self.amp_cfg.condition_on_skill else None)
        r_style = style_reward(d)
        w_style = self.style_weight.weight
        total = self.total_reward(rewards, w_style * r_style, extras)
        if full is None:
            self.replay.insert(s, s_next, skill)
        else:
            self.replay.insert(s[full], s_next[full], skill[full])
        if self.rollout_states is not None:
            self.rollout_states.write(step, extras, dones, self._restarts(dones))
        if self.acsm is not None:
            self.acsm.record(extras["goal"], extras["skill"])
        resets = dones.bool().cpu()
        n_sta = (self.env.reset_source[resets] == SOURCE_STATE_SAMPLER).sum() if self.env is not None else 0
        self._rollout_sums += torch.tensor(
            [float(r_style.mean()), float(extras["goal"].mean()), float(n_sta), float(resets.sum())]
        )
        log = extras.setdefault("log", {})
        log["/reward/style"] = r_style.mean()
        log["/reward/style_weighted"] = w_style * r_style.mean()
        for k, name in enumerate(SKILLS):  # r^I under each commanded skill (NaN-free: 0 when none)
            of_skill = (extras["skill"] == k).float()
            log[f"/reward/style_{name}"] = (r_style * of_skill).sum() / of_skill.sum().clamp_min(1)
        log["/reward/goal"] = extras["goal"].mean()
        log["/reward/goal_weighted"] = rewards.mean()  # the env reward: w^G r^G, times the skill's scale
        log["/reward/total"] = total.mean()
        log["/amp/d_policy_rollout"] = d.mean()
        super().process_env_step(obs, total, dones, extras)
        if self.amp_windows is not None:  # a new episode's window starts at its first frame
            ended = torch.nonzero(dones.bool()).flatten()
            if len(ended):
                self.amp_windows.restart(obs["amp"][ended].to(self.device), ended)

    def _restarts(self, dones: torch.Tensor) -> tuple[torch.Tensor, ResetStates, torch.Tensor] | None:
        """The rows reset by this step and their start states (s_t of their next step), for STA's
        "current" reading; None otherwise (the env's state is read only then)."""
        if self.sta_cfg.stored_state != "current":
            return None
        ids = torch.nonzero(dones.bool()).flatten()
        if not len(ids):
            return None
        state = self.env.robot_state(ids.to(self.env.device))
        return ids, ResetStates.from_robot_state(state), state.base_pos

    def policy_window(self, s: torch.Tensor, s_next: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The discriminator's s for this step: the observation's s itself (history 1, the paper's
        pair; no mask), or the H frames before s' of each episode and the mask of the windows
        that hold H + 1 real frames (only those train the discriminator: the expert's never
        repeat a frame)."""
        if self.amp_windows is None:
            return s, None
        window = self.amp_windows.push(s_next)
        return window[:, : -s_next.shape[-1]], self.amp_windows.full

    def total_reward(self, env_reward: torch.Tensor, style: torch.Tensor, extras: dict) -> torch.Tensor:
        """The PPO reward of a step (eq. 3): the env's w^G r^G plus the weighted style reward. A
        subclass adds its own terms here (the Cassi baseline: skill rewards, clipping)."""
        return env_reward + style

    def compute_returns(self, obs: TensorDict) -> None:
        t0 = time.perf_counter()
        collection = t0 - (self._rollout_start or t0)
        super().compute_returns(obs)
        start = time.perf_counter()
        stats = {"Perf/collection_env_policy_time": collection, "Perf/returns_time": start - t0}
        if self.sta_buffer is not None:
            st = self.storage
            last_values = self.critic(obs).detach()[:, 0]
            next_values = torch.cat((st.values[1:, :, 0], last_values[None]), dim=0)
            r = self.rollout_states
            selected, mu, threshold = select_good_states(
                r.goal, next_values, r.valid, self.sta_cfg.w_sta, self.gamma, self.sta_cfg.k,
                groups=r.skill if self.sta_cfg.threshold_per_skill else None, num_groups=len(SKILLS),
            )
            added = self.sta_buffer.add_selected(
                r, selected, mu, self.sta_cfg.max_insert_per_iteration, self.generator
            )
            valid = r.valid.float()
            stats.update({
                "STA/mean_mu": float((mu * valid).sum() / valid.sum().clamp_min(1)),
                "STA/mean_threshold": float(threshold.mean()),
                "STA/selected": float(selected.sum()),
                "STA/added": float(added),
                "STA/buffer_size": float(len(self.sta_buffer)),
            })
            stored = self.sta_buffer.skill[: len(self.sta_buffer)]
            for k, name in enumerate(SKILLS):  # which skill's states the resets start from
                stats[f"STA/share_{name}"] = float((stored == k).float().mean()) if len(stored) else 0.0
        sums = self._rollout_sums
        steps = self.storage.num_transitions_per_env
        stats["STA/reset_share"] = float(sums[2] / sums[3].clamp_min(1))
        stats["Reward/style_mean"] = float(sums[0] / steps)
        stats["Reward/goal_mean"] = float(sums[1] / steps)
        self._rollout_sums.zero_()
        if self.acsm is not None:
            self.acsm.update()
            for k, name in enumerate(SKILLS):
                if self.acsm_cfg.enabled:  # off: the scores are still logged, sampling is uniform
                    stats[f"ACSM/weight_{name}"] = float(self.acsm.weights[k])
                    stats[f"ACSM/probability_{name}"] = float(self.acsm.probs[k])
                    stats[f"ACSM/half_length_{name}"] = float(self.acsm.half_length[k])
                stats[f"ACSM/score_{name}"] = float(self.acsm.score[k])
                stats[f"ACSM/mean_goal_{name}"] = float(self.acsm.mean_goal[k])
            stats["AMP/w_style"] = self.style_weight.update(self.acsm.score)
            self._apply_raised_env_settings()
        stats["Perf/sta_acsm_time"] = time.perf_counter() - start
        self.iteration_stats = stats

    def _apply_raised_env_settings(self) -> None:
        """From the style raise on, the env's skill command switches at ``amp.switches_raised``,
        its smoothness penalties take ``amp.smoothness_raised``, its gait ramp
        ``amp.gait_ramp_raised``, its second quadruped velocity term
        ``amp.quad_velocity_extra_raised``, and its contact schedule ``amp.gait_schedule_raised``
        with the clock observed (every rank agrees: the raise follows the all-reduced ACSM scores)."""
        if not self.style_weight.raised or self.env is None:
            return
        cfg = self.amp_cfg
        if cfg.switches_raised is not None:
            self.env.set_command_switches(*cfg.switches_raised)
        rewards = {}
        if cfg.smoothness_raised is not None:
            rewards.update(w_action_rate=cfg.smoothness_raised[0], w_joint_acceleration=cfg.smoothness_raised[1])
        if cfg.gait_ramp_raised is not None:
            rewards["gait_ramp"] = tuple(cfg.gait_ramp_raised)
        if cfg.quad_velocity_extra_raised is not None:
            rewards["w_quad_velocity_extra"] = cfg.quad_velocity_extra_raised
        if cfg.gait_schedule_raised is not None:
            rewards["w_gait_schedule"] = cfg.gait_schedule_raised
            self.env.set_gait_clock_observed(True)
        if rewards:
            self.env.set_reward_options(**rewards)

    # --- learning ---
    def update(self) -> dict[str, float]:
        policy_states = self.storage.observations["amp"].flatten(0, 1)
        rollout_threads = torch.get_num_threads()
        if self.update_threads:
            torch.set_num_threads(self.update_threads)
        try:
            start = time.perf_counter()
            losses = super().update()
            mid = time.perf_counter()
            losses.update(self.update_discriminator(policy_states))
            end = time.perf_counter()
        finally:
            torch.set_num_threads(rollout_threads)
        stats = self.iteration_stats
        stats["Perf/ppo_update_time"] = mid - start
        stats["Perf/discriminator_update_time"] = end - mid
        self.timings.append({
            "collection": stats["Perf/collection_env_policy_time"], "ppo": mid - start,
            "discriminator": end - mid, "sta_acsm": stats["Perf/sta_acsm_time"], "returns": stats["Perf/returns_time"],
        })
        return losses

    def update_discriminator(self, policy_states: torch.Tensor | None = None) -> dict[str, float]:
        """Eq. 1 over num_epochs x num_mini_batches batches of replayed policy and expert transitions."""
        if self.expert is None:
            raise RuntimeError("AMPPPO.attach(env, motions) was not called")
        a = self.amp_cfg
        disc = self.discriminator
        n = a.mini_batch_size
        if policy_states is not None:
            disc.update_normalization(policy_states)
            e_s, _ = self.expert.sample(len(policy_states), self.generator)
            # one frame per expert sample (a window's first), as many as the policy's frames
            disc.update_normalization(e_s[:, : disc.state_dim].to(self.device))
        sums = torch.zeros(7)
        steps = a.num_epochs * a.num_mini_batches
        conditioned = a.condition_on_skill
        for _ in range(steps):
            p_s, p_next, p_skill = self.replay.sample_labeled(n, self.generator)
            e_s, e_next, e_skill = self.expert.sample_labeled(n, self.generator)
            x_e = disc.normalize(e_s.to(self.device), e_next.to(self.device),
                                 e_skill.to(self.device) if conditioned else None)
            d_e, gp = disc.output_and_penalty(x_e)
            d_p = disc(p_s, p_next, p_skill if conditioned else None)
            l_e, l_p = lsgan_loss(d_e, d_p)
            loss = l_e + l_p + a.w_gradient_penalty * gp
            if a.logit_regularization > 0:
                loss = loss + a.logit_regularization * disc.logit_regularization()
            self.disc_optimizer.zero_grad()
            loss.backward()
            if self.is_multi_gpu:  # the mean gradient of all ranks' batches: every rank takes the same step
                reduce_gradients_in_buckets(disc.parameters(), self.gpu_world_size, self.grad_reduce_bucket_mb)
            self.disc_optimizer.step()
            with torch.no_grad():
                sums += torch.tensor([
                    loss.item(), l_e.item(), l_p.item(), gp.item(), d_e.mean().item(), d_p.mean().item(),
                    0.5 * ((d_e > 0).float().mean() + (d_p < 0).float().mean()).item(),
                ])
        m = (sums / steps).tolist()
        self.iteration_stats.update({
            "AMP/d_expert": m[4], "AMP/d_policy": m[5], "AMP/accuracy": m[6],
            "AMP/lsgan_expert": m[1], "AMP/lsgan_policy": m[2], "AMP/gradient_penalty": m[3],
        })
        return {"discriminator": m[0], "grad_penalty": m[3]}

    def broadcast_parameters(self) -> None:
        """Rank 0's actor, critic and discriminator (parameters and normaliser buffers) to every rank."""
        super().broadcast_parameters()
        for tensor in self.discriminator.state_dict().values():
            torch.distributed.broadcast(tensor, src=0)

    def train_mode(self) -> None:
        super().train_mode()
        self.discriminator.train()

    def eval_mode(self) -> None:
        super().eval_mode()
        self.discriminator.eval()

    # --- checkpoints ---
    def save(self) -> dict:
        out = super().save()
        out["discriminator_state_dict"] = self.discriminator.state_dict()
        out["discriminator_optimizer_state_dict"] = self.disc_optimizer.state_dict()
        out["replay"] = self.replay.state_dict()
        out["generator_state"] = self.generator.get_state()
        if self.sta_buffer is not None:
            out["sta_buffer"] = self.sta_buffer.state_dict()
        if self.acsm is not None:
            out["acsm"] = self.acsm.state_dict()
        out["style_weight"] = self.style_weight.state_dict()
        return out

    def _check_discriminator_shapes(self, saved: dict) -> None:
        """A checkpoint whose discriminator has other layer shapes (a changed amp.history,
        amp.condition_on_skill or amp.hidden_dims) is the user's input, not a bug: say which."""
        own = self.discriminator.state_dict()
        for name, tensor in saved.items():
            if name in own and own[name].shape != tensor.shape:
                raise InputError(f"the checkpoint's discriminator has {name} of shape {tuple(tensor.shape)}, this "
                                 f"config's {tuple(own[name].shape)}: amp.history, amp.condition_on_skill or "
                                 "amp.hidden_dims differ from the run's")

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        iteration = super().load(loaded_dict, load_cfg, strict)
        want = load_cfg or {"discriminator": True, "replay": True, "sta": True, "acsm": True}
        if want.get("discriminator") and "discriminator_state_dict" in loaded_dict:
            self._check_discriminator_shapes(loaded_dict["discriminator_state_dict"])
            self.discriminator.load_state_dict(loaded_dict["discriminator_state_dict"], strict=strict)
            self.disc_optimizer.load_state_dict(loaded_dict["discriminator_optimizer_state_dict"])
        if want.get("replay") and "replay" in loaded_dict:
            self.replay.load_state_dict(loaded_dict["replay"])
            if self.gpu_global_rank == 0:  # the checkpoint holds rank 0's; other ranks keep their seed's
                self.generator.set_state(loaded_dict["generator_state"])
        if want.get("sta") and self.sta_buffer is not None and "sta_buffer" in loaded_dict:
            self.sta_buffer.load_state_dict(loaded_dict["sta_buffer"])
        if want.get("acsm") and self.acsm is not None and "acsm" in loaded_dict:
            self.acsm.load_state_dict(loaded_dict["acsm"])
        if want.get("acsm") and "style_weight" in loaded_dict:  # raised with the ACSM scores
            self.style_weight.load_state_dict(loaded_dict["style_weight"])
            self._apply_raised_env_settings()
        return iteration
