"""The AMP discriminator on joint-position transitions (s, s') and its losses (paper section 3.1).

    loss (eq. 1) = E_expert[(d - 1)^2] + E_policy[(d + 1)^2] + w_GP E_expert[||grad_x d||^2]
    style reward (eq. 2) r^I = max(0, 1 - 0.25 (d(s, s') - 1)^2)

LSGAN targets: +1 expert, -1 policy. The gradient penalty is taken with respect to the
discriminator's (normalised) input on expert samples. Inputs are normalised with a running
mean/std of the joint positions (one normaliser for s and s'), updated from policy and expert data.

Optional (``frames`` > 2, not in the paper, AmpConfig.history): d sees a window of ``frames``
consecutive joint-position frames, s being the frames before s' (oldest first, flattened) and s'
the last; each frame has the same normaliser. ``frames`` = 2 is the paper's pair (s, s').

Optional (``num_skills`` > 0, not in the paper): d(s, s', x) also gets the one-hot skill x of
the transition (the expert clip's skill, the policy's commanded skill), so that a biped's motion
is judged against the biped clips only. The gradient penalty stays on the joint columns.
"""

from __future__ import annotations

import torch
from rsl_rl.modules import MLP, EmpiricalNormalization
from torch import nn


def style_reward(d: torch.Tensor) -> torch.Tensor:
    """Eq. 2: max(0, 1 - 0.25 (d - 1)^2), in [0, 1]; 1 at d = 1, 0 at d <= -1 (and d >= 3)."""
    return (1.0 - 0.25 * (d - 1.0).square()).clamp(min=0.0)


def lsgan_loss(d_expert: torch.Tensor, d_policy: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The two LSGAN terms of eq. 1: mean (d_expert - 1)^2 and mean (d_policy + 1)^2."""
    return (d_expert - 1.0).square().mean(), (d_policy + 1.0).square().mean()


class Discriminator(nn.Module):
    """d(s, s'): MLP on [norm(s), norm(s')], s and s' joint positions (n,) rad, output a scalar;
    with ``num_skills`` > 0, on [norm(s), norm(s'), one_hot(skill)]. With ``frames`` > 2, s is
    the (frames - 1) frames before s', (B, (frames - 1) n), each frame normalised alike."""

    def __init__(self, state_dim: int, hidden_dims: tuple[int, ...], activation: str = "relu", normalize: bool = True,
                 num_skills: int = 0, frames: int = 2):
        super().__init__()
        if frames < 2:
            raise ValueError(f"a discriminator input needs at least 2 frames, got {frames}")
        self.state_dim = state_dim
        self.num_skills = num_skills
        self.frames = frames
        self.normalizer = EmpiricalNormalization(state_dim) if normalize else nn.Identity()
        self.mlp = MLP(frames * state_dim + num_skills, 1, list(hidden_dims), activation)

    @property
    def joint_columns(self) -> int:
        """Input columns of the joint frames (the rest are the skill's one-hot)."""
        return self.frames * self.state_dim

    @property
    def head(self) -> nn.Linear:
        return [m for m in self.mlp.modules() if isinstance(m, nn.Linear)][-1]

    def normalize(self, s: torch.Tensor, s_next: torch.Tensor, skill: torch.Tensor | None = None) -> torch.Tensor:
        """(B, (frames - 1) n), (B, n)[, (B,) long] -> (B, frames n [+ num_skills]) network input."""
        parts = [self._normalize_frames(s), self.normalizer(s_next)]
        if self.num_skills:
            if skill is None:
                raise ValueError("this discriminator is conditioned on the skill: pass each transition's skill")
            parts.append(nn.functional.one_hot(skill.long(), self.num_skills).to(s.dtype))
        return torch.cat(parts, dim=-1)

    def _normalize_frames(self, s: torch.Tensor) -> torch.Tensor:
        """The frames before s', each through the one normaliser (the pair's s as it is)."""
        if self.frames == 2:
            return self.normalizer(s)
        return self.normalizer(s.reshape(-1, self.state_dim)).reshape(s.shape)

    def forward_normalized(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(x).squeeze(-1)

    def forward(self, s: torch.Tensor, s_next: torch.Tensor, skill: torch.Tensor | None = None) -> torch.Tensor:
        """(B,) discriminator output."""
        return self.forward_normalized(self.normalize(s, s_next, skill))

    def update_normalization(self, states: torch.Tensor) -> None:
        """states (B, n) rad, policy or expert joint positions."""
        if isinstance(self.normalizer, EmpiricalNormalization):
            self.normalizer.update(states)

    def gradient_penalty(self, x: torch.Tensor) -> torch.Tensor:
        """Eq. 1's last term without its weight: mean over x (B, frames n [+ skills]) of ||grad d||^2
        with respect to the joint columns."""
        return self.output_and_penalty(x)[1]

    def output_and_penalty(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """d(x) (B,) and the penalty of :meth:`gradient_penalty` from one forward pass."""
        x = x.detach().requires_grad_(True)
        d = self.forward_normalized(x)
        (grad,) = torch.autograd.grad(d.sum(), x, create_graph=True)
        return d, grad[:, : self.joint_columns].square().sum(-1).mean()

    def logit_regularization(self) -> torch.Tensor:
        """||W_out||^2 of the output layer (optional regulariser)."""
        return self.head.weight.square().sum()

    def parameter_groups(self, weight_decay_trunk: float, weight_decay_head: float) -> list[dict]:
        head = set(id(p) for p in self.head.parameters())
        trunk = [p for p in self.mlp.parameters() if id(p) not in head]
        return [
            {"params": trunk, "weight_decay": weight_decay_trunk},
            {"params": list(self.head.parameters()), "weight_decay": weight_decay_head},
        ]
