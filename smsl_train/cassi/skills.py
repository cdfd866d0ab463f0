"""Cassi's skill discriminator: an ensemble of classifiers q_m(z | W) on windows of phi, the
class-balanced per-skill window buffers it trains on, and the two rewards it gives ([C Q, alg]).

    skill reward (DIAYN-like)  r^S = max(0, log[(1/M) sum_m q_m(z | W)] - log(1/K))
    DISDAIN bonus              r^D = H(q_bar) - (1/M) sum_m H(q_m),  q_bar = (1/M) sum_m q_m

W is the window of the last ``window`` frames of phi (flattened, oldest first), z the episode's
skill. The classifiers learn by cross-entropy on the policy's own windows labelled with the z
they were collected under; each member draws its own class-balanced batch (draws with
replacement from the buffers: a bootstrap resample per member).
"""

from __future__ import annotations

import math

import torch
from torch import nn


def skill_reward(probs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """probs (M, B, K) member probabilities, z (B,) long -> (B,) r^S."""
    k = probs.shape[-1]
    mean_z = probs.mean(0).gather(-1, z.long()[:, None]).squeeze(-1)
    return (torch.log(mean_z.clamp_min(1e-12)) - math.log(1.0 / k)).clamp(min=0.0)


def entropy(p: torch.Tensor) -> torch.Tensor:
    """Entropy (nats) over the last axis."""
    return -(p * torch.log(p.clamp_min(1e-12))).sum(-1)


def disdain_bonus(probs: torch.Tensor) -> torch.Tensor:
    """probs (M, B, K) -> (B,) r^D: entropy of the mean minus the mean entropy (>= 0)."""
    return (entropy(probs.mean(0)) - entropy(probs).mean(0)).clamp(min=0.0)


class SkillClassifierEnsemble(nn.Module):
    """M classifiers, each BatchNorm -> hidden ReLU layers -> K logits, on windows (B, D)."""

    def __init__(self, input_dim: int, num_skills: int, members: int = 5, hidden_dims: tuple[int, ...] = (256, 256)):
        super().__init__()
        self.input_dim, self.num_skills = input_dim, num_skills

        def member() -> nn.Sequential:
            layers: list[nn.Module] = [nn.BatchNorm1d(input_dim)]
            width = input_dim
            for h in hidden_dims:
                layers += [nn.Linear(width, h), nn.ReLU()]
                width = h
            layers.append(nn.Linear(width, num_skills))
            return nn.Sequential(*layers)

        self.members = nn.ModuleList(member() for _ in range(members))

    def forward(self, windows: torch.Tensor) -> torch.Tensor:
        """(B, D) -> (M, B, K) logits."""
        return torch.stack([m(windows) for m in self.members])

    @torch.no_grad()
    def probabilities(self, windows: torch.Tensor) -> torch.Tensor:
        """(B, D) -> (M, B, K) softmax, in eval mode (BatchNorm's running statistics)."""
        was_training = self.training
        self.eval()
        try:
            return torch.softmax(self(windows), dim=-1)
        finally:
            self.train(was_training)

    def member_loss(self, m: int, windows: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, float]:
        """Cross-entropy of member m on a batch and its accuracy."""
        logits = self.members[m](windows)
        loss = nn.functional.cross_entropy(logits, labels.long())
        return loss, float((logits.argmax(-1) == labels).float().mean())


class SkillWindowBuffers:
    """One ring of windows per skill (allocated at its first window), for class-balanced batches."""

    def __init__(self, num_skills: int, capacity: int, window_dim: int):
        self.capacity = capacity
        self.window_dim = window_dim
        self.data: list[torch.Tensor | None] = [None] * num_skills
        self.size = [0] * num_skills
        self.head = [0] * num_skills

    def insert(self, windows: torch.Tensor, z: torch.Tensor) -> None:
        windows, z = windows.detach().cpu().float(), z.cpu()
        for k in range(len(self.data)):
            rows = windows[z == k][-self.capacity:]
            if not len(rows):
                continue
            if self.data[k] is None:
                self.data[k] = torch.zeros(self.capacity, self.window_dim)
            idx = (self.head[k] + torch.arange(len(rows))) % self.capacity
            self.data[k][idx] = rows
            self.head[k] = (self.head[k] + len(rows)) % self.capacity
            self.size[k] = min(self.capacity, self.size[k] + len(rows))

    def __len__(self) -> int:
        return sum(self.size)

    def sample_balanced(self, batch: int, generator: torch.Generator | None = None
                        ) -> tuple[torch.Tensor, torch.Tensor] | None:
        """``batch`` windows split evenly over the skills that have windows, and their labels;
        None while no buffer holds any."""
        present = [k for k, n in enumerate(self.size) if n > 0]
        if not present:
            return None
        per = max(1, batch // len(present))
        xs, ys = [], []
        for k in present:
            idx = torch.randint(self.size[k], (per,), generator=generator)
            xs.append(self.data[k][idx])
            ys.append(torch.full((per,), k, dtype=torch.long))
        return torch.cat(xs), torch.cat(ys)


class WindowTracker:
    """The last ``window`` frames of phi of every environment, restarted at each episode start
    (filled with the start frame), and how many real frames each window holds."""

    def __init__(self, num_envs: int, window: int, dim: int, device="cpu"):
        self.frames = torch.zeros(num_envs, window, dim, device=device)
        self.count = torch.zeros(num_envs, dtype=torch.long, device=device)

    def restart(self, phi: torch.Tensor, rows: torch.Tensor | None = None) -> None:
        rows = slice(None) if rows is None else rows
        self.frames[rows] = phi[:, None, :]
        self.count[rows] = 1

    def push(self, phi: torch.Tensor) -> torch.Tensor:
        """Append phi (N, F) to every window; returns the windows (N, window x F)."""
        self.frames = torch.cat((self.frames[:, 1:], phi[:, None, :]), dim=1)
        self.count += 1
        return self.frames.flatten(1)

    @property
    def full(self) -> torch.Tensor:
        return self.count >= self.frames.shape[1]


def fit_classifiers(ensemble: SkillClassifierEnsemble, optimizers, buffers: SkillWindowBuffers, steps: int,
                    batch: int, generator: torch.Generator | None = None, device="cpu") -> tuple[float, list[float]]:
    """``steps`` cross-entropy steps of every member, each on its own class-balanced batches
    (with replacement: a bootstrap resample per member). Returns the mean last loss and each
    member's last batch accuracy; (nan, []) while the buffers are empty."""
    if len(buffers) == 0 or steps < 1:
        return float("nan"), []
    ensemble.train()
    losses, accuracy = [], []
    for m, optimizer in enumerate(optimizers):
        for _ in range(steps):
            windows, labels = buffers.sample_balanced(batch, generator)
            loss, acc = ensemble.member_loss(m, windows.to(device), labels.to(device))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        losses.append(loss.item())
        accuracy.append(acc)
    return sum(losses) / len(losses), accuracy
