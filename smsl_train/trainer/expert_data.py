"""Expert transitions (s, s') for the discriminator, sampled from the clips at the policy rate.

A clip is drawn by its weight, then a time t uniformly in [0, duration - dt]; s = q(t) and
s' = q(t + dt) are linearly interpolated between the clip's frames, dt = the policy step (0.02 s
on the Solo8), so clips recorded at any frame rate give transitions of the same time step as the
policy's. Only joint positions enter (paper section 3.1). ``sample_labeled`` also gives each
transition's skill (its clip's), for the optional skill-conditioned discriminator.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from dataset_tools.files import InputError
from smsl_train.env.resets import ExpertMotion, skill_index


def sampling_weights(weights: Sequence[float] | None, n: int) -> torch.Tensor:
    """(n,) the clips' sampling probabilities: ``weights`` normalised, uniform when None."""
    w = torch.ones(n) if weights is None else torch.as_tensor(weights, dtype=torch.float32)
    if (w < 0).any() or w.sum() <= 0:
        raise InputError(f"expert transitions: clip weights {list(weights)} must be >= 0 with a positive sum")
    return w / w.sum()


def frames_at(frames: torch.Tensor, fps: float, t: torch.Tensor) -> torch.Tensor:
    """(B, D) rows of ``frames`` (N, D), sampled at ``fps``, at times t (B,) s: linear between
    frames, held at the ends."""
    x = t * fps
    i = x.floor().long().clamp(0, len(frames) - 2)
    a = (x - i).clamp(0, 1)[:, None]
    return (1 - a) * frames[i] + a * frames[i + 1]

class ExpertTransitions:
    def __init__(self, motions: Sequence[ExpertMotion], dt: float, weights: Sequence[float] | None = None,
                 history: int = 1):
        if not motions:
            raise ValueError("expert transitions: no clips")
        if weights is not None and len(weights) != len(motions):
            raise InputError(f"expert transitions: {len(weights)} clip weights for {len(motions)} clips")
        if history < 1:
            raise InputError(f"expert transitions: history must be at least 1 frame, is {history}")
        self.dt = dt
        self.history = history
        self.q: list[torch.Tensor] = []  # per clip (T, n) rad
        self.fps: list[float] = []
        durations = []
        for k, m in enumerate(motions):
            q = torch.as_tensor(np.asarray(m.q), dtype=torch.float32)
            duration = (len(q) - 1) / float(m.fps)
            if duration <= history * dt:
                span = "one policy step" if history == 1 else f"{history} policy steps"
                raise ValueError(f"clip {m.name or k}: {duration:.3f} s long, shorter than {span} ({history * dt:g} s)")
            self.q.append(q)
            self.fps.append(float(m.fps))
            durations.append(duration)
        self.durations = torch.tensor(durations)
        self.weights = sampling_weights(weights, len(motions))
        self.state_dim = self.q[0].shape[1]
        self.skills = torch.tensor([skill_index(m.skill, m.name or f"clip {k}") for k, m in enumerate(motions)])

    def _at(self, clip: int, t: torch.Tensor) -> torch.Tensor:
        """q of clip at times t (B,) s, linear between frames."""
        return frames_at(self.q[clip], self.fps[clip], t)

    def sample(self, n: int, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """(n, joints) s and s' rad."""
        s, s_next, _ = self.sample_labeled(n, generator)
        return s, s_next

    def sample_labeled(self, n: int, generator: torch.Generator | None = None
                       ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(n, H joints) s and (n, joints) s' rad, and (n,) long the skill of each transition's clip."""
        clips = torch.multinomial(self.weights, n, replacement=True, generator=generator)
        u = torch.rand(n, generator=generator)
        h = self.history
        s = torch.empty(n, h * self.state_dim)
        s_next = torch.empty(n, self.state_dim)
        for c in torch.unique(clips).tolist():
            rows = torch.nonzero(clips == c).flatten()
            t = u[rows] * (self.durations[c] - h * self.dt)
            if h == 1:
                s[rows] = self._at(c, t)
            else:
                s[rows] = torch.cat([self._at(c, t + k * self.dt) for k in range(h)], dim=-1)
            s_next[rows] = self._at(c, t + h * self.dt)
        return s, s_next, self.skills[clips]
