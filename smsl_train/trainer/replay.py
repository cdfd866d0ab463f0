"""A fixed-size ring of policy transitions (s, s') for the discriminator, each with its commanded skill.

With ``history`` H > 1 (AmpConfig.history) s is the H frames before s' (oldest first, flattened)."""

from __future__ import annotations

import torch

from dataset_tools.files import InputError


class TransitionReplay:
    """Keeps the last ``capacity`` transitions; the oldest are overwritten first (ring).

    Storage is allocated at construction (outside ``torch.inference_mode``) and filled in place, so
    the rollout can insert under inference mode and the discriminator can train on samples later.
    """

    def __init__(self, capacity: int, state_dim: int, device: str | torch.device = "cpu", history: int = 1):
        if capacity < 1:
            raise InputError(f"replay capacity must be positive, is {capacity}")
        self.capacity = capacity
        self.states = torch.zeros(capacity, history * state_dim, device=device)
        self.next_states = torch.zeros(capacity, state_dim, device=device)
        self.skills = torch.zeros(capacity, dtype=torch.long, device=device)
        self.position = 0  # next row to write
        self.size = 0

    def insert(self, s: torch.Tensor, s_next: torch.Tensor, skill: torch.Tensor | None = None) -> None:
        """s, s_next (B, n), skill (B,) long (None: 0); B larger than the capacity keeps the last
        ``capacity`` rows."""
        n = s.shape[0]
        if skill is None:
            skill = torch.zeros(n, dtype=torch.long, device=self.skills.device)
        if n > self.capacity:
            s, s_next, skill, n = s[-self.capacity :], s_next[-self.capacity :], skill[-self.capacity :], self.capacity
        rows = (self.position + torch.arange(n, device=self.states.device)) % self.capacity
        self.states[rows] = s
        self.next_states[rows] = s_next
        self.skills[rows] = skill.to(self.skills.device)
        self.position = (self.position + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        s, s_next, _ = self.sample_labeled(batch_size, generator)
        return s, s_next

    def sample_labeled(self, batch_size: int, generator: torch.Generator | None = None
                       ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """s, s' (B, n) and their skills (B,)."""
        if self.size == 0:
            raise RuntimeError("replay buffer is empty")
        rows = torch.randint(self.size, (batch_size,), generator=generator, device=self.states.device)
        return self.states[rows], self.next_states[rows], self.skills[rows]

    def state_dict(self) -> dict:
        return {
            "states": self.states[: self.size].clone(),
            "next_states": self.next_states[: self.size].clone(),
            "skills": self.skills[: self.size].clone(),
            "position": self.position,
        }

    def load_state_dict(self, data: dict) -> None:
        if data["states"].shape[1:] != self.states.shape[1:]:
            raise InputError(f"the checkpoint's replay holds windows of {data['states'].shape[-1]} columns before s', "
                             f"this run's {self.states.shape[-1]} (amp.history differs)")
        n = min(len(data["states"]), self.capacity)
        self.states[:n] = data["states"][:n]
        self.next_states[:n] = data["next_states"][:n]
        self.skills[:n] = data["skills"][:n] if "skills" in data else 0  # checkpoints before 2026-12-17: none
        self.size = n
        self.position = int(data["position"]) % self.capacity if n == self.capacity else n
