"""Self-trajectory augmentation (paper section 4.3): keep good visited states, start episodes there.

Eq. 7: mu_{t+1}^n = r^G_{t,n} + w_STA gamma V_n(s_{t+1})
Eq. 8: threshold_{t+1} = k mean_n mu_{t+1}^n
A state s_{t+1} enters B_STA when mu_{t+1} > threshold_{t+1}. Decisions:
- Not in the paper (off, ``StaConfig.threshold_per_skill``): the mean of eq. 8 runs over the
  environments commanded the same skill, so each skill's best states enter whatever the two
  skills' reward scales.
- The mean runs over the environments whose transition t -> t+1 did not end the episode; a
  transition that ended it (fall or time-out) never adds its state: a fallen robot is no start
  state, and V(s_{t+1}) of the pre-reset state is not in the rollout (its V is the reset state's).
- V(s_{t+1}) is the critic's value of the next rollout step (the last step uses V of the
  observation after the rollout), the values PPO's advantage estimate uses.
- The stored state is the full simulator state of s_{t+1}: base position and quaternion, joint
  positions and velocities, base linear (world) and angular (base frame) velocity, the skill and c_v.
  ``StaConfig.stored_state = "current"`` stores s_t instead, the state the step started from (the
  previous step's end, or its reset's start state), the paper's text ("the quality of the state
  s_t"); both readings are in docs/decisions.md.
  A reset writes all but the base position (the env places the lowest foot on the ground and
  draws the position and yaw itself).
- Eviction: first in, first out; each iteration adds at most ``max_insert`` of its selected
  states (a uniform random subset), so one iteration cannot replace the whole buffer.
- Data-parallel training (distributed.py): eq. 8's mean runs over all ranks' environments (the
  sums and counts of each step are summed over ranks); each rank keeps its own B_STA of its own
  environments' states and draws its resets from it.
"""

from __future__ import annotations

import torch

from dataset_tools.files import InputError
from smsl_train.env.resets import ResetStates
from smsl_train.trainer.distributed import all_reduce_sum

FIELDS = ("base_pos", "base_quat", "joint_pos", "joint_vel", "base_lin_vel", "base_ang_vel")


def select_good_states(
    goal: torch.Tensor, next_values: torch.Tensor, valid: torch.Tensor, w_sta: float, gamma: float, k: float,
    groups: torch.Tensor | None = None, num_groups: int | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Eqs. 7-8 over a rollout. goal, next_values, valid: (T, N) (valid: the transition did not end
    the episode). Returns (selected (T, N) bool, mu (T, N), threshold (T,)). With ``groups`` (T, N)
    long (the commanded skill, StaConfig.threshold_per_skill) eq. 8's mean runs over the
    environments of the same group at each step, and the threshold is returned per element (T, N);
    ``num_groups`` (default: the largest group + 1) must be the same on every rank.
    In a distributed run the mean is over all ranks' environments."""
    mu = goal + w_sta * gamma * next_values
    if groups is None:
        validf = valid.float()
        sums = all_reduce_sum(torch.stack(((mu * validf).sum(-1), validf.sum(-1))))
        threshold = k * sums[0] / sums[1].clamp_min(1.0)
        return valid & (mu > threshold[:, None]), mu, threshold
    n = int(groups.max()) + 1 if num_groups is None else num_groups
    members = [groups == g for g in range(n)]
    inside = [(valid & member).float() for member in members]
    sums = all_reduce_sum(torch.stack([torch.stack(((mu * i).sum(-1), i.sum(-1))) for i in inside]))  # (G, 2, T)
    threshold = torch.zeros_like(mu)
    for member, (total, count) in zip(members, sums, strict=True):
        mean = total / count.clamp_min(1.0)
        threshold = torch.where(member, k * mean[:, None], threshold)
    return valid & (mu > threshold), mu, threshold


STORED_STATES = ("next", "current")  # StaConfig.stored_state: s_{t+1} or s_t


def _state_fields(state: ResetStates, base_pos: torch.Tensor) -> dict[str, torch.Tensor]:
    return {"base_pos": base_pos, "base_quat": state.base_quat, "joint_pos": state.joint_pos,
            "joint_vel": state.joint_vel, "base_lin_vel": state.base_lin_vel, "base_ang_vel": state.base_ang_vel}


class RolloutStates:
    """Per-step storage of one rollout's candidate states (s_{t+1}, or s_t with ``stored_state``
    "current"), r^G_t and episode ends, (T, N, ...). Allocated outside inference mode, filled in
    place during the rollout."""

    def __init__(self, num_steps: int, num_envs: int, num_joints: int, device: str | torch.device = "cpu",
                 stored_state: str = "next"):
        if stored_state not in STORED_STATES:
            raise InputError(f"STA stored_state must be one of {', '.join(STORED_STATES)}, is {stored_state!r}")
        t, n, j = num_steps, num_envs, num_joints
        dims = {"base_pos": 3, "base_quat": 4, "joint_pos": j, "joint_vel": j, "base_lin_vel": 3, "base_ang_vel": 3}
        self.stored_state = stored_state
        self.data = {name: torch.zeros(t, n, d, device=device) for name, d in dims.items()}
        # "current": the state each environment's next step starts from (s_t), kept across rollouts
        self.start = {name: torch.zeros(n, d, device=device) for name, d in dims.items()}
        self.skill = torch.zeros(t, n, dtype=torch.long, device=device)
        self.velocity_command = torch.zeros(t, n, device=device)
        self.goal = torch.zeros(t, n, device=device)
        self.valid = torch.zeros(t, n, dtype=torch.bool, device=device)

    def begin(self, state: ResetStates, base_pos: torch.Tensor) -> None:
        """The states the next step starts from (the env's current states; "current" only)."""
        for name, value in _state_fields(state, base_pos).items():
            self.start[name][:] = value

    def write(self, step: int, extras: dict, dones: torch.Tensor,
              restarts: tuple[torch.Tensor, ResetStates, torch.Tensor] | None = None) -> None:
        """One step's record. ``restarts`` ("current" only): the rows that reset after the step,
        their start states and base positions, which their next step starts from."""
        reached = _state_fields(extras["state"], extras["base_pos"])
        if self.stored_state == "next":
            for name, value in reached.items():
                self.data[name][step] = value
        else:
            for name, value in reached.items():
                self.data[name][step] = self.start[name]
                self.start[name][:] = value
            if restarts is not None:
                ids, state, base_pos = restarts
                for name, value in _state_fields(state, base_pos).items():
                    self.start[name][ids.to(self.start[name].device)] = value.to(self.start[name].device)
        self.skill[step] = extras["skill"]
        self.velocity_command[step] = extras["velocity_command"]
        self.goal[step] = extras["goal_paid"]  # r^G in the units the critic's V is trained in
        self.valid[step] = ~dones.bool().view(-1)


class STABuffer:
    """B_STA: a bounded FIFO of simulator states; the env's state sampler (resets draw from it)."""

    def __init__(self, capacity: int, num_joints: int, match_skill: bool = False, device: str | torch.device = "cpu"):
        if capacity < 1:
            raise InputError(f"STA capacity must be positive, is {capacity}")
        j = num_joints
        dims = {"base_pos": 3, "base_quat": 4, "joint_pos": j, "joint_vel": j, "base_lin_vel": 3, "base_ang_vel": 3}
        self.capacity = capacity
        self.match_skill = match_skill
        self.data = {name: torch.zeros(capacity, d, device=device) for name, d in dims.items()}
        self.skill = torch.zeros(capacity, dtype=torch.long, device=device)
        self.velocity_command = torch.zeros(capacity, device=device)
        self.mu = torch.zeros(capacity, device=device)
        self.position = 0
        self.size = 0
        self.draws = 0  # states handed out for resets since construction

    def __len__(self) -> int:
        return self.size

    def add(self, fields: dict[str, torch.Tensor], skill: torch.Tensor, velocity_command: torch.Tensor, mu: torch.Tensor) -> None:
        """Rows (B, ...) in FIFO order; the oldest rows are overwritten once the buffer is full."""
        n = len(skill)
        if n == 0:
            return
        if n > self.capacity:
            keep = slice(n - self.capacity, n)
            fields = {k: v[keep] for k, v in fields.items()}
            skill, velocity_command, mu, n = skill[keep], velocity_command[keep], mu[keep], self.capacity
        rows = (self.position + torch.arange(n, device=self.skill.device)) % self.capacity
        for name in FIELDS:
            self.data[name][rows] = fields[name]
        self.skill[rows] = skill
        self.velocity_command[rows] = velocity_command
        self.mu[rows] = mu
        self.position = (self.position + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def add_selected(
        self, rollout: RolloutStates, selected: torch.Tensor, mu: torch.Tensor, max_insert: int, generator: torch.Generator
    ) -> int:
        """Add the selected (T, N) states of a rollout (at most max_insert, a uniform subset). Returns the count."""
        idx = torch.nonzero(selected.flatten()).flatten()
        if len(idx) > max_insert:
            idx = idx[torch.randperm(len(idx), generator=generator)[:max_insert]].sort().values
        fields = {name: rollout.data[name].flatten(0, 1)[idx] for name in FIELDS}
        self.add(fields, rollout.skill.flatten()[idx], rollout.velocity_command.flatten()[idx], mu.flatten()[idx])
        return len(idx)

    # --- env StateSampler hook ---
    def sample(self, n: int, skills: torch.Tensor, generator: torch.Generator) -> ResetStates | None:
        if self.size == 0:
            return None
        if self.match_skill:
            rows = torch.empty(n, dtype=torch.long)
            stored = self.skill[: self.size].cpu()
            for s in torch.unique(skills).tolist():
                want = torch.nonzero(skills.cpu() == s).flatten()
                pool = torch.nonzero(stored == s).flatten()
                if len(pool) == 0:
                    pool = torch.arange(self.size)
                rows[want] = pool[torch.randint(len(pool), (len(want),), generator=generator)]
        else:
            rows = torch.randint(self.size, (n,), generator=generator)
        self.draws += n
        d = self.data
        return ResetStates(
            d["joint_pos"][rows].clone(),
            d["base_quat"][rows].clone(),
            d["joint_vel"][rows].clone(),
            d["base_lin_vel"][rows].clone(),
            d["base_ang_vel"][rows].clone(),
        )

    def state_dict(self) -> dict:
        out = {f"data.{k}": v[: self.size].clone() for k, v in self.data.items()}
        out.update(
            skill=self.skill[: self.size].clone(),
            velocity_command=self.velocity_command[: self.size].clone(),
            mu=self.mu[: self.size].clone(),
            position=self.position,
            draws=self.draws,
        )
        return out

    def load_state_dict(self, data: dict) -> None:
        n = min(len(data["skill"]), self.capacity)
        for k in self.data:
            self.data[k][:n] = data[f"data.{k}"][:n]
        self.skill[:n] = data["skill"][:n]
        self.velocity_command[:n] = data["velocity_command"][:n]
        self.mu[:n] = data["mu"][:n]
        self.size = n
        self.position = int(data["position"]) % self.capacity if n == self.capacity else n
        self.draws = int(data.get("draws", 0))
